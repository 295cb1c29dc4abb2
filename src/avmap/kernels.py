"""Compiled inner loops of synthesis (numba): window Viterbi scoring and the EM inversion.

The paper's symbols, once: o (W, Dv) is the visual window O^v; path (W,) the audio state
path U^a; s the subset; c_* the coupling Gaussians b^av_j (weights c_jk, means mu_jk,
precisions P_jk = S_jk^-1); v_* the visual HMM's state-mixture Gaussians (c_il, mu_il, S_il);
h (W, Kc) the responsibilities h_tk; hv (W, Kv, Mv) the posteriors H_til; k1, k2 the weights
of the objective L = k1 log P(O^v | U^a) + k2 log P(O^v | visual HMM).

These 13-step recursions over 3-4 states are too small for numpy to vectorise well: per-call
overhead dominated both bulk synthesis and, above all, streaming (one window at a time). The
callers in :mod:`avmap.subsets` and :mod:`avmap.inversion` pass plain float64 / int64 arrays; log-probabilities use
-inf for impossible transitions. Functions are compiled on first use and cached on disk.

Shapes: emis (T, S, K) frame log-likelihoods under state K of subset S; windows of
``length`` frames slide over T, so N = T - length + 1 windows.
"""
from __future__ import annotations

import numpy as np
from numba import njit

_LOG2PI = np.log(2.0 * np.pi)


@njit(cache=True)
def _viterbi(emis, t, s, logstart, logtrans, length, delta, new, back):
    """Viterbi recursion over the window starting at frame t under subset s.

    Leaves the final state scores in delta (K,) and returns the window's log-likelihood;
    back (length, K) receives the back pointers, or pass a (0, K) array to skip them.
    """
    k = emis.shape[2]
    keep = back.shape[0] > 0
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
            if keep:
                back[j, b] = arg
        delta[:] = new
    return delta.max()


@njit(cache=True)
def window_scores(emis, logstart, logtrans, length):
    """Viterbi scores (N, S) of every window under every subset's audio HMM."""
    n, s_count, k = emis.shape[0] - length + 1, emis.shape[1], emis.shape[2]
    out = np.empty((n, s_count))
    delta, new, none = np.empty(k), np.empty(k), np.empty((0, k), np.int64)
    for t in range(n):
        for s in range(s_count):
            out[t, s] = _viterbi(emis, t, s, logstart, logtrans, length, delta, new, none)
    return out


@njit(cache=True)
def best_windows(emis, logstart, logtrans, length, path_bound, n_best):
    """The ``n_best`` best-scoring subsets of every window, best first: indices (N, n_best),
    their Viterbi scores (N, n_best), and the Viterbi runs done (N,).

    Exactly the first ``n_best`` of ``window_scores(...)`` sorted by descending score (lower
    index first on ties), found by branch and bound: a subset's score is at most
    ``path_bound[s]`` (its best transition path, (S,)) plus the sum over the window of each
    frame's best state log-likelihood, so subsets are scored in order of that bound until it
    falls below the n_best-th best score so far.
    """
    n, s_count, k = emis.shape[0] - length + 1, emis.shape[1], emis.shape[2]
    n_best = min(n_best, s_count)
    frame_best = np.empty((emis.shape[0], s_count))
    for t in range(emis.shape[0]):
        for s in range(s_count):
            m = emis[t, s, 0]
            for i in range(1, k):
                m = max(m, emis[t, s, i])
            frame_best[t, s] = m
    chosen = np.empty((n, n_best), np.int64)
    scores = np.empty((n, n_best))
    runs = np.zeros(n, np.int64)
    bound = np.empty(s_count)
    delta, new, none = np.empty(k), np.empty(k), np.empty((0, k), np.int64)
    for t in range(n):
        bound[:] = path_bound
        for j in range(length):
            for s in range(s_count):
                bound[s] += frame_best[t + j, s]
        for s in range(s_count):                          # rounding margin: stays an upper bound
            bound[s] += 1e-9 * (abs(bound[s]) + 1.0)
        top_s = np.full(n_best, s_count)
        top_v = np.full(n_best, -np.inf)
        for s in np.argsort(-bound, kind="mergesort"):
            if runs[t] >= n_best and bound[s] < top_v[n_best - 1]:
                break
            v = _viterbi(emis, t, s, logstart, logtrans, length, delta, new, none)
            runs[t] += 1
            i = n_best                                     # insert, keeping (score desc, index)
            while i > 0 and (v > top_v[i - 1] or (v == top_v[i - 1] and s < top_s[i - 1])):
                i -= 1
            if i < n_best:
                top_v[i + 1:] = top_v[i:n_best - 1].copy()
                top_s[i + 1:] = top_s[i:n_best - 1].copy()
                top_v[i], top_s[i] = v, s
        chosen[t], scores[t] = top_s, top_v
    return chosen, scores, runs


