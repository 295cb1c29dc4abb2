"""How much a corpus behaves like real speech: statistics of its FAP and audio frame tables.

Every statistic is computed from the front end's 100 fps frame tables (FAPs in FAPU, the 39
audio features), on the outer-lip FAPs 51-54, 59, 60 that a corpus has, over valid frames:

==================  ================================================================================
consistency_r       two takes of one sentence by one speaker aligned by DTW on their per-take z-scored static MFCCs
                    (steps (1,1), (1,0), (0,1)); Pearson r of each FAP along the path, mean over
                    FAPs and over up to ``n_pairs`` seeded pairs
timing_rms_ms       RMS deviation of that path from the diagonal (ms)
duration_logratio   mean |log(T_a / T_b)| of the pairs' frame counts
r_51_52 ...         Pearson r of two FAPs, pooled over all valid frames
pca2_pct, pca4_pct  variance (%) in the first 2 / 4 principal components of the z-scored FAPs
aperture_energy_r   peak over lags (+-300 ms) of the take-averaged cross-correlation of the
                    aperture -(fap51 + fap52) with the log energy (feature a00)
onset_lead_ms       median over takes of speech onset minus lip onset (ms; + = lips first).
                    Speech onset: first frame with log energy above p5 + 0.5 (p95 - p5). Lip
                    onset: first frame at which any FAP is more than 0.25 of its take's p5-p95
                    range away from the median of its first 150 ms
width_speed_lag_ms  lag (ms, + = lips lead) of the peak of the take-averaged cross-correlation
                    of the mouth-width speed |d(fap53 + fap54)/dt| with the log energy
take_std_cv         per-take std of each FAP: coefficient of variation across a speaker's takes,
                    mean over FAPs and speakers
style_amplitude     mean per-take FAP std of the validation takes over that of the training
                    takes (the held-out style's amplitude), mean over FAPs
end_posture         |mean of the last 0.25 s - mean of the first 0.25 s| per take and FAP, in
                    units of the FAP's corpus std, mean
start_motion        std in the first 0.25 s / corpus std, mean over takes and FAPs
hf_pct              FAP variance above 8 Hz (% of the variance, periodogram pooled over takes)
step_p95            95th percentile of |frame-to-frame change| / corpus std, mean over FAPs
ridge_test_acc      test ACC (mean over the FAPs) of ridge regression from the 13-frame window of
                    z-scored audio features, trained on the training split (a seeded sample
                    of 20 000 windows when it has more)
xspk_own_acc ...    cross-speaker (:func:`cross_speaker`): that ridge fitted on one speaker's
                    training takes, ACC on its own test takes and on other speakers' (test and
                    new_speaker takes); the ratio other / own per FAP (FAP 52, FAP 51, the mean
                    of the corners 53, 54, 59, 60, the mean over FAPs), mean over speakers
==================  ================================================================================

:data:`REAL_SPEECH` holds the same statistics measured on real recordings, for comparison.
"""
from __future__ import annotations

import numba
import numpy as np
import pandas as pd
from sklearn.linear_model import RidgeCV

from avmap.frontend import features, windows

#: The outer-lip FAPs the statistics use (those a corpus lacks are left out).
FAPS = ("fap51", "fap52", "fap53", "fap54", "fap59", "fap60")
FPS = 100.0
STATIC = features.FEATURE_COLUMNS[:features.N_CEPS]   # log energy + c1..c12
ENERGY = features.FEATURE_COLUMNS[0]
MAX_LAG = 30              # frames (300 ms) searched for the cross-correlation peaks
EDGE = 25                 # frames (0.25 s) at the start / end of a take
ONSET_REF = 15            # frames (150 ms) of a take's initial lip posture
MAX_RIDGE_WINDOWS = 20000  # training windows of the ridge statistic (a seeded sample above)

