"""HMM numerics, once for the package: log-sum-exp, diagonal log-Gaussians, Viterbi,
forward-backward (scaled, in log space, and 32 windows side by side) and Baum-Welch's sums,
compiled with numba where speed needs it, plus the array versions that work on N windows at
once in numpy.

Log-probabilities use -inf for impossible transitions. Functions are compiled on first use
and cached on disk. These recursions over 13 frames and 3-4 states are too small for numpy
to vectorise well: the callers (training in :mod:`avmap.model.fhmm`, subset choice in
:mod:`avmap.synthesis.subsets`, the inversion's E-step in :mod:`avmap.synthesis._em`) pass
plain float64 / int64 arrays. Bulk work is laid out for SIMD: ``lane_*`` functions run LANES
windows side by side (arrays (..., L)), the all-subset window scores a lane per subset; every
lane performs the scalar code's operations in its order, so the results are the same bit for
bit.

Shapes: emis (T, S, K) frame log-likelihoods under state K of subset S; windows of
``length`` frames slide over T, so N = T - length + 1 windows.
"""
from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

LOG2PI = np.log(2.0 * np.pi)
# exp: Cody-Waite split of ln 2 and the rational approximation's coefficients (Cephes, Moshier)
_LOG2E = 1.4426950408889634
_LN2_HI, _LN2_LO = 6.93145751953125e-1, 1.42860682030941723212e-6
_EXP_P = (1.26177193074810590878e-4, 3.02994407707441961300e-2, 9.99999999999999999910e-1)
_EXP_Q = (3.00198505138664455042e-6, 2.52448340349684104192e-3, 2.27265548208155028766e-1,
          2.00000000000000000009e0)


