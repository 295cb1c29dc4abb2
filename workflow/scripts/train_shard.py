import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).parent))
import _frames  # noqa: E402
import _log  # noqa: E402

from avmap.model import fhmm, training  # noqa: E402

_log.setup(snakemake)
models, qc = training.train_shard(
    _frames.training_frames(snakemake), pd.read_parquet(snakemake.input.assignments),
    int(snakemake.wildcards.shard), training.FhmmConfig.from_dict(snakemake.params.fhmm),
    snakemake.params.window, snakemake.params.n_shards)
fhmm.save(models, Path(snakemake.output.npz).with_suffix(""))
qc.to_csv(snakemake.output.qc, index=False)
status = qc["status"].str.split().str[0].value_counts().to_dict() if len(qc) else {}
_log.progress(snakemake, f"shard {snakemake.wildcards.shard}: {len(models)} subsets trained; "
                         f"QC status counts {status}")