#: Real-speech reference: (mean, low, high) over three speakers of an EMA lip corpus (4 outer-lip
#: sensors at 250 Hz, ~6 min of read speech each in several emotions, one emotion held out as
#: the validation style), converted to avmap's corpus layout and measured with these
#: definitions by the avmap team (issue 13 of the project tracker). low / high are the range
#: over the speakers; where only the mean was published they are None and a corpus counts as
#: close when within 25 % of the mean.
REAL_SPEECH = {
    "consistency_r": (0.61, 0.53, 0.68),
    "timing_rms_ms": (111.0, 76.0, 147.0),
    "duration_logratio": (0.157, 0.12, 0.24),
    "r_51_52": (0.13, -0.01, 0.25),
    "r_53_54": (0.40, None, None),
    "r_59_60": (0.75, None, None),
    "pca2_pct": (74.0, None, None),
    "pca4_pct": (95.0, None, None),
    "aperture_energy_r": (0.29, None, None),
    "onset_lead_ms": (65.0, 0.0, 100.0),
    "width_speed_lag_ms": (90.0, None, None),
    "take_std_cv": (0.30, 0.23, 0.36),
    "style_amplitude": (0.70, 0.59, 0.83),
    "end_posture": (0.78, 0.63, 0.92),
    "start_motion": (0.17, 0.15, 0.18),
    "hf_pct": (0.41, 0.18, 0.79),
    "step_p95": (0.211, 0.18, 0.26),
    "ridge_test_acc": (0.454, 0.449, 0.458),
    # cross-speaker: the same EMA corpus, each speaker's model on the others' test sentences
    # (issue 27 of the project tracker). own / other: ridge from MFCC windows; the per-FAP
    # ratios: the FHMM hybrid (FAP 51 "~0.04", counted close within +-0.09; corners: the
    # range over FAPs 53, 54, 59, 60); the mean ratio: hybrid 0.27, ridge 0.30
    "xspk_own_acc": (0.434, None, None),
    "xspk_other_acc": (0.129, None, None),
    "xspk_ratio_52": (0.67, None, None),
    "xspk_ratio_51": (0.04, -0.05, 0.13),
    "xspk_ratio_corners": (0.17, 0.02, 0.33),
    "xspk_ratio_mean": (0.27, 0.20, 0.34),
}

DESCRIPTIONS = {
    "consistency_r": "take-to-take consistency: r of FAPs between two takes after DTW",
    "timing_rms_ms": "timing: RMS deviation of the DTW path from the diagonal (ms)",
    "duration_logratio": "duration difference of two takes, mean abs log ratio",
    "r_51_52": "r(fap51, fap52): upper vs lower lip",
    "r_53_54": "r(fap53, fap54): left vs right corner stretch",
    "r_59_60": "r(fap59, fap60): left vs right corner raise",
    "pca2_pct": "variance in the first 2 principal components (%)",
    "pca4_pct": "variance in the first 4 principal components (%)",
    "aperture_energy_r": "lip aperture vs log energy, peak r",
    "onset_lead_ms": "lip-movement onset before speech onset, median (ms)",
    "width_speed_lag_ms": "mouth-width speed vs energy, best lag (ms, + = lips lead)",
    "take_std_cv": "per-take FAP std, coefficient of variation across takes",
    "style_amplitude": "held-out style's amplitude / training amplitude",
    "end_posture": "end-of-take posture minus start, mean abs (FAP std units)",
    "start_motion": "motion inside the first 0.25 s (std / overall std)",
    "hf_pct": "FAP variance above 8 Hz (%)",
    "step_p95": "95th percentile of frame-to-frame change / FAP std",
    "ridge_test_acc": "ridge (13-frame MFCC window) test ACC",
    "xspk_own_acc": "cross-speaker: a speaker's ridge on its own test takes, ACC",
    "xspk_other_acc": "cross-speaker: a speaker's ridge on other speakers, ACC",
    "xspk_ratio_52": "cross-speaker: ACC other / own, FAP 52 (lower lip, the opening)",
    "xspk_ratio_51": "cross-speaker: ACC other / own, FAP 51 (upper lip)",
    "xspk_ratio_corners": "cross-speaker: ACC other / own, corners (FAPs 53, 54, 59, 60)",
    "xspk_ratio_mean": "cross-speaker: ACC other / own, mean over FAPs",
}


