"""Trajectory-level output: smooth FAP streams from the inverted windows' Gaussians (MLPG).

Every inverted window gives, for each of its frames, a Gaussian: the EM's mean (eq. 5) and the
precision in eq. 5's denominator, k1 sum_k h_tk P_k + k2 sum_il H_til P_il (normalised by
k1 + k2). A frame is covered by up to W windows; their Gaussians are combined by precision
(mean = precision-weighted mean; precision = the mean of theirs, since the windows share their
audio and are far from independent experts). Real lips are smooth, so the trajectory c (T, D)
maximises, per dimension, the combined static Gaussians together with Gaussians on its
dynamic features (maximum-likelihood parameter generation, Tokuda et al. 2000):

    sum_t p_t (c_t - m_t)^2 + q1 sum_t (delta c_t)^2 + q2 sum_t (delta^2 c_t)^2  ->  min,

delta c_t = (c_{t+1} - c_{t-1}) / 2, delta^2 c_t = c_{t+1} - 2 c_t + c_{t-1}, with q1, q2 the
precisions of the visual deltas in the training data (mean 0). The normal equations are a
symmetric positive-definite band system of bandwidth 2, solved by a banded Cholesky
(:mod:`avmap.synthesis._mlpg`).

- offline: one system over the utterance;
- fixed lag: frame t from a system over frames t - history .. t + lag, using only the windows
  that are complete by then (centred at most at t + lag - h), so the output at t needs no
  audio beyond what those windows need.

Arrays: means, precisions (T, D) per frame; windows (T, W, D) centred on every frame.
"""
from __future__ import annotations

import numpy as np
from avmap.synthesis import _mlpg

#: Frames of history in a fixed-lag system (beyond ~3 s the past no longer moves frame t).
HISTORY = 30


def dynamics(norm: dict, columns: list[str]) -> np.ndarray:
    """Precisions (2, D) of the standardised visual deltas and delta-deltas, from the training
    statistics in norm.json (``visual_dynamics``: their variances in FAPU^2)."""
    dyn = norm["visual_dynamics"]
    std = dict(zip(norm["columns"], norm["std"]))
    var = np.array([[dyn["delta_var"][c], dyn["delta2_var"][c]] for c in columns]).T
    return np.array([std[c] ** 2 for c in columns])[None] / np.maximum(var, 1e-12)


def _gaussians(means, precisions, lo, hi, last_centre):
    """:func:`avmap.synthesis._mlpg.covering_gaussians` of frames lo..hi-1 (all when hi is None)."""
    c = lambda a: np.ascontiguousarray(a, dtype=float)
    last = len(means) if last_centre is None else last_centre
    return _mlpg.covering_gaussians(c(means), c(precisions), int(last))[:, lo:hi]


def combine(means: np.ndarray, precisions: np.ndarray, lo: int = 0, hi: int | None = None,
            last_centre: int | None = None):
    """Per-frame Gaussians (mean, precision, each (hi - lo, D)) of frames lo..hi-1 from the
    windows (T, W, D) centred on every frame: for frame t the windows centred on c in
    t - h .. t + h (and c <= ``last_centre`` when given) are combined by precision, their
    precisions averaged (compiled: :func:`avmap.synthesis._mlpg.covering_gaussians`)."""
    g = _gaussians(means, precisions, lo, hi, last_centre)
    return g[0], g[1]


def window_deltas(means: np.ndarray, lo: int = 0, hi: int | None = None,
                  last_centre: int | None = None):
    """The windows' own dynamics: delta and delta-delta means (each (hi - lo, D)) of frames
    lo..hi-1, averaged over the windows (T, W, D) covering each frame at an inner position
    (not a window's first or last frame; centred at most at ``last_centre`` when given),
    and how many did (hi - lo, 1)."""
    g = _gaussians(means, np.ones_like(means), lo, hi, last_centre)
    return g[2], g[3], g[4][:, :1]


