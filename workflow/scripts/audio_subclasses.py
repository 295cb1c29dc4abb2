import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).parent))
import _frames  # noqa: E402
import _log  # noqa: E402

from avmap.model import clustering  # noqa: E402

_log.setup(snakemake)
table, qc = clustering.audio_subclasses(
    _frames.training_frames(snakemake), pd.read_parquet(snakemake.input.classes),
    clustering.ClusteringConfig.from_dict(snakemake.params.clustering), snakemake.threads)
table.to_parquet(snakemake.output.assignments, index=False)
qc.to_csv(snakemake.output.qc, index=False)
