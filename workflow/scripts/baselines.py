import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _frames  # noqa: E402
import _log  # noqa: E402

from avmap import baselines, hybrid  # noqa: E402

_log.setup(snakemake)
fitted, window = baselines.fit(_frames.training_frames(snakemake),
                               baselines.BaselineConfig.from_dict(snakemake.params.baselines),
                               snakemake.params.window)
hybrid.WindowRegression.from_ridge(window, snakemake.params.window).save(
    snakemake.output.regression)
_log.progress(snakemake, "ridge, window ridge and GMM regression fitted; predicting "
                         "validation and test")
table = baselines.predict_frames(fitted, _frames.frames(snakemake, ("validation", "test")),
                                 snakemake.params.window)
table.to_parquet(snakemake.output.table, index=False)
