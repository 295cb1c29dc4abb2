import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _frames  # noqa: E402
import _log  # noqa: E402

from avmap import baselines  # noqa: E402

_log.setup(snakemake)
fitted = baselines.fit(_frames.training_frames(snakemake),
                       baselines.BaselineConfig.from_dict(snakemake.params.baselines),
                       snakemake.params.window)
_log.progress(snakemake, "ridge and GMM regression fitted; predicting validation and test")
table = baselines.predict_frames(fitted, _frames.frames(snakemake, ("validation", "test")),
                                 snakemake.params.window)
table.to_parquet(snakemake.output[0], index=False)
