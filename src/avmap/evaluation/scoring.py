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

from avmap.synthesis import methods


def nmse(pred: np.ndarray, truth: np.ndarray) -> float:
    """Normalised mean squared error of one track (1-D arrays)."""
    return float(np.mean((pred - truth) ** 2) / np.var(truth))


def acc(pred: np.ndarray, truth: np.ndarray) -> float:
    """Pearson correlation of one track (1-D arrays)."""
    return float(np.corrcoef(pred, truth)[0, 1])


def step_ratio(pred: np.ndarray, truth: np.ndarray, step: np.ndarray) -> float:
    """95th percentile of the frame-to-frame change |x_t - x_{t-1}| of a prediction over
    that of the truth, on the frames t where ``step`` (T,) is True (t follows t - 1 in the
    same utterance); pred, truth (T,) in time order."""
    dp, dt = np.abs(np.diff(pred)), np.abs(np.diff(truth))
    return float(np.percentile(dp[step[1:]], 95) / max(np.percentile(dt[step[1:]], 95), 1e-12))


def _joined(predictions: pd.DataFrame, truth: pd.DataFrame, faps: list[str]) -> pd.DataFrame:
    """The predictions' rows on valid truth frames, with the truth's split and FAP columns
    (suffix _true)."""
    t = truth.loc[truth["valid"], ["utterance", "frame", "split"] + faps]
    return predictions.merge(t, on=["utterance", "frame"], suffixes=("", "_true"))


#: The columns of :func:`metrics`.
COLUMNS = ["method", "split", "fap", "acc", "mse", "amplitude", "step_ratio", "frames"]


def metrics(predictions: pd.DataFrame, truth: pd.DataFrame, faps: list[str]) -> pd.DataFrame:
    """ACC and MSE per method, split and FAP, plus their mean over FAPs (fap = "mean").

    predictions: utterance, frame, method, FAP columns; truth: utterance, frame, split, valid,
    FAP columns. Only valid truth frames count.
    """
    rows = []
    for (method, split), g in _joined(predictions, truth, faps).groupby(["method", "split"]):
        order = g.sort_values(["utterance", "frame"])       # time order, for the step ratios
        utt, frame = order["utterance"].to_numpy(), order["frame"].to_numpy()
        step = np.r_[False, (np.diff(frame) == 1) & (utt[1:] == utt[:-1])]
        per = [(f, acc(g[f].to_numpy(), g[f + "_true"].to_numpy()),
                nmse(g[f].to_numpy(), g[f + "_true"].to_numpy()),
                float(g[f].std(ddof=0) / max(g[f + "_true"].std(ddof=0), 1e-12)),
                step_ratio(order[f].to_numpy(), order[f + "_true"].to_numpy(), step))
               for f in faps]
        rows += [(method, split, *p, len(g)) for p in per]
        rows.append((method, split, "mean", *np.mean([p[1:] for p in per], axis=0), len(g)))
    return pd.DataFrame(rows, columns=COLUMNS)


def best_method(table: pd.DataFrame, candidates, split: str = "validation",
                by: str = "mse") -> str:
    """The candidate with the lowest mean normalised MSE (``by="mse"``) or the highest mean
    ACC (``by="acc"``) on ``split``."""
    m = table[(table["fap"] == "mean") & (table["split"] == split)
              & table["method"].isin(candidates)]
    if m.empty:
        raise ValueError(f"no candidate method was evaluated on the {split} split")
    return str(m.sort_values(by, ascending=by == "mse")["method"].iloc[0])


def default_methods(table: pd.DataFrame, cfg, half: int,
                    deltas: str = "centred", audio: str = "mfcc") -> tuple[str, str]:
    """The model set's default method and its streaming default, from a metrics table with
    ``delay_ms`` (:func:`metrics` of the evaluated methods) and the ``synthesis`` settings
    ``cfg`` (:class:`avmap.synthesis.synthesize.SynthesisConfig`): with ``assembly: auto``, the
    candidate of ``cfg.methods`` within ``cfg.max_delay_ms`` with the lowest validation MSE;
    to stream, that one if it streams within ``cfg.stream_max_delay_ms`` too, else the best
    streamable candidate within both budgets (the fastest streamable one when none is).
    """
    budget = np.inf if cfg.max_delay_ms is None else cfg.max_delay_ms
    delay = {m.name: m.delay_ms(half, deltas, audio)
             for m in methods.selected(cfg.methods) if m.candidate}
    within = [m for m, d in delay.items() if d <= budget + 1e-9]
    if cfg.assembly == "auto" and not within:
        raise ValueError(f"synthesis.max_delay_ms = {budget} ms: no FHMM method is that fast")
    default = best_method(table, within) if cfg.assembly == "auto" else cfg.assembly
    live = min(budget, np.inf if cfg.stream_max_delay_ms is None else cfg.stream_max_delay_ms)
    streamable = [m for m in delay if methods.get(m).streamable]
    if not streamable:
        return default, default
    fast = [m for m in streamable if delay[m] <= live + 1e-9]
    if default in fast:
        return default, default
    if not fast:
        return default, min(streamable, key=delay.get)
    return default, best_method(table, fast)


def best_baseline(table: pd.DataFrame, split: str = "validation") -> str:
    """The baseline (a record's ``baseline``) with the highest mean ACC on ``split``."""
    return best_method(table, [m.name for m in methods.REGISTRY.values() if m.baseline],
                       split, by="acc")


