"""Fused HMM inversion (paper section 2.2): visual windows that best explain an audio path.

For a window whose subset and audio state path U^a are chosen (:mod:`avmap.synthesis.
subsets`), the EM maximises over the visual window O^v

    L(O^v) = k1 log P(O^v | U^a) + k2 log P(O^v | visual HMM),

where log P(O^v | U^a) = sum_t log b^av_{u_t}(o_t) (coupling GMMs along the path): E-step
eqs. 1-2 (and 3-4), M-step eq. 5, compiled in :mod:`avmap.synthesis._em`. The model bank
(:class:`avmap.model.bank.ModelBank`) stacks every subset's parameters for that. Diagonal
covariances.

Arrays: windows (N, W, D); S subsets.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avmap.model.bank import ModelBank
from avmap.synthesis import _em


@dataclass
class Inversion:
    """Inverted windows (N, W, Dv), objective L before each EM iteration's M-step (iters, N),
    iterations (N,), and the precision (N, W, Dv) of each frame's Gaussian (eq. 5's
    denominator over k1 + k2): how sure the EM is of each coordinate."""

    windows: np.ndarray
    objective: np.ndarray
    iterations: np.ndarray
    precisions: np.ndarray


def em_arrays(bank: ModelBank) -> _em.BankArrays:
    """The arrays of ``bank`` the EM reads, as one structured value."""
    return _em.BankArrays(bank.c_logweights, bank.c_means, bank.c_prec, bank.c_pm, bank.c_const,
                          bank.v_start, bank.v_logstart, bank.v_trans, bank.v_logtrans,
                          bank.v_logweights, bank.v_means, bank.v_prec, bank.v_pm, bank.v_const)


def initial_windows(bank: ModelBank, chosen: np.ndarray, length: int = 13) -> np.ndarray:
    """Start of the EM (N, W, Dv), a new array: each visual state's mean laid along the
    window (flat segmentation), for the chosen subsets (N,)."""
    return bank.start_windows(length)[chosen]


def _pair_keys(chosen: np.ndarray, paths: np.ndarray, n_states: int) -> np.ndarray:
    """One integer per (subset, audio state path) pair, (N,): the path's states as digits
    base ``n_states`` after the subset; rows (N, 1 + W) where that would overflow int64.
    (numpy's unique over rows is ~10x slower than over integers.)"""
    w = paths.shape[1]
    if (int(chosen.max(initial=0)) + 1) * n_states ** w >= 2 ** 62:
        return np.column_stack([chosen, paths])
    return chosen.astype(np.int64) * n_states ** w + paths.astype(np.int64) @ (
        n_states ** np.arange(w, dtype=np.int64))


def invert(bank: ModelBank, chosen: np.ndarray, paths: np.ndarray, k1: float, k2: float,
           tol: float, max_iter: int) -> Inversion:
    """Invert the chosen subsets' Fused HMMs for windows with audio state ``paths`` (N, W).

    EM: E-step h_tk (coupling responsibilities, eqs. 1, 3) and H_til (visual state x mixture
    posteriors, eqs. 2, 4); M-step the precision-weighted mean of eq. 5. A window stops when
    no coordinate moves more than ``tol`` (standardised units) or after ``max_iter``; k1, k2,
    tol and max_iter are a :class:`avmap.synthesis.synthesize.SynthesisConfig`'s (the
    pipeline's defaults live there alone).
    The result depends on the window only through (subset, path), so from _em.BULK
    windows on (the bulk calls) each distinct pair is inverted once.
    """
    if max_iter < 1:
        raise ValueError(f"max_iter must be at least 1, not {max_iter}")
    if len(chosen) == 0:
        empty = np.empty((0,) + paths.shape[1:] + bank.v_means.shape[-1:])
        return Inversion(empty, np.empty((0, 0)), np.zeros(0, np.int64), empty.copy())
    dedupe = len(chosen) >= _em.BULK          # fewer: one by one, the sort costs more
    if dedupe:
        key = _pair_keys(chosen, paths, bank.a_means.shape[1])
        _, first, inverse = np.unique(key, axis=0 if key.ndim == 2 else None,
                                      return_index=True, return_inverse=True)
        inverse = inverse.ravel()
        c, pth = chosen[first], np.ascontiguousarray(paths[first])
    else:
        c, pth = np.ascontiguousarray(chosen), np.ascontiguousarray(paths)
    o = initial_windows(bank, c, paths.shape[1])
    objective, iterations, prec = _em.invert_windows(o, c, pth, em_arrays(bank), float(k1),
                                                     float(k2), float(tol), int(max_iter))
    objective = objective[:iterations.max()]
    if dedupe:
        o, objective, iterations, prec = (o[inverse], objective[:, inverse], iterations[inverse],
                                          prec[inverse])
    return Inversion(o, objective, iterations, prec / (k1 + k2))


def mix(windows: np.ndarray, precisions: np.ndarray, weights: np.ndarray):
    """One Gaussian per frame from each window's candidate inversions, a mixture with
    ``weights`` (N, n): windows and precisions (N, n, W, Dv). Returns the mixture's mean
    (N, W, Dv) and the precision of its variance (within plus between candidates)."""
    w = weights[:, :, None, None]
    mean = (w * windows).sum(axis=1)
    second = (w * (1.0 / precisions + windows ** 2)).sum(axis=1)
    return mean, 1.0 / np.maximum(second - mean ** 2, 1e-12)


def coupling_means(bank: ModelBank, chosen: np.ndarray, paths: np.ndarray) -> np.ndarray:
    """The no-inversion baseline: each frame's coupling mixture mean along the path (N, W, Dv)."""
    w = np.exp(bank.c_logweights[chosen[:, None], paths])                 # (N, W, Kc)
    return np.einsum("nwk,nwkd->nwd", w, bank.c_means[chosen[:, None], paths])
