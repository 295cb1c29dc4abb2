"""MLPG's compiled loops (:mod:`avmap.synthesis.trajectory`): the banded solve of the
trajectory over an utterance, the Gaussians covering each frame, the fixed-lag solve."""
from __future__ import annotations

import numpy as np
from numba import njit



@njit(cache=True, nogil=True)
def _mlpg_band(m0, p0, m1, p1, m2, p2, main, off1, off2, rhs, out, stop):
    """One dimension's MLPG over n frames (Tokuda et al. 2000): solves, by banded Cholesky,

        (P0 + D1' P1 D1 + D2' P2 D2) c = P0 m0 + D1' P1 m1 + D2' P2 m2,

    static Gaussians (m0, p0) (n,), delta (m1, p1) and delta-delta (m2, p2) (n,) with rows
    for frames 1..n-2 (entries 0 and n-1 unused); delta c_t = (c_{t+1} - c_{t-1}) / 2,
    delta^2 c_t = c_{t+1} - 2 c_t + c_{t-1}. main, off1, off2, rhs (n,) are scratch; c[i]
    for i >= ``stop`` goes to out[i] (back substitution ends there). n < 3: c = m0."""
    n = m0.shape[0]
    if n < 3:
        for i in range(stop, n):
            out[i] = m0[i]
        return
    for i in range(n):
        main[i] = p0[i]
        off1[i] = 0.0
        off2[i] = 0.0
        rhs[i] = p0[i] * m0[i]
    for i in range(1, n - 1):
        q, qm = p1[i], p1[i] * m1[i]            # delta row: -0.5, 0, 0.5
        main[i - 1] += 0.25 * q
        main[i + 1] += 0.25 * q
        off2[i - 1] -= 0.25 * q
        rhs[i - 1] -= 0.5 * qm
        rhs[i + 1] += 0.5 * qm
        q, qm = p2[i], p2[i] * m2[i]            # delta-delta row: 1, -2, 1
        main[i - 1] += q
        main[i] += 4.0 * q
        main[i + 1] += q
        off1[i - 1] -= 2.0 * q
        off1[i] -= 2.0 * q
        off2[i - 1] += q
        rhs[i - 1] += qm
        rhs[i] -= 2.0 * qm
        rhs[i + 1] += qm
    # L L' with L[i, i] = main, L[i, i-1] = off1[i-1], L[i, i-2] = off2[i-2] (in place);
    # forward substitution into rhs
    for i in range(n):
        g2 = off2[i - 2] / main[i - 2] if i >= 2 else 0.0
        g1 = (off1[i - 1] - g2 * (off1[i - 2] if i >= 2 else 0.0)) / main[i - 1] \
            if i >= 1 else 0.0
        main[i] = np.sqrt(main[i] - g1 * g1 - g2 * g2)
        if i >= 2:
            off2[i - 2] = g2
        if i >= 1:
            off1[i - 1] = g1
        y = rhs[i]
        if i >= 1:
            y -= g1 * rhs[i - 1]
        if i >= 2:
            y -= g2 * rhs[i - 2]
        rhs[i] = y / main[i]
    for i in range(n - 1, stop - 1, -1):         # back substitution: L' c = y
        x = rhs[i]
        if i + 1 < n:
            x -= off1[i] * rhs[i + 1]
        if i + 2 < n:
            x -= off2[i] * rhs[i + 2]
        rhs[i] = x / main[i]
        out[i] = rhs[i]


@njit(cache=True, nogil=True)
def mlpg_columns(m0, p0, m1, p1, m2, p2):
    """:func:`_mlpg_band` for every column of (T, D) arrays: the trajectory (T, D)."""
    t, d = m0.shape
    out = np.empty((t, d))
    main, off1, off2, rhs, col = (np.empty(t), np.empty(t), np.empty(t), np.empty(t),
                                  np.empty(t))
    for k in range(d):
        _mlpg_band(m0[:, k].copy(), p0[:, k].copy(), m1[:, k].copy(), p1[:, k].copy(),
                   m2[:, k].copy(), p2[:, k].copy(), main, off1, off2, rhs, col, 0)
        out[:, k] = col
    return out