@intrinsic
def _as_float(typingctx, bits):
    """The float64 whose IEEE-754 bits are the int64 ``bits`` (a bit cast)."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())
    return types.float64(types.int64), codegen


@njit(cache=True, inline="always")
def fast_exp(x):
    """exp(x) for x <= 0 (or -inf) in plain arithmetic, so that loops over SIMD lanes
    vectorise it (numba calls libm's exp one value at a time: 10 against 2.5 ns a value,
    measured). x = n ln 2 + r, |r| <= ln 2 / 2; e^r by Cephes' rational approximation;
    2^n put in the exponent bits. Within 2 ulp of libm's on [-708, 0] (85 % of 10^6 values
    identical), exp(0) = 1 exactly, and 0 below -708 (e^-708 = 3e-308: a weight that
    changes no sum it enters)."""
    v = max(x, -708.0)
    n = np.floor(_LOG2E * v + 0.5)
    r = (v - n * _LN2_HI) - n * _LN2_LO
    rr = r * r
    p = r * ((_EXP_P[0] * rr + _EXP_P[1]) * rr + _EXP_P[2])
    e = 1.0 + 2.0 * p / ((((_EXP_Q[0] * rr + _EXP_Q[1]) * rr + _EXP_Q[2]) * rr + _EXP_Q[3]) - p)
    y = e * _as_float((np.int64(n) + 1023) << 52)
    return y if x >= -708.0 else 0.0


@njit(cache=True, nogil=True)
def normalise(v):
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
            v[i] = fast_exp(v[i] - m)
        acc += v[i]
    for i in range(v.shape[0]):
        v[i] /= acc
    return m, acc


def gauss_terms(variances: np.ndarray):
    """Precisions (..., D) and log normalisers (...) of diagonal Gaussians (..., D)."""
    return 1.0 / variances, -0.5 * (np.log(variances).sum(-1) + variances.shape[-1] * LOG2PI)


@njit(cache=True, nogil=True)
def quad_forms(xt, mean, prec, quad):
    """Each frame's (x_t - mean_t)' P_t (x_t - mean_t) into quad (W,), the W frames side by
    side: xt (Dv, W), mean and prec (Dv, W) or, the same for every frame, (Dv,). Summed over
    the dimensions in order d = 0, 1, ..., as every quadratic form of these kernels is (so
    the one-window EM, the lanes and Baum-Welch agree bit for bit)."""
    dv, w = xt.shape
    quad[:] = 0.0
    for d in range(dv):
        if mean.ndim == 1:
            mu, p = mean[d], prec[d]
            for t in range(w):
                quad[t] += (xt[d, t] - mu) ** 2 * p
        else:
            for t in range(w):
                quad[t] += (xt[d, t] - mean[d, t]) ** 2 * prec[d, t]


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
def window_viterbi(logstart, logtrans, logb):
    """:func:`viterbi`'s paths (N, W) and log-likelihoods (N,) of N windows of state
    log-likelihoods logb (N, W, K): each window the recursion of :func:`_viterbi` as a
    one-subset bank (ties to the lowest state, as numpy's argmax)."""
    n, w, k = logb.shape
    start, trans = logstart.reshape(1, k), logtrans.reshape(1, k, k)
    delta, new, back = np.empty(k), np.empty(k), np.zeros((w, k), np.int64)
    loglik, paths = np.empty(n), np.empty((n, w), np.int64)
    for q in range(n):
        loglik[q] = _viterbi(logb[q].reshape(w, 1, k), 0, 0, start, trans, w, delta, new,
                             back)
        paths[q, w - 1] = np.argmax(delta)
        for j in range(w - 1, 0, -1):
            paths[q, j - 1] = back[j, paths[q, j]]
    return loglik, paths


@njit(cache=True, nogil=True)
def window_scores(emis, logstart, logtrans, length):
    """Viterbi scores (N, S) of every window under every subset's audio HMM: the recursion of
    :func:`_viterbi` for all subsets at once (arrays (..., S), a SIMD lane per subset), the
    same operations per subset."""
    n, s_count, k = emis.shape[0] - length + 1, emis.shape[1], emis.shape[2]
    e = np.ascontiguousarray(emis.transpose(0, 2, 1))               # (T, K, S)
    start = np.ascontiguousarray(logstart.T)                        # (K, S)
    trans = np.ascontiguousarray(logtrans.transpose(1, 2, 0))       # (from, to, S)
    out = np.empty((n, s_count))
    delta, new = np.empty((k, s_count)), np.empty((k, s_count))
    for t in range(n):
        for i in range(k):
            for s in range(s_count):
                delta[i, s] = start[i, s] + e[t, i, s]
        for j in range(1, length):
            for b in range(k):
                for s in range(s_count):
                    new[b, s] = -np.inf
                for a in range(k):
                    for s in range(s_count):
                        v = delta[a, s] + trans[a, b, s]
                        if v > new[b, s]:
                            new[b, s] = v
                for s in range(s_count):
                    new[b, s] += e[t + j, b, s]
            delta[:] = new
        for s in range(s_count):
            m = delta[0, s]
            for i in range(1, k):
                m = max(m, delta[i, s])
            out[t, s] = m
    return out


@njit(cache=True, nogil=True)
def _insert(top_s, top_v, s, v):
    """Insert subset s with score v into the best-first lists top_s, top_v (n,), kept sorted
    by (score descending, index ascending); the last entry falls off."""
    n = top_s.shape[0]
    i = n
    while i > 0 and (v > top_v[i - 1] or (v == top_v[i - 1] and s < top_s[i - 1])):
        i -= 1
    if i < n:
        for j in range(n - 1, i, -1):
            top_v[j], top_s[j] = top_v[j - 1], top_s[j - 1]
        top_v[i], top_s[i] = v, s


@njit(cache=True, nogil=True)
def best_windows(emis, logstart, logtrans, length, path_bound, n_best):
    """The ``n_best`` best-scoring subsets of every window, best first: indices (N, n_best),
    their Viterbi scores (N, n_best), and the Viterbi runs done (N,).

    Exactly the first ``n_best`` of ``window_scores(...)`` sorted by descending score (lower
    index first on ties), found by branch and bound: a subset's score is at most
    ``path_bound[s]`` (its best transition path, (S,)) plus the sum over the window of each
    frame's best state log-likelihood. The ``n_best`` subsets of highest bound are scored
    first; then every other subset whose bound reaches the n_best-th best score so far (the
    rest cannot enter the list). Two passes over the subsets, no sort.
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
    first_s, first_v = np.empty(n_best, np.int64), np.empty(n_best)
    first = np.zeros(s_count, np.bool_)
    delta, new, none = np.empty(k), np.empty(k), np.empty((0, k), np.int64)
    for t in range(n):
        bound[:] = path_bound
        for j in range(length):
            for s in range(s_count):
                bound[s] += frame_best[t + j, s]
        for s in range(s_count):                          # rounding margin: stays an upper bound
            bound[s] += 1e-9 * (abs(bound[s]) + 1.0)
        first_s[:], first_v[:] = s_count, -np.inf
        for s in range(s_count):
            if bound[s] > first_v[n_best - 1]:           # (rarely true: no call otherwise)
                _insert(first_s, first_v, s, bound[s])
        top_s = np.full(n_best, s_count)
        top_v = np.full(n_best, -np.inf)
        for s in first_s:
            first[s] = True
            _insert(top_s, top_v, s, _viterbi(emis, t, s, logstart, logtrans, length, delta,
                                               new, none))
        for s in range(s_count):
            if bound[s] < top_v[n_best - 1] or first[s]:
                continue
            _insert(top_s, top_v, s, _viterbi(emis, t, s, logstart, logtrans, length, delta,
                                               new, none))
            runs[t] += 1
        runs[t] += n_best
        first[first_s] = False
        chosen[t], scores[t] = top_s, top_v
    return chosen, scores, runs


@njit(cache=True, nogil=True)
def window_paths(emis, chosen, logstart, logtrans, length):
    """Viterbi state paths (N, R, length) of every window under each of its R chosen
    subsets (N, R)."""
    n, k = emis.shape[0] - length + 1, emis.shape[2]
    paths = np.empty((n, chosen.shape[1], length), np.int64)
    back = np.empty((length, k), np.int64)
    delta, new = np.empty(k), np.empty(k)
    for t in range(n):
        for r in range(chosen.shape[1]):
            _viterbi(emis, t, chosen[t, r], logstart, logtrans, length, delta, new, back)
            state = delta.argmax()
            paths[t, r, length - 1] = state
            for j in range(length - 1, 0, -1):
                state = back[j, state]
                paths[t, r, j - 1] = state
    return paths


@njit(cache=True, nogil=True)
def sequence_viterbi(scores, log_transitions):
    """Best label sequence (T,) under per-frame scores (T, S) and log transitions (S, S)
    (from row to column); ties go to the lowest index, as numpy's argmax.

    Sparse in the transitions, exactly: each row's smallest value is its base (add-one
    smoothing gives every unseen transition of a row the same one); the other entries are
    its exceptions, listed per column. A column's best predecessor is then the better (lower
    index on ties) of the first of the K best delta + base that is not one of its exceptions
    (a scan of its non-exceptions if all K are) and its exceptions: per step O(S K) plus the
    exceptions, not O(S^2). Every value compared is the one the dense recursion adds.
    """
    t_count, s = scores.shape
    base = np.empty(s)
    for a in range(s):
        base[a] = log_transitions[a].min()
    exception = np.zeros((s, s), np.bool_)           # [to, from]
    start = np.zeros(s + 1, np.int64)
    for a in range(s):
        for b in range(s):
            if log_transitions[a, b] != base[a]:
                exception[b, a] = True
                start[b + 1] += 1
    start = np.cumsum(start)
    exc_from = np.empty(start[s], np.int64)
    exc_value = np.empty(start[s])
    fill = start[:s].copy()
    for b in range(s):
        for a in range(s):
            if exception[b, a]:
                exc_from[fill[b]], exc_value[fill[b]] = a, log_transitions[a, b]
                fill[b] += 1
    k = min(8, s)
    top_a, top_u = np.empty(k, np.int64), np.empty(k)
    delta, new, u = scores[0].copy(), np.empty(s), np.empty(s)
    back = np.zeros((t_count, s), np.int64)
    for i in range(1, t_count):
        top_a[:], top_u[:] = s, -np.inf
        for a in range(s):
            u[a] = delta[a] + base[a]
            if u[a] > top_u[k - 1] or (u[a] == top_u[k - 1] and a < top_a[k - 1]):
                _insert(top_a, top_u, a, u[a])
        for b in range(s):
            best, arg, found = -np.inf, s, False
            for j in range(k):
                if not exception[b, top_a[j]]:
                    best, arg, found = top_u[j], top_a[j], True
                    break
            if not found:
                for a in range(s):
                    if not exception[b, a] and (u[a] > best or (u[a] == best and a < arg)):
                        best, arg = u[a], a
            for e in range(start[b], start[b + 1]):
                a = exc_from[e]
                v = delta[a] + exc_value[e]
                if v > best or (v == best and a < arg):
                    best, arg = v, a
            new[b] = best + scores[i, b]
            back[i, b] = arg
        delta[:] = new
    out = np.zeros(t_count, np.int64)
    out[-1] = np.argmax(delta)
    for i in range(t_count - 1, 0, -1):
        out[i - 1] = back[i, out[i]]
    return out
@njit(cache=True, nogil=True)
def forward_backward_scaled(start, trans, logm, acc, alpha, beta, b, scale, xi):
    """Forward-backward with per-frame scaling, in probabilities (few exp / log calls).

    start (K,) and trans (K, K) probabilities; state log-likelihoods log b = logm + log(acc),
    both (W, K). Leaves the state posteriors in alpha (W, K) and adds the transitions'
    posteriors summed over the frames to xi (K, K) (shape (0, 0): not wanted); returns the
    log-likelihood, or -inf if a forward scale or a posterior's normaliser underflowed to zero
    (xi untouched). b (W, K) and scale (W,) are scratch.
    """
    w, k = logm.shape
    loglik, prod = 0.0, 1.0
    for t in range(w):
        mx = logm[t].max()
        if mx == -np.inf:
            return -np.inf
        for i in range(k):
            b[t, i] = acc[t, i] * (1.0 if logm[t, i] == mx else fast_exp(logm[t, i] - mx))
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
        if total < 1e-50:                 # would underflow the product: straight to the log
            loglik += np.log(total)
        else:
            prod *= total
            if prod < 1e-250:             # fold into the log before the product underflows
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
    if xi.shape[0] > 0:
        for t in range(w):                # xi only from a complete pass (see below)
            total = 0.0
            for i in range(k):
                total += alpha[t, i] * beta[t, i]
            if not total > 0.0:
                return -np.inf
        for t in range(w - 1):
            for i in range(k):
                for j in range(k):
                    xi[i, j] += alpha[t, i] * trans[i, j] * b[t + 1, j] * beta[t + 1, j] \
                        / scale[t + 1]
    for t in range(w):
        total = 0.0
        for i in range(k):
            alpha[t, i] *= beta[t, i]
            total += alpha[t, i]
        if not total > 0.0:               # the backward pass underflowed
            return -np.inf
        for i in range(k):
            alpha[t, i] /= total
    return loglik


@njit(cache=True, nogil=True)
def log_passes(logstart, logtrans, logb, alpha, beta):
    """The log-space forward and backward variables of one window, into alpha and beta (W, K),
    from the state log-likelihoods logb (W, K) under logstart (K,) and logtrans (K, K); returns
    the window's log-likelihood. Each sum over states is a left-to-right chain of logaddexp, as
    numpy's ``np.logaddexp.reduce`` does it (equal to it bit for bit)."""
    w, k = logb.shape
    for i in range(k):
        alpha[0, i] = logstart[i] + logb[0, i]
    for j in range(1, w):
        for b in range(k):
            acc = alpha[j - 1, 0] + logtrans[0, b]
            for a in range(1, k):
                acc = np.logaddexp(acc, alpha[j - 1, a] + logtrans[a, b])
            alpha[j, b] = acc + logb[j, b]
    beta[w - 1] = 0.0
    for j in range(w - 2, -1, -1):
        for a in range(k):
            acc = logtrans[a, 0] + (logb[j + 1, 0] + beta[j + 1, 0])
            for b in range(1, k):
                acc = np.logaddexp(acc, logtrans[a, b] + (logb[j + 1, b] + beta[j + 1, b]))
            beta[j, a] = acc
    acc = alpha[w - 1, 0]
    for i in range(1, k):
        acc = np.logaddexp(acc, alpha[w - 1, i])
    return acc