@numba.njit(cache=True)
def dtw_path(a: np.ndarray, b: np.ndarray):
    """Plain DTW of feature sequences a (Ta, D) and b (Tb, D), Euclidean frame distance, steps
    (1,1), (1,0), (0,1). Returns the path as index arrays (i (L,), j (L,)) from (0, 0) to the
    last frames."""
    ta, tb = a.shape[0], b.shape[0]
    cost = np.full((ta + 1, tb + 1), np.inf)
    cost[0, 0] = 0.0
    for i in range(1, ta + 1):
        for j in range(1, tb + 1):
            d = np.sqrt(np.sum((a[i - 1] - b[j - 1]) ** 2))
            cost[i, j] = d + min(cost[i - 1, j - 1], cost[i - 1, j], cost[i, j - 1])
    pi = np.empty(ta + tb, np.int64)
    pj = np.empty(ta + tb, np.int64)
    i, j, n = ta, tb, 0
    while i > 0 and j > 0:
        pi[n], pj[n] = i - 1, j - 1
        n += 1
        diag, up, left = cost[i - 1, j - 1], cost[i - 1, j], cost[i, j - 1]
        if diag <= up and diag <= left:
            i, j = i - 1, j - 1
        elif up <= left:
            i -= 1
        else:
            j -= 1
    return pi[:n][::-1].copy(), pj[:n][::-1].copy()


def _zscore(x: np.ndarray) -> np.ndarray:
    return (x - x.mean(0)) / np.maximum(x.std(0), 1e-9)


def _pearson(x: np.ndarray, y: np.ndarray) -> float:
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3 or np.std(x[ok]) == 0 or np.std(y[ok]) == 0:
        return np.nan
    return float(np.corrcoef(x[ok], y[ok])[0, 1])


def _xcorr(x: np.ndarray, y: np.ndarray, max_lag: int = MAX_LAG) -> np.ndarray:
    """r(x[t], y[t + lag]) for lag = -max_lag..max_lag (NaN-aware), shape (2 max_lag + 1,)."""
    out = np.full(2 * max_lag + 1, np.nan)
    n = len(x)
    for k, lag in enumerate(range(-max_lag, max_lag + 1)):
        if lag >= 0:
            out[k] = _pearson(x[:n - lag], y[lag:])
        else:
            out[k] = _pearson(x[-lag:], y[:n + lag])
    return out


def _static_columns(table: pd.DataFrame) -> list[str]:
    """The audio columns the DTW of two takes compares: the static MFCCs (13) when the frame
    table has them, else (an encoder front end) all of its audio columns."""
    if all(c in table for c in STATIC):
        return list(STATIC)
    return [c for c in table.columns if c == ENERGY or c.startswith("w")]


class _Take:
    """One take's arrays: FAPs (T, F) with NaN where invalid, static audio features
    (:func:`_static_columns`), energy."""

    def __init__(self, t: pd.DataFrame, faps: list[str]):
        t = t.sort_values("frame")
        self.utterance = t["utterance"].iloc[0]
        self.split = t["split"].iloc[0]
        self.speaker = t["speaker"].iloc[0] if "speaker" in t else "speaker"
        valid = t["valid"].to_numpy(bool)
        self.faps = t[faps].to_numpy(np.float64, copy=True)
        self.faps[~valid] = np.nan
        self.static = t[_static_columns(t)].to_numpy(np.float64)
        self.energy = t[ENERGY].to_numpy(np.float64)


