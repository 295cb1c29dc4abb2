"""Compiled inner loops of synthesis (numba): window Viterbi scoring and the EM inversion.

These 13-step recursions over 3-4 states are too small for numpy to vectorise well: per-call
overhead dominated both bulk synthesis and, above all, streaming (one window at a time). The
callers in :mod:`avmap.inversion` pass plain float64 / int64 arrays; log-probabilities use
-inf for impossible transitions. Functions are compiled on first use and cached on disk.

Shapes: emis (T, S, K) frame log-likelihoods under state K of subset S; windows of
``length`` frames slide over T, so N = T - length + 1 windows.
"""
from __future__ import annotations

import numpy as np
from numba import njit

_LOG2PI = np.log(2.0 * np.pi)


@njit(cache=True)
def _window_score(emis, t, s, logstart, logtrans, length, delta, new):
    """Viterbi log-likelihood of the window starting at frame t under subset s."""
    k = emis.shape[2]
    for i in range(k):
        delta[i] = logstart[s, i] + emis[t, s, i]
    for j in range(1, length):
        for b in range(k):
            best = -np.inf
            for a in range(k):
                v = delta[a] + logtrans[s, a, b]
                if v > best:
                    best = v
            new[b] = best + emis[t + j, s, b]
        delta[:] = new
    return delta.max()


@njit(cache=True)
def window_scores(emis, logstart, logtrans, length):
    """Viterbi scores (N, S) of every window under every subset's audio HMM."""
    n, s_count, k = emis.shape[0] - length + 1, emis.shape[1], emis.shape[2]
    out = np.empty((n, s_count))
    delta, new = np.empty(k), np.empty(k)
    for t in range(n):
        for s in range(s_count):
            out[t, s] = _window_score(emis, t, s, logstart, logtrans, length, delta, new)
    return out


@njit(cache=True)
def best_windows(emis, logstart, logtrans, length, path_bound):
    """Index (N,) of the best-scoring subset of every window, and the Viterbi runs done (N,).

    Exactly ``window_scores(...).argmax(axis=1)`` (first index on ties), found by branch and
    bound: a subset's score is at most ``path_bound[s]`` (its best transition path, (S,))
    plus the sum over the window of each frame's best state log-likelihood, so only subsets
    whose bound reaches the best score so far are scored.
    """
    n, s_count, k = emis.shape[0] - length + 1, emis.shape[1], emis.shape[2]
    frame_best = np.empty((emis.shape[0], s_count))
    for t in range(emis.shape[0]):
        for s in range(s_count):
            frame_best[t, s] = emis[t, s].max()
    chosen = np.empty(n, np.int64)
    runs = np.zeros(n, np.int64)
    bound = np.empty(s_count)
    delta, new = np.empty(k), np.empty(k)
    for t in range(n):
        for s in range(s_count):
            acc = path_bound[s]
            for j in range(length):
                acc += frame_best[t + j, s]
            bound[s] = acc + 1e-9 * (abs(acc) + 1.0)      # rounding margin: stays an upper bound
        first = bound.argmax()
        best = _window_score(emis, t, first, logstart, logtrans, length, delta, new)
        best_s = first
        runs[t] = 1
        for s in range(s_count):
            if s == first or bound[s] < best:
                continue
            v = _window_score(emis, t, s, logstart, logtrans, length, delta, new)
            runs[t] += 1
            if v > best or (v == best and s < best_s):
                best, best_s = v, s
        chosen[t] = best_s
    return chosen, runs


@njit(cache=True)
def window_paths(emis, chosen, logstart, logtrans, length):
    """Viterbi state paths (N, length) of every window under its chosen subset (N,)."""
    n, k = emis.shape[0] - length + 1, emis.shape[2]
    paths = np.empty((n, length), np.int64)
    back = np.empty((length, k), np.int64)
    delta, new = np.empty(k), np.empty(k)
    for t in range(n):
        s = chosen[t]
        for i in range(k):
            delta[i] = logstart[s, i] + emis[t, s, i]
        for j in range(1, length):
            for b in range(k):
                best, arg = -np.inf, 0
                for a in range(k):
                    v = delta[a] + logtrans[s, a, b]
                    if v > best:
                        best, arg = v, a
                new[b] = best + emis[t + j, s, b]
                back[j, b] = arg
            delta[:] = new
        state = delta.argmax()
        paths[t, length - 1] = state
        for j in range(length - 1, 0, -1):
            state = back[j, state]
            paths[t, j - 1] = state
    return paths


@njit(cache=True)
def _logsumexp(v):
    m = v.max()
    if m == -np.inf:
        return m
    return m + np.log(np.exp(v - m).sum())


