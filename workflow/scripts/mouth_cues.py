import json
import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).parent))
import _frames  # noqa: E402
import _log  # noqa: E402

from avmap.app import modelset  # noqa: E402
from avmap.report import mouth_cues  # noqa: E402

_log.setup(snakemake)
ms = modelset.open_model_set(Path(snakemake.input.manifest).parent, verify=False)
method = json.loads(Path(snakemake.input.default).read_text())["default"]
preds = pd.concat([pd.read_parquet(p) for p in snakemake.input.synthesis], ignore_index=True)
table, confusion = mouth_cues.evaluate(_frames.frames(snakemake, snakemake.params.splits),
                                       preds, method, ms.mouth_shapes, snakemake.params.window)
table.to_csv(snakemake.output.agreement, index=False)
confusion.to_csv(snakemake.output.confusion, index=False)
_log.progress(snakemake, "mouth cues: " + ("; ".join(
    f"{r.split} {r.source} {r.agreement:.1%}" for r in table.itertuples())
    if len(table) else "no take has a phone alignment"))