@njit(cache=True, nogil=True)
def forward_backward_log(logstart, logtrans, logb, alpha, beta, xi):
    """Forward-backward in log space (:func:`log_passes`); leaves the state posteriors in
    alpha, adds the summed transition posteriors to xi (K, K) (shape (0, 0): not wanted),
    returns loglik."""
    w, k = logb.shape
    loglik = log_passes(logstart, logtrans, logb, alpha, beta)
    if xi.shape[0] > 0:
        for t in range(w - 1):
            for i in range(k):
                for j in range(k):
                    xi[i, j] += np.exp(alpha[t, i] + logtrans[i, j] + logb[t + 1, j]
                                       + beta[t + 1, j] - loglik)
    for t in range(w):
        for i in range(k):
            alpha[t, i] = np.exp(alpha[t, i] + beta[t, i] - loglik)
    return loglik


@njit(cache=True, nogil=True)
def hmm_posteriors(start, trans, logstart, logtrans, comp, logm, acc, logb, alpha, beta, scale,
                    xi):
    """Posteriors of W frames under a GMM-HMM of K states with M components, from comp
    (W, K, M), each component's log-weight plus log-likelihood of the frame; start / trans
    probabilities (K,), (K, K) and their logs.

    Leaves the state posteriors in alpha (W, K) and each state's component responsibilities
    in comp, adds the summed transition posteriors to xi (K, K) (shape (0, 0): not wanted)
    and returns the log-likelihood. Scaled forward-backward in probabilities, in log space
    where every reachable state underflows. logm, acc, logb, beta (W, K), scale (W,): scratch.
    """
    w, k = logm.shape
    for t in range(w):
        for i in range(k):
            logm[t, i], acc[t, i] = normalise(comp[t, i])
    loglik = forward_backward_scaled(start, trans, logm, acc, alpha, beta, logb, scale, xi)
    if not np.isfinite(loglik):           # every reachable state underflowed: in log space
        loglik = log_space_posteriors(logstart, logtrans, logm, acc, logb, alpha, beta, xi)
    return loglik