@njit(cache=True)
def _log_gauss(x, mean, var):
    """log N(x; mean, diag var) for vectors (D,)."""
    acc = 0.0
    for d in range(x.shape[0]):
        acc += (x[d] - mean[d]) ** 2 / var[d] + np.log(var[d])
    return -0.5 * (acc + x.shape[0] * _LOG2PI)


@njit(cache=True)
def _e_step(o, s, path, c_logw, c_means, c_vars, v_logstart, v_logtrans, v_logw, v_means,
            v_vars, h, hv, comp, logb, alpha, beta):
    """Posteriors of one window o (W, Dv): coupling h (W, Kc), visual hv (W, Kv, Mv).

    Returns (log P(o | audio path), log P(o | visual HMM)).
    """
    w = o.shape[0]
    kc, kv, mv = h.shape[1], hv.shape[1], hv.shape[2]
    coupling = 0.0
    lc = np.empty(kc)
    for t in range(w):
        a = path[t]
        for c in range(kc):
            lc[c] = c_logw[s, a, c] + _log_gauss(o[t], c_means[s, a, c], c_vars[s, a, c])
        total = _logsumexp(lc)
        coupling += total
        for c in range(kc):
            h[t, c] = np.exp(lc[c] - total)
    for t in range(w):
        for i in range(kv):
            for m in range(mv):
                comp[t, i, m] = v_logw[s, i, m] + _log_gauss(o[t], v_means[s, i, m],
                                                             v_vars[s, i, m])
            logb[t, i] = _logsumexp(comp[t, i])
    tmp = np.empty(kv)
    for i in range(kv):
        alpha[0, i] = v_logstart[s, i] + logb[0, i]
    for t in range(1, w):
        for j in range(kv):
            for i in range(kv):
                tmp[i] = alpha[t - 1, i] + v_logtrans[s, i, j]
            alpha[t, j] = _logsumexp(tmp) + logb[t, j]
    beta[w - 1] = 0.0
    for t in range(w - 2, -1, -1):
        for i in range(kv):
            for j in range(kv):
                tmp[j] = v_logtrans[s, i, j] + logb[t + 1, j] + beta[t + 1, j]
            beta[t, i] = _logsumexp(tmp)
    visual = _logsumexp(alpha[w - 1])
    for t in range(w):
        for i in range(kv):
            g = np.exp(alpha[t, i] + beta[t, i] - visual)
            for m in range(mv):
                hv[t, i, m] = g * np.exp(comp[t, i, m] - logb[t, i])
    return coupling, visual


@njit(cache=True)
def invert_windows(o, chosen, paths, c_logw, c_means, c_vars, v_logstart, v_logtrans, v_logw,
                   v_means, v_vars, k1, k2, tol, max_iter):
    """EM inversion of every window, in place on the start windows o (N, W, Dv).

    Parameters are the bank's stacked log-weights, means and variances, indexed by the chosen
    subset (N,) and the audio state path (N, W). Returns (objective (max_iter + 1, N), the L
    after each iteration, a stopped window keeping its last value; iterations (N,)).
    """
    n, w, dv = o.shape
    kc, kv, mv = c_logw.shape[2], v_logw.shape[1], v_logw.shape[2]
    objective = np.empty((max_iter + 1, n))
    iterations = np.zeros(n, np.int64)
    h, hv = np.empty((w, kc)), np.empty((w, kv, mv))
    comp, logb = np.empty((w, kv, mv)), np.empty((w, kv))
    alpha, beta = np.empty((w, kv)), np.empty((w, kv))
    for q in range(n):
        s, path, x = chosen[q], paths[q], o[q]
        active = True
        it = 0
        while True:
            cl, vl = _e_step(x, s, path, c_logw, c_means, c_vars, v_logstart, v_logtrans,
                             v_logw, v_means, v_vars, h, hv, comp, logb, alpha, beta)
            objective[it, q] = k1 * cl + k2 * vl
            if it == max_iter or not active:
                break
            moved = 0.0
            for t in range(w):
                a = path[t]
                for d in range(dv):
                    num, den = 0.0, 0.0
                    for c in range(kc):
                        p = k1 * h[t, c] / c_vars[s, a, c, d]
                        num += p * c_means[s, a, c, d]
                        den += p
                    for i in range(kv):
                        for m in range(mv):
                            p = k2 * hv[t, i, m] / v_vars[s, i, m, d]
                            num += p * v_means[s, i, m, d]
                            den += p
                    v = num / den
                    moved = max(moved, abs(v - x[t, d]))
                    x[t, d] = v
            it += 1
            active = moved >= tol
        iterations[q] = it
        objective[it + 1:, q] = objective[it, q]
    return objective, iterations
