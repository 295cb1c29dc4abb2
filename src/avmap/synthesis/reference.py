"""Straightforward synthesis of one window: hmmlearn per subset, the EM in Python loops.

The yardstick of ``benchmarks/offline_synthesis.py`` (the speed of the compiled bulk path is
reported as a ratio to it) and the independent check of :mod:`avmap.synthesis._em` in the tests.
Follows the paper's equations literally, one frame, state and mixture at a time.
"""
from __future__ import annotations

import numpy as np

from avmap.model import fhmm, hmm


def best_subset(models: dict, audio_win: np.ndarray) -> tuple[int, np.ndarray]:
    """The subset id whose audio HMM decodes the window (W, Da) best, and its state path (W,)."""
    best = max(models, key=lambda s: models[s].audio_decode(audio_win)[0])
    return best, models[best].audio_decode(audio_win)[1]


def _posterior_mix(o_t, weights, means, variances):
    """Mixture responsibilities (M,) of one frame under one GMM."""
    lc = np.array([np.log(weights[k]) + hmm.log_normal_diag(o_t, means[k], variances[k])
                   for k in range(len(weights))])
    r = np.exp(lc - lc.max())
    return r / r.sum()


def invert_window(model: fhmm.FusedHMM, path: np.ndarray, k1: float, k2: float, tol: float,
                  max_iter: int) -> np.ndarray:
    """EM inversion (paper eqs. 1, 2, 5) of one window with audio state path (W,): (W, Dv)."""
    v = model.visual_hmm_
    w, mu, var = (np.asarray(a) for a in (v.weights_, v.means_, v.covars_))
    o = np.stack([np.einsum("m,md->d", w[s], mu[s])
                  for s in fhmm.flat_segments(1, len(path), len(w))])
    for _ in range(max_iter):
        post = v.predict_proba(o)
        new = np.empty_like(o)
        for t in range(len(o)):
            cw, cm, cv = model.coupling_[path[t]]
            h = _posterior_mix(o[t], cw, cm, cv)
            num = sum(k1 * h[k] * cm[k] / cv[k] for k in range(len(cw)))
            den = sum(k1 * h[k] / cv[k] for k in range(len(cw)))
            for i in range(len(w)):
                r = _posterior_mix(o[t], w[i], mu[i], var[i])
                for m in range(w.shape[1]):
                    num = num + k2 * post[t, i] * r[m] * mu[i, m] / var[i, m]
                    den = den + k2 * post[t, i] * r[m] / var[i, m]
            new[t] = num / den
        done = np.abs(new - o).max() < tol
        o = new
        if done:
            break
    return o
