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
fs = _frames.training_frames(snakemake)
bank, among, how = ms.bank, None, "in-sample"
if cfg.hybrid_folds > 1:
    among, bank = training.held_out_bank(
        fs, pd.read_parquet(snakemake.input.assignments),
        training.FhmmConfig.from_dict(snakemake.params.fhmm), ms.window,
        snakemake.params.n_shards, cfg.hybrid_folds, snakemake.threads)
    how = (f"held out: {len(among)} takes of 1 fold in {cfg.hybrid_folds}, inverted by "
           f"{len(bank.subsets)} of the {len(ms.models)} subsets trained without them")
fitted = hybrid.calibrate(bank, fs, cfg, regression, ms.window, cfg.hybrid_calibration, among)
fitted.save(Path(snakemake.output.npz).parent)
_log.progress(snakemake, f"hybrid: window {regression.kind} expert, penalty "
                         f"{regression.alpha:g}; FHMM precision trust ({how}) "
                         f"{fitted.trust.round(3).tolist()}")
