import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).parent))
import _frames  # noqa: E402
import _log  # noqa: E402

from avmap.app import modelset  # noqa: E402
from avmap.model import training  # noqa: E402
from avmap.synthesis import hybrid, synthesize  # noqa: E402

_log.setup(snakemake)
ms = modelset.open_model_set(Path(snakemake.input.manifest).parent,
                             verify=False)             # the set is complete after evaluate
st = ms.standardiser
regression = hybrid.WindowRegression.load(snakemake.input.regression, ms.window,
                                          len(st.audio_columns), len(st.visual_columns))
cfg = synthesize.SynthesisConfig.from_dict(snakemake.params.synthesis)
fitted, how = hybrid.held_out_calibration(
    ms.bank, _frames.training_frames(snakemake), cfg, regression,
    pd.read_parquet(snakemake.input.assignments),
    training.FhmmConfig.from_dict(snakemake.params.fhmm), ms.window, snakemake.params.n_shards,
    snakemake.threads)
fitted.save(Path(snakemake.output.npz).parent)
_log.progress(snakemake, f"hybrid: window {regression.kind} expert, penalty "
                         f"{regression.alpha:g}; FHMM precision trust ({how}) "
                         f"{fitted.trust.round(3).tolist()}")