@njit(cache=True)
def window_paths(emis, chosen, logstart, logtrans, length):
    """Viterbi state paths (N, length) of every window under its chosen subset (N,)."""
    n, k = emis.shape[0] - length + 1, emis.shape[2]
    paths = np.empty((n, length), np.int64)
    back = np.empty((length, k), np.int64)
    delta, new = np.empty(k), np.empty(k)
    for t in range(n):
        _viterbi(emis, t, chosen[t], logstart, logtrans, length, delta, new, back)
        state = delta.argmax()
        paths[t, length - 1] = state
        for j in range(length - 1, 0, -1):
            state = back[j, state]
            paths[t, j - 1] = state
    return paths


@njit(cache=True)
def _logsumexp(v):
    """log(sum(exp(v))) of a vector, without temporaries."""
    m = -np.inf
    for x in v:
        m = max(m, x)
    if m == -np.inf:
        return m
    acc = 0.0
    for x in v:
        if x > -np.inf:
            acc += np.exp(x - m)
    return m + np.log(acc)


@njit(cache=True)
def _normalise(v):
    """Turn log-weights v into their normalised exponentials in place.

    Returns (m, acc) with logsumexp(v) = m + log(acc) and 1 <= acc <= len(v), so that products
    of acc over a window need one log, not one per frame.
    """
    m = -np.inf
    for x in v:
        m = max(m, x)
    acc = 0.0
    for i in range(v.shape[0]):
        if v[i] == m:
            v[i] = 1.0
        else:
            v[i] = np.exp(v[i] - m) if v[i] > -np.inf else 0.0
        acc += v[i]
    for i in range(v.shape[0]):
        v[i] /= acc
    return m, acc


@njit(cache=True)
def _log_gauss(x, mean, prec, const):
    """log N(x; mean, diag 1 / prec) for vectors (D,); const = log normaliser."""
    acc = 0.0
    for d in range(x.shape[0]):
        acc += (x[d] - mean[d]) ** 2 * prec[d]
    return const - 0.5 * acc


def gauss_terms(variances: np.ndarray):
    """Precisions (..., D) and log normalisers (...) of diagonal Gaussians (..., D)."""
    return 1.0 / variances, -0.5 * (np.log(variances).sum(-1) + variances.shape[-1] * _LOG2PI)


