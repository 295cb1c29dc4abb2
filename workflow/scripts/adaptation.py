import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).parent))
import _frames  # noqa: E402
import _log  # noqa: E402

from avmap.app import adaptation, modelset  # noqa: E402
from avmap.report import adaptation as curve  # noqa: E402

_log.setup(snakemake)
ms = modelset.open_model_set(Path(snakemake.input.checksums).parent)
table = curve.curve(ms, _frames.frames(snakemake, ("adaptation",)),
                    _frames.frames(snakemake, ("new_speaker",)),
                    pd.concat([pd.read_parquet(p) for p in snakemake.input.tables],
                              ignore_index=True),
                    curve.adapted_methods(snakemake.params.methods),
                    adaptation.AdaptationConfig.from_dict(snakemake.params.adaptation),
                    log=lambda line: _log.progress(snakemake, line), jobs=snakemake.threads)
table.to_csv(snakemake.output.curve, index=False)