@njit(cache=True, nogil=True)
def log_space_posteriors(logstart, logtrans, logm, acc, logb, alpha, beta, xi):
    """:func:`forward_backward_log` of the state log-likelihoods logm + log(acc) (W, K), the
    fallback where the scaled pass underflows; logb (W, K) receives them."""
    w, k = logm.shape
    for t in range(w):
        for i in range(k):
            logb[t, i] = logm[t, i] + np.log(acc[t, i])
    return forward_backward_log(logstart, logtrans, logb, alpha, beta, xi)


@njit(cache=True, nogil=True)
def log_forward_backward(logstart, logtrans, logb):
    """Log-space forward and backward variables (N, W, K) of N windows of state
    log-likelihoods logb (N, W, K) under logstart (K,) and logtrans (K, K), and their
    log-likelihoods (N,): :func:`log_passes` of each window."""
    n, w, k = logb.shape
    alpha, beta = np.empty((n, w, k)), np.zeros((n, w, k))
    loglik = np.empty(n)
    for q in range(n):
        loglik[q] = log_passes(logstart, logtrans, logb[q], alpha[q], beta[q])
    return loglik, alpha, beta


@njit(cache=True, nogil=True)
def baum_welch_sums(x, start, trans, logstart, logtrans, logw, means, prec, const):
    """The E-step of Baum-Welch over N windows x (N, W, D) of a diagonal GMM-HMM, summed over
    the windows: K states of M components (a Gaussian HMM: M = 1) of log-weights logw (K, M),
    means and precisions (K, M, D), log normalisers const (K, M); start / trans probabilities
    (K,), (K, K) and their logs. Returns (total log-likelihood, first-frame state posteriors
    (K,), transition posteriors (K, K), component occupancies (K, M), their weighted sums of
    x and of x ** 2 (K, M, D)).

    Each Gaussian's quadratic forms come from :func:`quad_forms`, a window's W frames side
    by side (the frame loop vectorises; one frame after the other, each addition waits on
    the one before)."""
    n, w, d = x.shape
    k, m = logw.shape
    mf, pf = means.reshape(k * m, d), prec.reshape(k * m, d)
    xt, quad = np.empty((d, w)), np.empty(w)
    comp = np.empty((w, k, m))
    logm, acc, logb, alpha, beta = (np.empty((w, k)), np.empty((w, k)), np.empty((w, k)),
                                    np.empty((w, k)), np.empty((w, k)))
    scale = np.empty(w)
    first, xi, occ = np.zeros(k), np.zeros((k, k)), np.zeros((k, m))
    s1, s2 = np.zeros((k, m, d)), np.zeros((k, m, d))
    total = 0.0
    for q in range(n):
        for t in range(w):
            for e in range(d):
                xt[e, t] = x[q, t, e]
        for j in range(k * m):
            quad_forms(xt, mf[j], pf[j], quad)
            i, c = j // m, j % m
            for t in range(w):
                comp[t, i, c] = logw[i, c] + (const[i, c] - 0.5 * quad[t])
        total += hmm_posteriors(start, trans, logstart, logtrans, comp, logm, acc, logb,
                                 alpha, beta, scale, xi)
        for i in range(k):
            first[i] += alpha[0, i]
        for t in range(w):
            for i in range(k):
                for c in range(m):
                    r = alpha[t, i] * comp[t, i, c]
                    occ[i, c] += r
                    for e in range(d):
                        v = x[q, t, e]
                        s1[i, c, e] += r * v
                        s2[i, c, e] += r * v * v
    return total, first, xi, occ, s1, s2


