import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _frames  # noqa: E402
import _log  # noqa: E402

from avmap.app import modelset  # noqa: E402
from avmap.synthesis import hybrid, synthesize  # noqa: E402

_log.setup(snakemake)
ms = modelset.open_model_set(Path(snakemake.input.manifest).parent,
                             verify=False)             # the set is complete after evaluate
st = ms.standardiser
regression = hybrid.WindowRegression.load(snakemake.input.regression, ms.window,
                                          len(st.audio_columns), len(st.visual_columns))
cfg = synthesize.SynthesisConfig.from_dict(snakemake.params.synthesis)
fitted = hybrid.calibrate(ms.bank, _frames.training_frames(snakemake), cfg, regression,
                          ms.window, cfg.hybrid_calibration)
fitted.save(Path(snakemake.output.npz).parent)
_log.progress(snakemake, f"hybrid: window {regression.kind} expert, penalty "
                         f"{regression.alpha:g}; FHMM precision trust "
                         f"{fitted.trust.round(3).tolist()}")