def _take_sums(predictions: pd.DataFrame, truth: pd.DataFrame, faps: list[str]):
    """Per (method, split): utterances and their sufficient statistics (U, F, 6): n, sums of
    prediction, truth, their squares and product, over each take's valid frames."""
    out = {}
    for (method, split), g in _joined(predictions, truth, faps).groupby(["method", "split"]):
        g = g.sort_values("utterance", kind="stable")     # each take's frames in table order
        utt = g["utterance"].to_numpy()
        edges = np.r_[0, np.flatnonzero(utt[1:] != utt[:-1]) + 1, len(g)]
        p_all = g[faps].to_numpy(float)
        v_all = g[[f + "_true" for f in faps]].to_numpy(float)
        stats = []
        for a, b in zip(edges[:-1], edges[1:]):
            p, v = p_all[a:b], v_all[a:b]
            stats.append(np.stack([np.full(len(faps), b - a), p.sum(0), v.sum(0),
                                   (p ** 2).sum(0), (v ** 2).sum(0), (p * v).sum(0)], -1))
        out[(method, split)] = ([str(u) for u in utt[edges[:-1]]], np.stack(stats))
    return out


def _acc_mse(sums: np.ndarray):
    """Mean over FAPs of ACC and normalised MSE from summed statistics (..., F, 6)."""
    n, sp, sv, spp, svv, spv = np.moveaxis(sums, -1, 0)
    cov = spv / n - sp * sv / n ** 2
    var_p, var_v = spp / n - (sp / n) ** 2, svv / n - (sv / n) ** 2
    acc_ = cov / np.sqrt(np.maximum(var_p * var_v, 1e-300))
    mse_ = (spp - 2 * spv + svv) / n / np.maximum(var_v, 1e-300)
    return acc_.mean(-1), mse_.mean(-1)


def bootstrap(predictions: pd.DataFrame, truth: pd.DataFrame, faps: list[str],
              reference: dict[str, str] | None = None, n_boot: int = 1000,
              seed: int = 0) -> pd.DataFrame:
    """95 % bootstrap intervals over takes of each method's mean ACC and MSE, per split, and
    of its paired difference to a reference method (``reference``: {split: method}, e.g.
    the best baseline): takes are resampled with replacement, the same draws for every
    method of a split, and the metrics recomputed over the drawn takes' frames.

    Returns one row per (method, split): acc, acc_lo, acc_hi, mse, mse_lo, mse_hi and, with a
    reference, d_acc, d_acc_lo, d_acc_hi, d_mse, d_mse_lo, d_mse_hi (method - reference).
    """
    sums = _take_sums(predictions, truth, faps)
    rng = np.random.default_rng(seed)
    draws = {}
    rows = []
    for (method, split), (utts, stats) in sorted(sums.items()):
        if split not in draws:
            draws[split] = (utts, rng.integers(0, len(utts), size=(n_boot, len(utts))))
        ref_utts, idx = draws[split]
        if utts != ref_utts:
            raise ValueError(f"{method} on {split} covers other takes than the other methods")
        acc_, mse_ = _acc_mse(stats.sum(0))
        boot = _acc_mse(stats[idx].sum(1))
        row = {"method": method, "split": split, "acc": acc_, "mse": mse_,
               "acc_lo": np.percentile(boot[0], 2.5), "acc_hi": np.percentile(boot[0], 97.5),
               "mse_lo": np.percentile(boot[1], 2.5), "mse_hi": np.percentile(boot[1], 97.5)}
        ref = (reference or {}).get(split)
        if ref is not None and (ref, split) in sums:
            rs = sums[(ref, split)][1]
            r_acc, r_mse = _acc_mse(rs.sum(0))
            r_boot = _acc_mse(rs[idx].sum(1))
            for key, d, db in (("d_acc", acc_ - r_acc, boot[0] - r_boot[0]),
                               ("d_mse", mse_ - r_mse, boot[1] - r_boot[1])):
                row.update({key: d, f"{key}_lo": np.percentile(db, 2.5),
                            f"{key}_hi": np.percentile(db, 97.5)})
        rows.append(row)
    return pd.DataFrame(rows)


def by_budget(metrics_table: pd.DataFrame, budgets=(72.5, 112.5, 172.5, np.inf)) -> pd.DataFrame:
    """The best method of each family (by validation ACC) whose delay is within each budget
    (ms; inf = offline): budget, family, method, delay_ms and test / validation ACC and MSE."""
    m = metrics_table[metrics_table["fap"] == "mean"]
    wide = m.pivot_table(index="method", columns="split", values=["acc", "mse"])
    wide.columns = [f"{a}_{s}" for a, s in wide.columns]
    wide["delay_ms"] = m.groupby("method")["delay_ms"].first()
    rows = []
    for budget in budgets:
        within = wide[wide["delay_ms"] <= budget + 1e-9]
        for fam in ("FHMM", "regression", "GMM"):
            cand = within[[methods.get(x).family == fam for x in within.index]]
            if len(cand):
                score = cand["acc_validation"] if "acc_validation" in cand else cand["acc_test"]
                best = score.fillna(-np.inf).idxmax()
                rows.append({"budget_ms": budget, "family": fam, "method": best,
                             **cand.loc[best].to_dict()})
    return pd.DataFrame(rows)
