import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _frames  # noqa: E402
import _log  # noqa: E402

from avmap import hybrid, modelset, synthesis  # noqa: E402

_log.setup(snakemake)
ms = modelset.open_model_set(Path(snakemake.input.manifest).parent)
cfg = synthesis.SynthesisConfig.from_dict(snakemake.params.synthesis)
fitted = hybrid.fit(_frames.training_frames(snakemake), ms.bank(), cfg, snakemake.params.alphas,
                    snakemake.params.window, cfg.hybrid_calibration)
fitted.save(Path(snakemake.output.npz).parent)
_log.progress(snakemake, f"hybrid: ridge penalty {fitted.alpha:g}; FHMM precision trust "
                         f"{fitted.trust.round(3).tolist()}")