@njit(cache=True)
def _forward_backward_scaled(start, trans, logm, acc, alpha, beta, b, scale):
    """Forward-backward with per-frame scaling, in probabilities (few exp / log calls).

    start (K,) and trans (K, K) probabilities; state log-likelihoods log b = logm + log(acc),
    both (W, K). Leaves the state posteriors in alpha (W, K); returns the log-likelihood, or
    -inf if a scale underflowed to zero. b (W, K) and scale (W,) are scratch.
    """
    w, k = logm.shape
    loglik, prod = 0.0, 1.0
    for t in range(w):
        mx = logm[t].max()
        if mx == -np.inf:
            return -np.inf
        for i in range(k):
            b[t, i] = acc[t, i] * (1.0 if logm[t, i] == mx else np.exp(logm[t, i] - mx))
        loglik += mx
    for t in range(w):
        total = 0.0
        for j in range(k):
            if t == 0:
                v = start[j]
            else:
                v = 0.0
                for i in range(k):
                    v += alpha[t - 1, i] * trans[i, j]
            alpha[t, j] = v * b[t, j]
            total += alpha[t, j]
        if not total > 0.0:
            return -np.inf
        scale[t] = total
        for j in range(k):
            alpha[t, j] /= total
        prod *= total
        if prod < 1e-250:                 # fold into the log before the product underflows
            loglik += np.log(prod)
            prod = 1.0
    loglik += np.log(prod)
    beta[w - 1] = 1.0
    for t in range(w - 2, -1, -1):
        for i in range(k):
            v = 0.0
            for j in range(k):
                v += trans[i, j] * b[t + 1, j] * beta[t + 1, j]
            beta[t, i] = v / scale[t + 1]
    for t in range(w):
        total = 0.0
        for i in range(k):
            alpha[t, i] *= beta[t, i]
            total += alpha[t, i]
        for i in range(k):
            alpha[t, i] /= total
    return loglik


@njit(cache=True)
def _forward_backward_log(logstart, logtrans, logb, alpha, beta):
    """Forward-backward in log space; leaves the state posteriors in alpha, returns loglik."""
    w, k = logb.shape
    tmp = np.empty(k)
    for i in range(k):
        alpha[0, i] = logstart[i] + logb[0, i]
    for t in range(1, w):
        for j in range(k):
            for i in range(k):
                tmp[i] = alpha[t - 1, i] + logtrans[i, j]
            alpha[t, j] = _logsumexp(tmp) + logb[t, j]
    beta[w - 1] = 0.0
    for t in range(w - 2, -1, -1):
        for i in range(k):
            for j in range(k):
                tmp[j] = logtrans[i, j] + logb[t + 1, j] + beta[t + 1, j]
            beta[t, i] = _logsumexp(tmp)
    loglik = _logsumexp(alpha[w - 1])
    for t in range(w):
        for i in range(k):
            alpha[t, i] = np.exp(alpha[t, i] + beta[t, i] - loglik)
    return loglik


@njit(cache=True)
def _e_step(o, s, path, c_logw, c_means, c_prec, c_const, v_start, v_logstart, v_trans,
            v_logtrans, v_logw, v_means, v_prec, v_const, h, hv, comp, logm, acc, logb, alpha,
            beta, scale):
    """E-step of the inversion for one window o (W, Dv) of subset s with audio path (W,).

    Paper eqs. 1 and 3: h[t, k] = c_k N(o_t; mu_k, S_k) / sum_k' (...), the posterior of
    coupling component k of the audio state path[t]'s GMM b^av. Paper eqs. 2 and 4:
    hv[t, i, l] = H_til = P(visual state i at t | o) * c_il N(o_t; mu_il, S_il) / b_i(o_t),
    by forward-backward on the visual HMM (eq. 4 prints b_il(o^a_t): it is o^v_t).
    comp, logm, acc, logb, alpha, beta, scale: scratch of the visual part. Returns
    (log P(o | audio path), log P(o | visual HMM)), the two terms of the objective L.
    """
    w = o.shape[0]
    kc, kv, mv = h.shape[1], hv.shape[1], hv.shape[2]
    coupling, prod = 0.0, 1.0
    for t in range(w):
        a = path[t]
        for c in range(kc):
            h[t, c] = c_logw[s, a, c] + _log_gauss(o[t], c_means[s, a, c], c_prec[s, a, c],
                                                   c_const[s, a, c])
        top, z = _normalise(h[t])
        coupling += top
        prod *= z
    coupling += np.log(prod)
    for t in range(w):                    # comp: each state's mixture responsibilities
        for i in range(kv):
            for m in range(mv):
                comp[t, i, m] = v_logw[s, i, m] + _log_gauss(o[t], v_means[s, i, m],
                                                             v_prec[s, i, m], v_const[s, i, m])
            logm[t, i], acc[t, i] = _normalise(comp[t, i])
    visual = _forward_backward_scaled(v_start[s], v_trans[s], logm, acc, alpha, beta, logb,
                                      scale)
    if not np.isfinite(visual):           # every reachable state underflowed: in log space
        for t in range(w):
            for i in range(kv):
                logb[t, i] = logm[t, i] + np.log(acc[t, i])
        visual = _forward_backward_log(v_logstart[s], v_logtrans[s], logb, alpha, beta)
    for t in range(w):
        for i in range(kv):
            for m in range(mv):
                hv[t, i, m] = alpha[t, i] * comp[t, i, m]
    return coupling, visual