def _pair_stats(takes: dict[str, _Take], sentences: dict[str, str], n_pairs: int, seed: int):
    """(consistency r, timing RMS ms, duration |log ratio|) over seeded pairs of takes."""
    by_sentence: dict[str, list[str]] = {}
    for utt in takes:
        by_sentence.setdefault(str(sentences.get(utt, utt)), []).append(utt)
    pairs = [(a, b) for group in by_sentence.values() for i, a in enumerate(sorted(group))
             for b in sorted(group)[i + 1:]]
    if not pairs:
        return np.nan, np.nan, np.nan
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(pairs), size=min(n_pairs, len(pairs)), replace=False)
    rs, timing, dur = [], [], []
    for k in sorted(pick):
        a, b = takes[pairs[k][0]], takes[pairs[k][1]]
        i, j = dtw_path(_zscore(a.static), _zscore(b.static))
        rs.append(np.nanmean([_pearson(a.faps[i, f], b.faps[j, f])
                              for f in range(a.faps.shape[1])]))
        na, nb = len(a.static), len(b.static)
        dev = (j / max(nb - 1, 1) - i / max(na - 1, 1)) * 0.5 * (na + nb - 2)
        timing.append(np.sqrt(np.mean(dev ** 2)) * 1000.0 / FPS)
        dur.append(abs(np.log(na / nb)))
    return float(np.nanmean(rs)), float(np.mean(timing)), float(np.mean(dur))


def _onset_lead(take: _Take) -> float:
    """Speech onset minus lip onset of one take (ms), NaN when either is not found."""
    speech = np.flatnonzero(features.speech_frames(take.energy))
    lips = []
    for f in range(take.faps.shape[1]):
        x = take.faps[:, f]
        if not np.isfinite(x[:ONSET_REF]).any() or not np.isfinite(x).any():
            continue
        lo, hi = np.nanpercentile(x, [5, 95])
        moved = np.flatnonzero(np.abs(x - np.nanmedian(x[:ONSET_REF])) > 0.25 * (hi - lo))
        if len(moved):
            lips.append(moved[0])
    if not len(speech) or not lips:
        return np.nan
    return (speech[0] - min(lips)) * 1000.0 / FPS


def _hf_power(x: np.ndarray, cutoff_hz: float = 8.0):
    """(power above ``cutoff_hz``, total power) of a track, invalid frames interpolated."""
    ok = np.isfinite(x)
    if ok.sum() < 16:
        return 0.0, 0.0
    idx = np.arange(len(x))
    y = np.interp(idx, idx[ok], x[ok])[ok.argmax():len(x) - ok[::-1].argmax()]
    p = np.abs(np.fft.rfft(y - y.mean())) ** 2
    f = np.fft.rfftfreq(len(y), 1.0 / FPS)
    return float(p[f > cutoff_hz].sum()), float(p[1:].sum())


def _standardiser(train: pd.DataFrame, faps: list[str]) -> windows.Standardiser:
    """z-scoring statistics of the FAPs and audio features of ``train``'s valid frames."""
    cols = faps + (list(features.FEATURE_COLUMNS) if all(c in train for c in STATIC)
                   else _static_columns(train))
    ok = train[train["valid"]]
    return windows.Standardiser.from_norm({"columns": cols, "mean": ok[cols].mean().tolist(),
                                           "std": ok[cols].std(ddof=0).clip(lower=1e-6).tolist()})


