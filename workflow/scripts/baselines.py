import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _frames  # noqa: E402
import _log  # noqa: E402

from avmap.synthesis import baselines, hybrid, methods  # noqa: E402

_log.setup(snakemake)
which = [m.source for m in methods.selected(snakemake.params.methods)
         if m.source in methods.BASELINE_SOURCES]
fitted, experts = baselines.fit(_frames.training_frames(snakemake),
                                baselines.BaselineConfig.from_dict(snakemake.params.baselines),
                                snakemake.params.window, which)
for name, model in experts.items():
    hybrid.WindowRegression.from_fitted(model, snakemake.params.window).save(
        snakemake.output[name])
mlp = experts["mlp"]
_log.progress(snakemake, f"window ridge and window MLP (penalty {mlp.alpha_:g}, "
                         f"{mlp.n_epochs_} epochs) fitted, and the baselines {', '.join(fitted)};"
                         f" predicting {', '.join(snakemake.params.splits)}")
table = baselines.predict_frames(fitted, _frames.frames(snakemake, snakemake.params.splits),
                                 snakemake.params.window)
table.to_parquet(snakemake.output.table, index=False)
