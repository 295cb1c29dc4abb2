import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _frames  # noqa: E402
import _log  # noqa: E402

from avmap.model import clustering  # noqa: E402

_log.setup(snakemake)
fs = _frames.training_frames(snakemake)
table, qc = clustering.visual_classes(fs, clustering.ClusteringConfig.from_dict(
    snakemake.params.clustering))
qc["utterances"] = len(fs.utterances)
qc["utterances_skipped"] = fs.skipped
table.to_parquet(snakemake.output.classes, index=False)
Path(snakemake.output.qc).write_text(json.dumps(qc, indent=1))