def _window_pairs(frames: pd.DataFrame, st: windows.Standardiser, faps: list[str],
                  window: int, limit: int | None = None):
    """(audio windows (N, window x 39) z-scored by ``st``, FAPs (N, F)) of every valid window
    centre of the takes in ``frames``; a seeded sample of ``limit`` windows when more."""
    takes = [t.sort_values("frame") for _, t in frames.groupby("utterance", sort=True)]
    centres = [windows.valid_centres(t["valid"].to_numpy(bool), window) for t in takes]
    total = sum(map(len, centres))
    if limit and total > limit:     # bounded memory on large corpora: a seeded sample
        keep = np.zeros(total, bool)
        keep[np.random.default_rng(0).choice(total, limit, replace=False)] = True
        parts = np.split(keep, np.cumsum(list(map(len, centres)))[:-1])
        centres = [c[k] for c, k in zip(centres, parts)]
    xs, ys = [], []
    for t, c in zip(takes, centres):
        a = (t[st.audio_columns].to_numpy(np.float64) - st.audio_mean) / st.audio_std
        xs.append(windows.stack(a, c, window).reshape(len(c), -1))
        ys.append(t[faps].to_numpy(np.float64)[c])
    return np.concatenate(xs), np.concatenate(ys)


def _ridge(train: pd.DataFrame, faps: list[str], window: int):
    """Ridge from the audio window to the FAPs fitted on ``train``: (model, standardiser)."""
    st = _standardiser(train, faps)
    x, y = _window_pairs(train, st, faps, window, MAX_RIDGE_WINDOWS)
    return RidgeCV(alphas=np.logspace(-1, 4, 6)).fit(x, y), st


def _ridge_acc(model, st, frames: pd.DataFrame, faps: list[str], window: int) -> np.ndarray:
    """ACC per FAP (F,) of a ridge of :func:`_ridge` on the takes of ``frames``."""
    x, y = _window_pairs(frames, st, faps, window)
    pred = model.predict(x)
    return np.array([_pearson(pred[:, f], y[:, f]) for f in range(len(faps))])


def _ridge_test_acc(frames: pd.DataFrame, faps: list[str], window: int) -> float:
    """Test ACC (mean over ``faps``) of ridge from the audio window, trained on 'train'."""
    train = frames[frames["split"] == "train"]
    if not len(train) or not (frames["split"] == "test").any():
        return np.nan
    model, st = _ridge(train, faps, window)
    return float(np.mean(_ridge_acc(model, st, frames[frames["split"] == "test"], faps, window)))


#: The held-out sentences a cross-speaker statistic is scored on.
_HELD_OUT = ("test", "new_speaker")


def cross_speaker(frames: pd.DataFrame, faps: list[str], window: int = 13) -> dict:
    """How lip motion learnt from one speaker transfers to others.

    For each speaker with training takes: ridge from the audio window (:func:`_ridge`) fitted on
    that speaker's training takes, its ACC per FAP on the speaker's own test takes and, mean
    over the other speakers, on theirs (test and new_speaker). Returns {"xspk_own_acc",
    "xspk_other_acc" (mean over FAPs and speakers), "xspk_ratio_<fap>" (per FAP, the mean
    over speakers of the other-speaker ACC over that of the own ACC), "xspk_ratio_mean"}, NaN with fewer than two speakers.
    """
    if "speaker" not in frames:
        frames = frames.assign(speaker="speaker")
    held = frames[frames["split"].isin(_HELD_OUT)]
    speakers = sorted(held["speaker"].unique())
    sources = [s for s in speakers if ((frames["speaker"] == s) & (frames["split"] == "train")
                                       ).any() and ((held["speaker"] == s)).any()]
    nan = {"xspk_own_acc": np.nan, "xspk_other_acc": np.nan, "xspk_ratio_mean": np.nan,
           **{f"xspk_ratio_{f[3:]}": np.nan for f in FAPS}}
    if len(speakers) < 2 or not sources:
        return nan
    own, other = [], []
    for s in sources:
        model, st = _ridge(frames[(frames["speaker"] == s) & (frames["split"] == "train")],
                           faps, window)
        own.append(_ridge_acc(model, st, held[held["speaker"] == s], faps, window))
        other.append(np.nanmean([_ridge_acc(model, st, held[held["speaker"] == o], faps,
                                            window) for o in speakers if o != s], axis=0))
    own, other = np.array(own), np.array(other)
    ratio = np.nanmean(other, axis=0) / np.nanmean(own, axis=0)
    out = dict(nan)
    out.update({"xspk_own_acc": float(np.nanmean(own)), "xspk_other_acc": float(np.nanmean(other)),
                "xspk_ratio_mean": float(np.nanmean(ratio))})
    out.update({f"xspk_ratio_{f[3:]}": float(r) for f, r in zip(faps, ratio)})
    return out