@njit(cache=True, nogil=True)
def _covering(means, precisions, f, k, last):
    """Frame f's static Gaussian, dimension k, from the windows (T, W, D) centred on
    c <= ``last`` that cover it (combined by precision, precisions averaged), and the mean
    of those windows' own delta and delta-delta there over the ones covering f at an inner
    position: (m0, p0, m1, m2, inner count)."""
    t_count, w, _ = means.shape
    h = w // 2
    num, den, cnt = 0.0, 0.0, 0
    s1, s2, inner = 0.0, 0.0, 0
    for j in range(-h, h + 1):
        c = f + j
        if c < 0 or c >= t_count or c > last:
            continue
        pos = h - j
        p = precisions[c, pos, k]
        num += p * means[c, pos, k]
        den += p
        cnt += 1
        if 0 < pos < w - 1:
            s1 += 0.5 * (means[c, pos + 1, k] - means[c, pos - 1, k])
            s2 += means[c, pos + 1, k] - 2.0 * means[c, pos, k] + means[c, pos - 1, k]
            inner += 1
    return (num / max(den, 1e-300), den / max(cnt, 1), s1 / max(inner, 1),
            s2 / max(inner, 1), inner)


@njit(cache=True, nogil=True)
def covering_gaussians(means, precisions, last):
    """:func:`_covering` of every frame and dimension of the windows (T, W, D) centred on
    c <= ``last``: (5, T, D), the static mean, precision, mean delta, mean delta-delta and
    the count of windows covering the frame at an inner position."""
    t_count, _, d = means.shape
    out = np.empty((5, t_count, d))
    for f in range(t_count):
        for k in range(d):
            out[0, f, k], out[1, f, k], out[2, f, k], out[3, f, k], inner = \
                _covering(means, precisions, f, k, last)
            out[4, f, k] = inner
    return out


@njit(cache=True, nogil=True)
def fixed_lag_mlpg(means, precisions, q1, q2, r1, r2, predicted, lag, history, first, stop):
    """Fixed-lag MLPG of every frame (see :func:`avmap.synthesis.trajectory.fixed_lag`): frame t of
    the trajectory over frames t - history .. t + lag whose static Gaussians combine, by
    precision (precisions averaged), the windows (T, W, D) centred on c <= t + lag - h that
    cover each frame. Dynamic features: mean 0 with precisions q1, q2 (D,); with
    ``predicted``, where such windows cover a frame at an inner position, the mean of their
    deltas there with precisions r1, r2 (D,) (:func:`avmap.synthesis.trajectory.window_deltas`).
    A frame f <= t + lag - 2h has all its windows by then: its Gaussians are computed once,
    only the last 2h frames of each system again. Returns frames first..stop-1: (stop - first, D)."""
    t_count, w, d = means.shape
    h = w // 2
    out = np.empty((stop - first, d))
    full = covering_gaussians(means, precisions, t_count)     # with every window
    size = history + lag + 1
    m0, p0, m1, p1, m2, p2 = (np.empty(size), np.empty(size), np.empty(size), np.empty(size),
                              np.empty(size), np.empty(size))
    main, off1, off2, rhs, col = (np.empty(size), np.empty(size), np.empty(size),
                                  np.empty(size), np.empty(size))
    for t in range(first, stop):
        lo, hi = max(0, t - history), min(t_count, t + lag + 1)
        n, last = hi - lo, t + lag - h
        for k in range(d):
            for f in range(lo, hi):
                i = f - lo
                if f + h <= last:
                    m0[i], p0[i], m1[i], m2[i] = (full[0, f, k], full[1, f, k],
                                                  full[2, f, k], full[3, f, k])
                    inner = int(full[4, f, k])
                else:
                    m0[i], p0[i], m1[i], m2[i], inner = _covering(means, precisions, f, k,
                                                                  last)
                if predicted and inner > 0:
                    p1[i], p2[i] = r1[k], r2[k]
                else:
                    m1[i], p1[i], m2[i], p2[i] = 0.0, q1[k], 0.0, q2[k]
            _mlpg_band(m0[:n], p0[:n], m1[:n], p1[:n], m2[:n], p2[:n], main, off1, off2, rhs,
                       col, t - lo)
            out[t - first, k] = col[t - lo]
    return out