@njit(cache=True)
def _m_step(o, s, path, h, hv, c_pm, c_prec, v_pm, v_prec, k1, k2, num, den, prec):
    """Paper eq. 5: every frame t of the window o (W, Dv) becomes, in place,

        o_t = [k1 sum_k h_tk P_k mu_k + k2 sum_il H_til P_il mu_il]
              / [k1 sum_k h_tk P_k + k2 sum_il H_til P_il],

    P = diagonal precisions, (P_k, mu_k) the coupling Gaussians of audio state u_t = path[t]
    of subset s, (P_il, mu_il) the visual Gaussians; h (W, Kc) and hv (W, Kv, Mv) from the
    E-step. c_pm / v_pm hold P mu. The denominator, the precision of frame t's Gaussian
    (times k1 + k2), goes to prec (W, Dv); num, den (Dv,) are scratch. Returns the largest
    change of a coordinate.
    """
    w, dv = o.shape
    kc, kv, mv = h.shape[1], hv.shape[1], hv.shape[2]
    moved = 0.0
    for t in range(w):
        a = path[t]
        num[:] = 0.0
        den[:] = 0.0
        for c in range(kc):
            p = k1 * h[t, c]
            for d in range(dv):
                num[d] += p * c_pm[s, a, c, d]
                den[d] += p * c_prec[s, a, c, d]
        for i in range(kv):
            for m in range(mv):
                p = k2 * hv[t, i, m]
                for d in range(dv):
                    num[d] += p * v_pm[s, i, m, d]
                    den[d] += p * v_prec[s, i, m, d]
        for d in range(dv):
            v = num[d] / den[d]
            moved = max(moved, abs(v - o[t, d]))
            o[t, d] = v
            prec[t, d] = den[d]
    return moved


@njit(cache=True)
def invert_windows(o, chosen, paths, c_logw, c_means, c_prec, c_pm, c_const, v_start,
                   v_logstart, v_trans, v_logtrans, v_logw, v_means, v_prec, v_pm, v_const, k1,
                   k2, tol, max_iter):
    """EM inversion of every window, in place on the start windows o (N, W, Dv).

    Parameters are the bank's stacked log-weights, means, precisions, precision x mean and
    log normalisers (:func:`gauss_terms`) of the coupling (c_) and visual (v_) Gaussians, and
    the visual HMMs' start / transition probabilities and their logs, indexed by the chosen
    subset (N,) and the audio state path (N, W). Array expressions are kept out of this
    function: each one multiplies numba's compile time.
    Returns (objective (max_iter + 1, N), the L after each iteration, a stopped window
    keeping its last value; iterations (N,); precisions (N, W, Dv) of each frame's Gaussian
    in the last M-step, times k1 + k2, zero without one).
    """
    n, w, dv = o.shape
    kc, kv, mv = c_logw.shape[2], v_logw.shape[1], v_logw.shape[2]
    objective = np.empty((max_iter + 1, n))
    iterations = np.zeros(n, np.int64)
    prec = np.zeros((n, w, dv))
    h, hv = np.empty((w, kc)), np.empty((w, kv, mv))
    comp, logm, acc, logb = (np.empty((w, kv, mv)), np.empty((w, kv)), np.empty((w, kv)),
                             np.empty((w, kv)))
    alpha, beta, scale = np.empty((w, kv)), np.empty((w, kv)), np.empty(w)
    num, den = np.empty(dv), np.empty(dv)
    for q in range(n):
        s, path, x = chosen[q], paths[q], o[q]
        active = True
        it = 0
        while True:
            cl, vl = _e_step(x, s, path, c_logw, c_means, c_prec, c_const, v_start,
                             v_logstart, v_trans, v_logtrans, v_logw, v_means, v_prec, v_const,
                             h, hv, comp, logm, acc, logb, alpha, beta, scale)
            objective[it, q] = k1 * cl + k2 * vl
            if it == max_iter or not active:
                break
            moved = _m_step(x, s, path, h, hv, c_pm, c_prec, v_pm, v_prec, k1, k2, num, den,
                            prec[q])
            it += 1
            active = moved >= tol
        iterations[q] = it
        for later in range(it + 1, max_iter + 1):
            objective[later, q] = objective[it, q]
    return objective, iterations, prec