@njit(cache=True, nogil=True, error_model="numpy")
def lane_normalise(v, m, acc, e):
    """:func:`normalise` of every lane of log-weights v (K, L), in place; m, acc (L,) get
    each lane's (max, sum of exponentials); e (L,) is scratch. (exp(0) = 1 exactly, so the
    maximum needs no branch; error_model numpy: no zero-division checks in the loops.)"""
    k, nl = v.shape
    for l in range(nl):
        m[l], acc[l] = -np.inf, 0.0
    for i in range(k):
        for l in range(nl):
            m[l] = max(m[l], v[i, l])
    for i in range(k):
        for l in range(nl):
            e[l] = 0.0 if v[i, l] == m[l] else v[i, l] - m[l]
        for l in range(nl):
            e[l] = fast_exp(e[l])
        for l in range(nl):
            v[i, l] = e[l]
            acc[l] += e[l]
    for i in range(k):
        for l in range(nl):
            v[i, l] /= acc[l]


@njit(cache=True, nogil=True, error_model="numpy")
def lane_log_gauss(x, mean, prec, const, out):
    """log N(x; mean, diag 1 / prec) of every lane, out (L,) from x, mean, prec (D, L) and
    the log normalisers const (L,); the quadratic form summed as :func:`quad_forms` does."""
    d_count, nl = x.shape
    for l in range(nl):
        out[l] = 0.0
    for d in range(d_count):
        for l in range(nl):
            out[l] += (x[d, l] - mean[d, l]) ** 2 * prec[d, l]
    for l in range(nl):
        out[l] = const[l] - 0.5 * out[l]


