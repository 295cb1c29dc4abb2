"""Evaluation as the paper defines it: per FAP, over all frames of a split concatenated.

- normalised MSE: e = 1 / (T var(v)) sum_t (v^_t - v_t)^2;
- ACC: the Pearson correlation of v^ and v.

Beside them, two shape figures that ACC and MSE do not show: the amplitude ratio (std of v^
over std of v: smooth-but-flat output is well below 1) and the step ratio (95th percentile
of |v^_t - v^_{t-1}| over that of the truth, on consecutive valid frames: jumpy output is
well above 1).
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from avmap import features


def nmse(pred: np.ndarray, truth: np.ndarray) -> float:
    """Normalised mean squared error of one track (1-D arrays)."""
    return float(np.mean((pred - truth) ** 2) / np.var(truth))


def acc(pred: np.ndarray, truth: np.ndarray) -> float:
    """Pearson correlation of one track (1-D arrays)."""
    return float(np.corrcoef(pred, truth)[0, 1])


def step_ratio(g: pd.DataFrame, fap: str) -> float:
    """95th percentile of the frame-to-frame change of the prediction ``fap`` over that of
    ``fap``_true, on consecutive frames of each utterance of the joined table ``g``."""
    g = g.sort_values(["utterance", "frame"])
    step = (g["frame"].diff() == 1) & (g["utterance"] == g["utterance"].shift())
    pred = g[fap].diff().abs()[step]
    true = g[fap + "_true"].diff().abs()[step]
    return float(np.percentile(pred, 95) / max(np.percentile(true, 95), 1e-12))


def metrics(predictions: pd.DataFrame, truth: pd.DataFrame, faps: list[str]) -> pd.DataFrame:
    """ACC and MSE per method, split and FAP, plus their mean over FAPs (fap = "mean").

    predictions: utterance, frame, method, FAP columns; truth: utterance, frame, split, valid,
    FAP columns. Only valid truth frames count.
    """
    t = truth.loc[truth["valid"], ["utterance", "frame", "split"] + faps]
    joined = predictions.merge(t, on=["utterance", "frame"], suffixes=("", "_true"))
    rows = []
    for (method, split), g in joined.groupby(["method", "split"]):
        per = [(f, acc(g[f].to_numpy(), g[f + "_true"].to_numpy()),
                nmse(g[f].to_numpy(), g[f + "_true"].to_numpy()),
                float(g[f].std(ddof=0) / max(g[f + "_true"].std(ddof=0), 1e-12)),
                step_ratio(g, f)) for f in faps]
        rows += [(method, split, *p, len(g)) for p in per]
        rows.append((method, split, "mean", *np.mean([p[1:] for p in per], axis=0), len(g)))
    return pd.DataFrame(rows, columns=["method", "split", "fap", "acc", "mse", "amplitude",
                                       "step_ratio", "frames"])


def best_method(table: pd.DataFrame, candidates, split: str = "validation") -> str:
    """The candidate with the lowest mean normalised MSE on ``split``."""
    m = table[(table["fap"] == "mean") & (table["split"] == split)
              & table["method"].isin(candidates)]
    if m.empty:
        raise ValueError(f"no candidate method was evaluated on the {split} split")
    return str(m.sort_values("mse")["method"].iloc[0])


def delay_ms(lookahead_frames: int | None, deltas: str = "centred") -> float:
    """Algorithmic delay (ms) of a method whose output at frame t needs features up to t + L.

    From frame t's time stamp to the last audio sample it depends on: L frames, the features'
    own look-ahead (4 frames with centred deltas, none with causal ones) and the half
    analysis window (12.5 ms) after the time stamp.
    """
    if lookahead_frames is None:
        return float("inf")
    frames = lookahead_frames + features.feature_lookahead(deltas)
    return frames * features.STEP_S * 1000 + features.WIN_S / 2 * 1000