def corpus_statistics(frames: pd.DataFrame, sentences: dict[str, str], n_pairs: int = 60,
                      seed: int = 0, window: int = 13) -> dict[str, float]:
    """The statistics of the module docstring for one corpus.

    frames: the front end's frame tables concatenated (utterance, split, speaker, frame, valid,
    FAP columns in FAPU, a00..a38); sentences: utterance -> sentence id (from the manifest,
    with the speaker: :func:`from_files`), which pairs the takes of a sentence. Returns {statistic: value} (NaN where the corpus lacks
    what a statistic needs, e.g. FAP 52 or a test split).
    """
    faps = [f for f in FAPS if f in frames.columns and frames[f].notna().any()]
    if not faps:
        raise ValueError(f"the frame tables hold none of the FAPs {FAPS}")
    takes = {u: _Take(t, faps) for u, t in frames.groupby("utterance", sort=True)}
    valid = frames.loc[frames["valid"], faps].to_numpy(np.float64)
    sd = np.maximum(valid.std(0), 1e-9)
    out = {}
    out["consistency_r"], out["timing_rms_ms"], out["duration_logratio"] = _pair_stats(
        takes, sentences, n_pairs, seed)
    for a, b in (("fap51", "fap52"), ("fap53", "fap54"), ("fap59", "fap60")):
        out[f"r_{a[3:]}_{b[3:]}"] = (_pearson(frames.loc[frames["valid"], a].to_numpy(float),
                                              frames.loc[frames["valid"], b].to_numpy(float))
                                     if a in faps and b in faps else np.nan)
    eig = np.sort(np.linalg.eigvalsh(np.corrcoef(valid.T)))[::-1]
    cum = np.cumsum(eig) / eig.sum() * 100.0
    out["pca2_pct"], out["pca4_pct"] = float(cum[min(1, len(cum) - 1)]), float(cum[min(3, len(cum) - 1)])

    col = {f: k for k, f in enumerate(faps)}
    lags = np.arange(-MAX_LAG, MAX_LAG + 1) * 1000.0 / FPS
    if "fap51" in col and "fap52" in col:
        xc = np.nanmean([_xcorr(-(t.faps[:, col["fap51"]] + t.faps[:, col["fap52"]]), t.energy)
                         for t in takes.values()], axis=0)
        out["aperture_energy_r"] = float(np.nanmax(xc))
    else:
        out["aperture_energy_r"] = np.nan
    out["onset_lead_ms"] = float(np.nanmedian([_onset_lead(t) for t in takes.values()]))
    if "fap53" in col and "fap54" in col:
        xc = np.nanmean([_xcorr(np.abs(np.gradient(t.faps[:, col["fap53"]]
                                                   + t.faps[:, col["fap54"]])), t.energy)
                         for t in takes.values()], axis=0)
        out["width_speed_lag_ms"] = float(lags[np.nanargmax(xc)])
    else:
        out["width_speed_lag_ms"] = np.nan

    stds = pd.DataFrame({u: np.nanstd(t.faps, 0) for u, t in takes.items()}).T
    who = pd.Series({u: t.speaker for u, t in takes.items()})
    out["take_std_cv"] = float(np.mean([(g.std(ddof=0) / g.mean()).mean()
                                        for _, g in stds.groupby(who)]))
    split = pd.Series({u: t.split for u, t in takes.items()})
    if (split == "validation").any() and (split == "train").any():
        out["style_amplitude"] = float((stds[split == "validation"].mean()
                                        / stds[split == "train"].mean()).mean())
    else:
        out["style_amplitude"] = np.nan
    ends, starts = [], []
    for t in takes.values():
        ends.append(np.abs(np.nanmean(t.faps[-EDGE:], 0) - np.nanmean(t.faps[:EDGE], 0)) / sd)
        starts.append(np.nanstd(t.faps[:EDGE], 0) / sd)
    out["end_posture"] = float(np.nanmean(ends))
    out["start_motion"] = float(np.nanmean(starts))
    hf = np.array([[_hf_power(t.faps[:, f]) for f in range(len(faps))] for t in takes.values()])
    out["hf_pct"] = float(np.mean(hf[..., 0].sum(0) / np.maximum(hf[..., 1].sum(0), 1e-12))
                          * 100.0)
    steps = np.concatenate([np.abs(np.diff(t.faps, axis=0)) for t in takes.values()])
    out["step_p95"] = float(np.mean([np.nanpercentile(steps[:, f], 95) / sd[f]
                                     for f in range(len(faps))]))
    out["ridge_test_acc"] = _ridge_test_acc(frames, faps, window)
    xs = cross_speaker(frames, faps, window)
    corners = [xs[f"xspk_ratio_{k}"] for k in ("53", "54", "59", "60")]
    xs["xspk_ratio_corners"] = (float(np.nanmean(corners)) if np.isfinite(corners).any()
                                else np.nan)
    out.update({k: v for k, v in xs.items() if k in REAL_SPEECH})
    return out