@njit(cache=True, nogil=True, error_model="numpy")
def lane_forward_backward(start, trans, logm, acc, alpha, beta, b, scale, loglik, failed, v,
                           total, prod):
    """:func:`forward_backward_scaled` of every lane: start (K, L), trans (K, K, L), logm and
    acc (W, K, L); posteriors into alpha, log-likelihoods into loglik (L,), and failed (L,)
    True where the scalar version returns -inf (that lane's alpha is then meaningless).
    beta, b (W, K, L), scale (W, L), v, total, prod (L,) are scratch."""
    w, k, nl = logm.shape
    for l in range(nl):
        loglik[l], prod[l], failed[l] = 0.0, 1.0, False
    for t in range(w):
        for l in range(nl):
            v[l] = -np.inf
        for i in range(k):
            for l in range(nl):
                v[l] = max(v[l], logm[t, i, l])
        for l in range(nl):
            failed[l] |= v[l] == -np.inf
            loglik[l] += v[l]
        for i in range(k):
            for l in range(nl):
                total[l] = 0.0 if logm[t, i, l] == v[l] else logm[t, i, l] - v[l]
            for l in range(nl):
                total[l] = fast_exp(total[l])
            for l in range(nl):
                b[t, i, l] = acc[t, i, l] * total[l]
    for t in range(w):
        for l in range(nl):
            total[l] = 0.0
        for j in range(k):
            for l in range(nl):
                v[l] = start[j, l] if t == 0 else 0.0
            if t > 0:
                for i in range(k):
                    for l in range(nl):
                        v[l] += alpha[t - 1, i, l] * trans[i, j, l]
            for l in range(nl):
                alpha[t, j, l] = v[l] * b[t, j, l]
                total[l] += alpha[t, j, l]
        for l in range(nl):
            failed[l] |= not total[l] > 0.0
            scale[t, l] = total[l]
        for j in range(k):
            for l in range(nl):
                alpha[t, j, l] /= total[l]
        for l in range(nl):
            if total[l] < 1e-50:
                loglik[l] += np.log(total[l])
            else:
                prod[l] *= total[l]
                if prod[l] < 1e-250:
                    loglik[l] += np.log(prod[l])
                    prod[l] = 1.0
    for l in range(nl):
        loglik[l] += np.log(prod[l])
    for i in range(k):
        for l in range(nl):
            beta[w - 1, i, l] = 1.0
    for t in range(w - 2, -1, -1):
        for i in range(k):
            for l in range(nl):
                v[l] = 0.0
            for j in range(k):
                for l in range(nl):
                    v[l] += trans[i, j, l] * b[t + 1, j, l] * beta[t + 1, j, l]
            for l in range(nl):
                beta[t, i, l] = v[l] / scale[t + 1, l]
    for t in range(w):
        for l in range(nl):
            total[l] = 0.0
        for i in range(k):
            for l in range(nl):
                alpha[t, i, l] *= beta[t, i, l]
                total[l] += alpha[t, i, l]
        for l in range(nl):
            failed[l] |= not total[l] > 0.0
        for i in range(k):
            for l in range(nl):
                alpha[t, i, l] /= total[l]


