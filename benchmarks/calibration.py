"""How well the hybrid's two Gaussians state their own errors, on a finished run: for each split,
the mean standardised squared error of the trusted FHMM windows, e^2 x trust x p (e the soft
inversion's error against the truth, p its precision), and of the window regression's,
e^2 x q, over every valid window position and FAP. 1 is calibrated; above 1 the windows are
too sure, and the fused output leans on them more than their errors deserve.

    python benchmarks/calibration.py --runs NAME=RUN/results [NAME=RUN/results ...]
        [--splits train test validation new_speaker] [--record]

The train rows are every 6th training utterance (inverted by the models that trained on it).
"""
import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _record  # noqa: E402
import _run  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from avmap.app import modelset  # noqa: E402
from avmap.frontend import windows  # noqa: E402
from avmap.synthesis import synthesize  # noqa: E402


def take_errors(ms, hyb, audio: np.ndarray, visual: np.ndarray, valid: np.ndarray):
    """Sums of e^2 trust p (FHMM) and e^2 q (regression) over one take's valid window
    positions and FAPs, and their count: standardised audio (T, Da), FAPs (T, Dv)."""
    w = ms.window
    src = synthesize.window_sources(ms.bank, windows.pad_edges(audio, w // 2), ms.synthesis,
                                    w, ("soft", "expert"), hyb)
    (mean, prec), prior = src["soft"], src["expert"][0]
    centred = lambda x: windows.stack(windows.pad_edges(x, w // 2), np.arange(len(x)) + w // 2, w)
    truth, ok = centred(visual), centred(valid)
    fhmm = (hyb.trust * prec * (mean - truth) ** 2)[ok]
    expert = (hyb.regression.precision * (prior - truth) ** 2)[ok]
    return fhmm.sum(), expert.sum(), fhmm.size


def run_table(results: Path, splits) -> pd.DataFrame:
    """One row per split: the two mean standardised squared errors, and the trust."""
    ms = modelset.open_model_set(results / "models")
    hyb, st = ms.hybrid(), ms.standardiser
    frames = _run.tables(results)
    rows = []
    for split in splits:
        utts = frames.loc[frames["split"] == split, "utterance"].unique()
        if split == "train":
            utts = utts[::6]
        sums = np.zeros(3)
        for u in utts:
            t = frames[frames["utterance"] == u].sort_values("frame")
            sums += take_errors(ms, hyb, st.audio(t[st.audio_columns].to_numpy()),
                                (t[st.visual_columns].to_numpy() - st.visual_mean)
                                / st.visual_std, t["valid"].to_numpy())
        rows.append({"split": split, "takes": len(utts), "FHMM e2 x trust p": sums[0] / sums[2],
                     "regression e2 x q": sums[1] / sums[2]})
    out = pd.DataFrame(rows)
    out["trust (mean over FAPs)"] = float(hyb.trust.mean())
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", nargs="+", required=True, metavar="NAME=RUN/results")
    ap.add_argument("--splits", nargs="+", default=["train", "test", "validation", "new_speaker"])
    args = ap.parse_args()
    runs = dict(r.split("=", 1) for r in args.runs)
    for name, results in runs.items():
        print(f"\n{name}:")
        print(run_table(Path(results), args.splits).round(3).to_markdown(index=False))


if __name__ == "__main__":
    with _record.recorded(Path(__file__).stem):
        main()