@njit(cache=True)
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


@njit(cache=True)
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


@njit(cache=True)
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


@njit(cache=True)
def fixed_lag_mlpg(means, precisions, q1, q2, r1, r2, predicted, lag, history):
    """Fixed-lag MLPG of every frame (see :func:`avmap.trajectory.fixed_lag`): frame t of
    the trajectory over frames t - history .. t + lag whose static Gaussians combine, by
    precision (precisions averaged), the windows (T, W, D) centred on c <= t + lag - h that
    cover each frame. Dynamic features: mean 0 with precisions q1, q2 (D,); with
    ``predicted``, where such windows cover a frame at an inner position, the mean of their
    deltas there with precisions r1, r2 (D,) (:func:`avmap.trajectory.window_deltas`).
    A frame f <= t + lag - 2h has all its windows by then: its Gaussians are computed once,
    only the last 2h frames of each system again. Returns (T, D)."""
    t_count, w, d = means.shape
    h = w // 2
    out = np.empty((t_count, d))
    full = np.empty((5, t_count, d))             # m0, p0, m1, m2, inner with every window
    for f in range(t_count):
        for k in range(d):
            full[0, f, k], full[1, f, k], full[2, f, k], full[3, f, k], inner = \
                _covering(means, precisions, f, k, t_count)
            full[4, f, k] = inner
    size = history + lag + 1
    m0, p0, m1, p1, m2, p2 = (np.empty(size), np.empty(size), np.empty(size), np.empty(size),
                              np.empty(size), np.empty(size))
    main, off1, off2, rhs, col = (np.empty(size), np.empty(size), np.empty(size),
                                  np.empty(size), np.empty(size))
    for t in range(t_count):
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
            out[t, k] = col[t - lo]
    return out


@njit(cache=True)
def sequence_viterbi(scores, log_transitions):
    """Best label sequence (T,) under per-frame scores (T, S) and log transitions (S, S)
    (from row to column); ties go to the lowest index, as numpy's argmax."""
    t_count, s = scores.shape
    into = log_transitions.T.copy()             # (to, from): rows read contiguously
    delta, new = scores[0].copy(), np.empty(s)
    back = np.zeros((t_count, s), np.int64)
    for i in range(1, t_count):
        for b in range(s):
            best, arg = -np.inf, 0
            row = into[b]
            for a in range(s):
                v = delta[a] + row[a]
                if v > best:
                    best, arg = v, a
            new[b] = best + scores[i, b]
            back[i, b] = arg
        delta[:] = new
    out = np.zeros(t_count, np.int64)
    out[-1] = np.argmax(delta)
    for i in range(t_count - 1, 0, -1):
        out[i - 1] = back[i, out[i]]
    return out