def mlpg_dynamic(static: tuple, delta: tuple, delta2: tuple) -> np.ndarray:
    """The most likely trajectory (T, D) under per-frame Gaussians on the statics and on the
    dynamic features: each argument is (mean, precision), arrays (T, D) (or broadcastable);
    delta and delta-delta rows exist for frames 1..T-2. Per dimension it solves the band
    system (P0 + D1' P1 D1 + D2' P2 D2) c = P0 m0 + D1' P1 m1 + D2' P2 m2
    (:func:`avmap.synthesis._mlpg.mlpg_columns`, a banded Cholesky)."""
    m0 = np.asarray(static[0], float)
    full = lambda a: np.ascontiguousarray(np.broadcast_to(np.asarray(a, float), m0.shape))
    return _mlpg.mlpg_columns(full(m0), full(static[1]), full(delta[0]), full(delta[1]),
                                full(delta2[0]), full(delta2[1]))


def mlpg(mean: np.ndarray, prec: np.ndarray, dyn: np.ndarray) -> np.ndarray:
    """The most likely trajectory (T, D) given static Gaussians (mean, prec (T, D)) and the
    dynamic-feature precisions dyn (2, D), their means 0 (see the module docstring)."""
    return mlpg_dynamic((mean, prec), (0.0, dyn[0]), (0.0, dyn[1]))


def offline(means: np.ndarray, precisions: np.ndarray, dyn: np.ndarray,
            predicted: np.ndarray | None = None) -> np.ndarray:
    """MLPG over the whole utterance from every window covering each frame: (T, D). With
    ``predicted`` (2, D), the windows' own deltas (:func:`window_deltas`) are the dynamic
    features' means, with those precisions (mean 0 and ``dyn`` where no window covers a frame
    at an inner position)."""
    return from_gaussians(frame_gaussians(means, precisions), dyn, predicted)


def frame_gaussians(means: np.ndarray, precisions: np.ndarray, lo: int = 0,
                    hi: int | None = None) -> tuple:
    """What :func:`offline` reads of the windows (T, W, D), per frame lo..hi-1: the combined
    static Gaussian, the windows' own delta and delta-delta means and how many windows gave
    them: (m0, p0, m1, m2 (hi - lo, D), n (hi - lo, D)). Frames of a block need only the
    windows centred within h of them: a long input is read a block at a time."""
    return tuple(_gaussians(means, precisions, lo, hi, None))


def from_gaussians(gaussians: tuple, dyn: np.ndarray,
                   predicted: np.ndarray | None = None) -> np.ndarray:
    """:func:`offline`'s trajectory (T, D) from :func:`frame_gaussians` of all T frames."""
    m0, p0, m1, m2, n = gaussians
    if predicted is None:
        return mlpg(m0, p0, dyn)
    inner = n > 0
    return mlpg_dynamic((m0, p0), (m1, np.where(inner, predicted[0], dyn[0])),
                        (m2, np.where(inner, predicted[1], dyn[1])))


def fixed_lag(means: np.ndarray, precisions: np.ndarray, dyn: np.ndarray, lag: int,
              history: int = HISTORY, predicted: np.ndarray | None = None,
              frames: tuple[int, int] | None = None) -> np.ndarray:
    """Frame t of the MLPG over frames t - history .. t + lag, from the windows complete by
    frame t + lag (centred at most at t + lag - h): (T, D), or the frames first..stop-1 of
    ``frames`` = (first, stop) alone; ``predicted`` as for
    :func:`offline`, from those windows only. Needs no audio beyond frame t + lag (plus the
    features' own look-ahead); equal to :func:`offline` when ``lag`` and ``history`` reach
    the utterance's ends. Compiled (:func:`avmap.synthesis._mlpg.fixed_lag_mlpg`): one small band
    system per frame and dimension."""
    c = lambda a: np.ascontiguousarray(a, dtype=float)
    r = dyn if predicted is None else predicted
    first, stop = (0, len(means)) if frames is None else frames
    return _mlpg.fixed_lag_mlpg(c(means), c(precisions), c(dyn[0]), c(dyn[1]), c(r[0]),
                                  c(r[1]), predicted is not None, int(lag), int(history),
                                  int(first), int(stop))
