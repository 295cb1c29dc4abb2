import json
import sys
from pathlib import Path

import pandas as pd
from pandas.errors import EmptyDataError

sys.path.insert(0, str(Path(__file__).parent))
import _log  # noqa: E402

from avmap.app import modelset  # noqa: E402
from avmap.model import training  # noqa: E402

_log.setup(snakemake)


def _read(path):
    try:
        return pd.read_csv(path)
    except EmptyDataError:  # a shard without subsets
        return pd.DataFrame()


qc = training.summarise([_read(p) for p in snakemake.input.qc],
                        pd.read_csv(snakemake.input.clusters))
qc.to_csv(snakemake.output.qc, index=False)
counts = qc["status"].str.split().str[0].value_counts().to_dict()
_log.progress(snakemake, f"training: {counts}; audio / visual HMMs stopped at fhmm.n_iter "
                         f"unconverged: {training.unconverged(qc)}")
shards = {Path(p).stem: [int(k) for k in json.loads(Path(p).read_text())]
          for p in snakemake.input.meta}
modelset.write_manifest(Path(snakemake.output.manifest).parent, shards, snakemake.params.fhmm,
                        snakemake.params.window, json.loads(Path(snakemake.input.norm).read_text()))