# Array versions: N windows at once


def logsumexp(a: np.ndarray, axis: int) -> np.ndarray:
    """log(sum(exp(a))) over ``axis``, stable for -inf entries (a single ufunc reduction).

    Replaces scipy.special.logsumexp, whose per-call overhead (~150 us) dominated the
    per-window EM of streaming synthesis.
    """
    return np.logaddexp.reduce(a, axis=axis)


def log_normal_diag(x: np.ndarray, mean: np.ndarray, var: np.ndarray) -> np.ndarray:
    """log N(x; mean, diag var) over the last axis, with numpy broadcasting."""
    return -0.5 * ((((x - mean) ** 2) / var).sum(-1) + np.log(var).sum(-1)
                   + x.shape[-1] * np.log(2 * np.pi))


def forward_backward(logstart: np.ndarray, logtrans: np.ndarray, logb: np.ndarray):
    """Forward-backward in log space for N windows at once.

    logb: state log-likelihoods (N, W, K); logstart (K,) and logtrans (K, K). Returns
    (loglik (N,), state posteriors gamma (N, W, K), alpha, beta); the recursions compiled
    (:func:`avmap.log_forward_backward`, equal to numpy's logaddexp reductions).
    """
    c = lambda a: np.ascontiguousarray(a, dtype=np.float64)
    loglik, alpha, beta = log_forward_backward(c(logstart), c(logtrans), c(logb))
    return loglik, np.exp(alpha + beta - loglik[:, None, None]), alpha, beta


def viterbi(logstart: np.ndarray, logtrans: np.ndarray, logb: np.ndarray):
    """Most likely state paths of N windows at once: logb (N, W, K) state log-likelihoods,
    logstart (K,), logtrans (K, K). Returns (log-likelihoods (N,), paths (N, W)):
    :func:`_viterbi` of each window (compiled: :func:`window_viterbi`)."""
    c = lambda a: np.ascontiguousarray(a, dtype=np.float64)
    return window_viterbi(c(logstart), c(logtrans), c(logb))