def compare(stats: dict[str, float]) -> pd.DataFrame:
    """The statistics beside the real-speech reference: one row each with statistic,
    description, value, real_mean, real_low, real_high and ``close`` (within the real range,
    or within 25 % of the real mean where no range is published; NaN values are not close)."""
    rows = []
    for key, (mean, lo, hi) in REAL_SPEECH.items():
        if lo is None:
            lo, hi = sorted((mean * 0.75, mean * 1.25))
        v = stats.get(key, np.nan)
        rows.append({"statistic": key, "description": DESCRIPTIONS[key], "value": v,
                     "real_mean": mean, "real_low": lo, "real_high": hi,
                     "close": bool(np.isfinite(v) and lo <= v <= hi)})
    return pd.DataFrame(rows)


def format_table(table: pd.DataFrame) -> str:
    """The comparison as a Markdown table (the README's and the command's layout)."""
    lines = ["| statistic | this corpus | real speech (range) | close |", "|---|---|---|---|"]
    for r in table.itertuples():
        rng = f"{r.real_mean:g} ({r.real_low:.3g} to {r.real_high:.3g})"
        lines.append(f"| {r.description} | {r.value:.3f} | {rng} | "
                     f"{'yes' if r.close else 'NO'} |")
    return "\n".join(lines)


def from_files(frame_paths, manifest) -> pd.DataFrame:
    """The comparison table (:func:`compare`) of a corpus from the front end's frame tables
    (Parquet paths, or folders of them) and the corpus manifest (for the sentence ids)."""
    from pathlib import Path

    from avmap import corpus

    paths = []
    for p in map(Path, frame_paths):
        paths += sorted(p.glob("*.parquet")) if p.is_dir() else [p]
    if not paths:
        raise ValueError(f"no frame tables (.parquet) in {', '.join(map(str, frame_paths))}")
    frames = pd.concat([pd.read_parquet(p) for p in paths], ignore_index=True)
    if frames.empty:
        raise ValueError("the frame tables hold no frames (every take failed?)")
    if "source" in frames:                       # the corpus's takes, not augmented copies
        frames = frames[frames["source"] == frames["utterance"]]
    return compare(corpus_statistics(frames, take_groups(corpus.read_manifest(manifest))))


def take_groups(rows) -> dict[str, str]:
    """utterance -> "speaker/sentence" of manifest rows: the takes that :func:`corpus_statistics`
    pairs are those of one sentence by one speaker."""
    return {r.utterance: f"{r.speaker}/{r.sentence}" for r in rows}
