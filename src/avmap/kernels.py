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
Bulk work is laid out for SIMD: the EM runs LANES windows side by side (arrays (..., L),
:func:`_invert_lanes`), the all-subset window scores a lane per subset; every lane performs
the scalar code's operations in its order, so the results are the same bit for bit.

Shapes: emis (T, S, K) frame log-likelihoods under state K of subset S; windows of
``length`` frames slide over T, so N = T - length + 1 windows.
"""
from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

_LOG2PI = np.log(2.0 * np.pi)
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
def _exp(x):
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


@njit(cache=True, nogil=True)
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
            v[i] = _exp(v[i] - m)
        acc += v[i]
    for i in range(v.shape[0]):
        v[i] /= acc
    return m, acc


def gauss_terms(variances: np.ndarray):
    """Precisions (..., D) and log normalisers (...) of diagonal Gaussians (..., D)."""
    return 1.0 / variances, -0.5 * (np.log(variances).sum(-1) + variances.shape[-1] * _LOG2PI)


@njit(cache=True, nogil=True)
def _forward_backward_scaled(start, trans, logm, acc, alpha, beta, b, scale, xi):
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
            b[t, i] = acc[t, i] * (1.0 if logm[t, i] == mx else _exp(logm[t, i] - mx))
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
def _forward_backward_log(logstart, logtrans, logb, alpha, beta, xi):
    """Forward-backward in log space; leaves the state posteriors in alpha, adds the summed
    transition posteriors to xi (K, K) (shape (0, 0): not wanted), returns loglik."""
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
def _hmm_posteriors(start, trans, logstart, logtrans, comp, logm, acc, logb, alpha, beta, scale,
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
            logm[t, i], acc[t, i] = _normalise(comp[t, i])
    loglik = _forward_backward_scaled(start, trans, logm, acc, alpha, beta, logb, scale, xi)
    if not np.isfinite(loglik):           # every reachable state underflowed: in log space
        loglik = _log_space_posteriors(logstart, logtrans, logm, acc, logb, alpha, beta, xi)
    return loglik


@njit(cache=True, nogil=True)
def _log_space_posteriors(logstart, logtrans, logm, acc, logb, alpha, beta, xi):
    """:func:`_forward_backward_log` of the state log-likelihoods logm + log(acc) (W, K), the
    fallback where the scaled pass underflows; logb (W, K) receives them."""
    w, k = logm.shape
    for t in range(w):
        for i in range(k):
            logb[t, i] = logm[t, i] + np.log(acc[t, i])
    return _forward_backward_log(logstart, logtrans, logb, alpha, beta, xi)


@njit(cache=True, nogil=True)
def _quad_forms(xt, mean, prec, quad):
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
def baum_welch_sums(x, start, trans, logstart, logtrans, logw, means, prec, const):
    """The E-step of Baum-Welch over N windows x (N, W, D) of a diagonal GMM-HMM, summed over
    the windows: K states of M components (a Gaussian HMM: M = 1) of log-weights logw (K, M),
    means and precisions (K, M, D), log normalisers const (K, M); start / trans probabilities
    (K,), (K, K) and their logs. Returns (total log-likelihood, first-frame state posteriors
    (K,), transition posteriors (K, K), component occupancies (K, M), their weighted sums of
    x and of x ** 2 (K, M, D)).

    Each Gaussian's quadratic forms come from :func:`_quad_forms`, a window's W frames side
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
            _quad_forms(xt, mf[j], pf[j], quad)
            i, c = j // m, j % m
            for t in range(w):
                comp[t, i, c] = logw[i, c] + (const[i, c] - 0.5 * quad[t])
        total += _hmm_posteriors(start, trans, logstart, logtrans, comp, logm, acc, logb,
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


@njit(cache=True, nogil=True)
def _e_step(o, xt, s, cw, cc, cm, cp, v_start, v_logstart, v_trans, v_logtrans, v_logw, v_means,
            v_prec, v_const, h, hv, comp, logm, acc, logb, alpha, beta, scale, quad, no_xi):
    """E-step of the inversion for one window o (W, Dv) of subset s.

    Paper eqs. 1 and 3: h[t, k] = c_k N(o_t; mu_k, S_k) / sum_k' (...), the posterior of
    coupling component k of the GMM b^av of audio state u_t; its log-weights cw and log
    normalisers cc (Kc, W), means cm and precisions cp (Kc, Dv, W) gathered along the path.
    Paper eqs. 2 and 4: hv[t, i, l] = H_til = P(visual state i at t | o) * c_il N(o_t; mu_il,
    S_il) / b_i(o_t), by forward-backward on the visual HMM (eq. 4 prints b_il(o^a_t): it is
    o^v_t). xt (Dv, W) receives o transposed; comp, logm, acc, logb, alpha, beta, scale,
    quad (W,): scratch; no_xi: an empty (0, 0) array. Returns
    (log P(o | audio path), log P(o | visual HMM)), the two terms of the objective L.
    """
    w, dv = o.shape
    kc, kv, mv = h.shape[1], hv.shape[1], hv.shape[2]
    for t in range(w):
        for d in range(dv):
            xt[d, t] = o[t, d]
    for c in range(kc):
        _quad_forms(xt, cm[c], cp[c], quad)
        for t in range(w):
            h[t, c] = cw[c, t] + (cc[c, t] - 0.5 * quad[t])
    coupling, prod = 0.0, 1.0
    for t in range(w):
        top, z = _normalise(h[t])
        coupling += top
        prod *= z
    coupling += np.log(prod)
    for i in range(kv):                   # comp: each state's mixture responsibilities
        for m in range(mv):
            _quad_forms(xt, v_means[s, i, m], v_prec[s, i, m], quad)
            for t in range(w):
                comp[t, i, m] = v_logw[s, i, m] + (v_const[s, i, m] - 0.5 * quad[t])
    visual = _hmm_posteriors(v_start[s], v_trans[s], v_logstart[s], v_logtrans[s], comp, logm,
                             acc, logb, alpha, beta, scale, no_xi)
    for t in range(w):
        for i in range(kv):
            for m in range(mv):
                hv[t, i, m] = alpha[t, i] * comp[t, i, m]
    return coupling, visual


@njit(cache=True, nogil=True)
def _m_step(o, s, h, hv, cpm, cp, v_pm, v_prec, k1, k2, num, den, pw, prec):
    """Paper eq. 5: every frame t of the window o (W, Dv) becomes, in place,

        o_t = [k1 sum_k h_tk P_k mu_k + k2 sum_il H_til P_il mu_il]
              / [k1 sum_k h_tk P_k + k2 sum_il H_til P_il],

    P = diagonal precisions, (P_k, mu_k) the coupling Gaussians of audio state u_t, their
    P mu in cpm and P in cp (Kc, Dv, W) gathered along the path, (P_il, mu_il) the visual
    Gaussians of subset s (v_pm holds P mu); h (W, Kc) and hv (W, Kv, Mv) from the E-step.
    The denominator, the precision of frame t's Gaussian (times k1 + k2), goes to prec
    (W, Dv); num, den (Dv, W) and pw (W,), a Gaussian's weight per frame, are scratch (the
    frames side by side). Returns the largest change of a coordinate.
    """
    w, dv = o.shape
    kc, kv, mv = h.shape[1], hv.shape[1], hv.shape[2]
    num[:] = 0.0
    den[:] = 0.0
    for c in range(kc):
        for t in range(w):
            pw[t] = k1 * h[t, c]
        for d in range(dv):
            for t in range(w):
                num[d, t] += pw[t] * cpm[c, d, t]
                den[d, t] += pw[t] * cp[c, d, t]
    for i in range(kv):
        for m in range(mv):
            for t in range(w):
                pw[t] = k2 * hv[t, i, m]
            for d in range(dv):
                pm, pr = v_pm[s, i, m, d], v_prec[s, i, m, d]
                for t in range(w):
                    num[d, t] += pw[t] * pm
                    den[d, t] += pw[t] * pr
    moved = 0.0
    for t in range(w):
        for d in range(dv):
            v = num[d, t] / den[d, t]
            moved = max(moved, abs(v - o[t, d]))
            o[t, d] = v
            prec[t, d] = den[d, t]
    return moved


#: Windows :func:`invert_windows` runs side by side, one per SIMD lane (arrays (..., LANES)):
#: 32 is the smallest count numba's loop vectoriser packs (with 8 it unrolls to scalar code),
#: and 64 measured no faster.
LANES = 32
#: From this many windows on, :func:`invert_windows` runs the lanes (fewer would leave most
#: of a round's lanes idle) and :func:`avmap.inversion.invert` de-duplicates them first.
BULK = 2 * LANES


def invert_windows(o, chosen, paths, c_logw, c_means, c_prec, c_pm, c_const, v_start,
                   v_logstart, v_trans, v_logtrans, v_logw, v_means, v_prec, v_pm, v_const, k1,
                   k2, tol, max_iter):
    """EM inversion of every window, in place on the start windows o (N, W, Dv).

    Parameters are the bank's stacked log-weights, means, precisions, precision x mean and
    log normalisers (:func:`gauss_terms`) of the coupling (c_) and visual (v_) Gaussians, and
    the visual HMMs' start / transition probabilities and their logs, indexed by the chosen
    subset (N,) and the audio state path (N, W).
    Returns (objective (max_iter, N), the L before each iteration's M-step, a stopped
    window keeping its last value (the L after the last M-step is not computed: it would
    cost an E-step that nothing else needs); iterations (N,), at least 1; precisions
    (N, W, Dv) of each frame's Gaussian in the last M-step, times k1 + k2).

    From BULK windows on, :func:`_invert_lanes` runs LANES windows in lock step (SIMD
    across windows, refilling a lane when its window stops), otherwise :func:`_invert_each`
    one after the other; the two give identical results, bit for bit (every lane does the
    scalar code's operations in its order).
    """
    run = _invert_lanes if len(o) >= BULK else _invert_each
    return run(o, chosen, paths, c_logw, c_means, c_prec, c_pm, c_const, v_start, v_logstart,
               v_trans, v_logtrans, v_logw, v_means, v_prec, v_pm, v_const, k1, k2, tol,
               max_iter)


@njit(cache=True, nogil=True)
def _invert_each(o, chosen, paths, c_logw, c_means, c_prec, c_pm, c_const, v_start,
                   v_logstart, v_trans, v_logtrans, v_logw, v_means, v_prec, v_pm, v_const, k1,
                   k2, tol, max_iter):
    """:func:`invert_windows` one window after the other (the fastest way for a few)."""
    n, w, dv = o.shape
    kc, kv, mv = c_logw.shape[2], v_logw.shape[1], v_logw.shape[2]
    objective = np.empty((max_iter, n))
    iterations = np.zeros(n, np.int64)
    prec = np.zeros((n, w, dv))
    h, hv = np.empty((w, kc)), np.empty((w, kv, mv))
    comp, logm, acc, logb = (np.empty((w, kv, mv)), np.empty((w, kv)), np.empty((w, kv)),
                             np.empty((w, kv)))
    alpha, beta, scale = np.empty((w, kv)), np.empty((w, kv)), np.empty(w)
    num, den, no_xi = np.empty((dv, w)), np.empty((dv, w)), np.empty((0, 0))
    xt, quad, pw = np.empty((dv, w)), np.empty(w), np.empty(w)
    cw, cc = np.empty((kc, w)), np.empty((kc, w))
    cm, cp, cpm = np.empty((kc, dv, w)), np.empty((kc, dv, w)), np.empty((kc, dv, w))
    for q in range(n):
        s, path, x = chosen[q], paths[q], o[q]
        for t in range(w):                # the coupling Gaussians along the path
            for c in range(kc):
                cw[c, t], cc[c, t] = c_logw[s, path[t], c], c_const[s, path[t], c]
                for d in range(dv):
                    cm[c, d, t], cp[c, d, t] = c_means[s, path[t], c, d], c_prec[s, path[t], c, d]
                    cpm[c, d, t] = c_pm[s, path[t], c, d]
        it = 0
        while True:
            cl, vl = _e_step(x, xt, s, cw, cc, cm, cp, v_start, v_logstart, v_trans, v_logtrans,
                             v_logw, v_means, v_prec, v_const, h, hv, comp, logm, acc, logb,
                             alpha, beta, scale, quad, no_xi)
            objective[it, q] = k1 * cl + k2 * vl
            moved = _m_step(x, s, h, hv, cpm, cp, v_pm, v_prec, k1, k2, num, den, pw, prec[q])
            it += 1
            if it == max_iter or moved < tol:
                break
        iterations[q] = it
        for later in range(it, max_iter):
            objective[later, q] = objective[it - 1, q]
    return objective, iterations, prec



# ---- the lane kernels: arrays (..., L), lane l one window; every lane loop vectorises ----

@njit(cache=True, nogil=True, error_model="numpy")
def _lane_normalise(v, m, acc, e):
    """:func:`_normalise` of every lane of log-weights v (K, L), in place; m, acc (L,) get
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
            e[l] = _exp(e[l])
        for l in range(nl):
            v[i, l] = e[l]
            acc[l] += e[l]
    for i in range(k):
        for l in range(nl):
            v[i, l] /= acc[l]


@njit(cache=True, nogil=True, error_model="numpy")
def _lane_log_gauss(x, mean, prec, const, out):
    """log N(x; mean, diag 1 / prec) of every lane, out (L,) from x, mean, prec (D, L) and
    the log normalisers const (L,); the quadratic form summed as :func:`_quad_forms` does."""
    d_count, nl = x.shape
    for l in range(nl):
        out[l] = 0.0
    for d in range(d_count):
        for l in range(nl):
            out[l] += (x[d, l] - mean[d, l]) ** 2 * prec[d, l]
    for l in range(nl):
        out[l] = const[l] - 0.5 * out[l]


@njit(cache=True, nogil=True, error_model="numpy")
def _lane_forward_backward(start, trans, logm, acc, alpha, beta, b, scale, loglik, failed, v,
                           total, prod):
    """:func:`_forward_backward_scaled` of every lane: start (K, L), trans (K, K, L), logm and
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
                total[l] = _exp(total[l])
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


@njit(cache=True, nogil=True)
def _load_lane(l, q, o, chosen, paths, bank, lane):
    """Put window q into lane l: its start o[q] (W, Dv) and its parameters, gathered once
    along its audio path. bank: the parameter tuple of :func:`_invert_lanes`; lane: the
    lane arrays (x, last precisions, coupling (W, ...) and visual (...) parameters)."""
    (c_logw, c_means, c_prec, c_pm, c_const, v_start, v_trans, v_logw, v_means, v_prec, v_pm,
     v_const) = bank
    x, den_last, cw, cc, cm, cp, cpm, vw, vc, vm, vp, vpm, vs, vt = lane
    s = chosen[q]
    w, dv = o.shape[1], o.shape[2]
    kc, kv, mv = c_logw.shape[2], v_logw.shape[1], v_logw.shape[2]
    for t in range(w):
        a = paths[q, t]
        for d in range(dv):
            x[t, d, l] = o[q, t, d]
            den_last[t, d, l] = 0.0
        for c in range(kc):
            cw[t, c, l], cc[t, c, l] = c_logw[s, a, c], c_const[s, a, c]
            for d in range(dv):
                cm[t, c, d, l], cp[t, c, d, l] = c_means[s, a, c, d], c_prec[s, a, c, d]
                cpm[t, c, d, l] = c_pm[s, a, c, d]
    for i in range(kv):
        vs[i, l] = v_start[s, i]
        for j in range(kv):
            vt[i, j, l] = v_trans[s, i, j]
        for m in range(mv):
            vw[i, m, l], vc[i, m, l] = v_logw[s, i, m], v_const[s, i, m]
            for d in range(dv):
                vm[i, m, d, l], vp[i, m, d, l] = v_means[s, i, m, d], v_prec[s, i, m, d]
                vpm[i, m, d, l] = v_pm[s, i, m, d]


@njit(cache=True, nogil=True, error_model="numpy")
def _lane_e_step(lane, h, hv, fb, coupling, visual, g, top, z):
    """:func:`_e_step` of every lane: responsibilities h (W, Kc, L) and hv (W, Kv, Mv, L),
    the objective's two terms into coupling and visual (L,). fb: the forward-backward's
    arrays (logm, acc, alpha, beta, b, scale, failed, v, total, prod); g, top, z (L,) scratch.
    A lane whose scaled forward-backward failed is left for the caller (``fb[6]``)."""
    x, _, cw, cc, cm, cp, cpm, vw, vc, vm, vp, vpm, vs, vt = lane
    logm, acc, alpha, beta, b, scale, failed, v, total, prod = fb
    w, kc, nl = h.shape
    kv, mv = hv.shape[1], hv.shape[2]
    for l in range(nl):
        coupling[l], z[l] = 0.0, 1.0
    for t in range(w):
        for c in range(kc):
            _lane_log_gauss(x[t], cm[t, c], cp[t, c], cc[t, c], g)
            for l in range(nl):
                h[t, c, l] = cw[t, c, l] + g[l]
        _lane_normalise(h[t], top, g, total)
        for l in range(nl):
            coupling[l] += top[l]
            z[l] *= g[l]
    for l in range(nl):
        coupling[l] += np.log(z[l])
    for t in range(w):
        for i in range(kv):
            for m in range(mv):
                _lane_log_gauss(x[t], vm[i, m], vp[i, m], vc[i, m], g)
                for l in range(nl):
                    hv[t, i, m, l] = vw[i, m, l] + g[l]
            _lane_normalise(hv[t, i], logm[t, i], acc[t, i], total)
    _lane_forward_backward(vs, vt, logm, acc, alpha, beta, b, scale, visual, failed, v, total,
                           prod)


@njit(cache=True, nogil=True, error_model="numpy")
def _lane_add(num, den, weight, pm, prec):
    """Eq. 5's sums, one Gaussian's term: num += weight P mu, den += weight P per lane;
    weight (L,), the others (Dv, L)."""
    dv, nl = num.shape
    for d in range(dv):
        for l in range(nl):
            num[d, l] += weight[l] * pm[d, l]
            den[d, l] += weight[l] * prec[d, l]


@njit(cache=True, nogil=True, error_model="numpy")
def _lane_m_step(lane, h, hv, k1, k2, window, moved, num, den, p):
    """:func:`_m_step` of the lanes that hold a window (window (L,) >= 0; an idle lane's x
    stays); moved
    (L,) gets every lane's largest change; num, den (Dv, L), p (L,) scratch."""
    x, den_last, _, _, _, cp, cpm, _, _, _, vp, vpm, _, _ = lane
    w, kc, nl = h.shape
    kv, mv, dv = hv.shape[1], hv.shape[2], x.shape[1]
    for l in range(nl):
        moved[l] = 0.0
    for t in range(w):
        for d in range(dv):
            for l in range(nl):
                num[d, l], den[d, l] = 0.0, 0.0
        for c in range(kc):
            for l in range(nl):
                p[l] = k1 * h[t, c, l]
            _lane_add(num, den, p, cpm[t, c], cp[t, c])
        for i in range(kv):
            for m in range(mv):
                for l in range(nl):
                    p[l] = k2 * hv[t, i, m, l]
                _lane_add(num, den, p, vpm[i, m], vp[i, m])
        for d in range(dv):
            for l in range(nl):
                new = num[d, l] / den[d, l]
                moved[l] = max(moved[l], abs(new - x[t, d, l]))
                if window[l] >= 0:
                    x[t, d, l], den_last[t, d, l] = new, den[d, l]


@njit(cache=True, nogil=True, error_model="numpy")
def _invert_lanes(o, chosen, paths, c_logw, c_means, c_prec, c_pm, c_const, v_start,
                  v_logstart, v_trans, v_logtrans, v_logw, v_means, v_prec, v_pm, v_const, k1,
                  k2, tol, max_iter):
    """:func:`invert_windows` with LANES windows in lock step: each round is an E-step and
    an M-step of every busy lane; a window that stops is written out and its lane takes the
    next window (its E-step comes next round). A lane whose scaled forward-backward
    underflows is redone in log space, as the scalar code."""
    n, w, dv = o.shape
    kc, kv, mv = c_logw.shape[2], v_logw.shape[1], v_logw.shape[2]
    nl = LANES
    objective = np.empty((max_iter, n))
    iterations = np.zeros(n, np.int64)
    prec = np.zeros((n, w, dv))
    bank = (c_logw, c_means, c_prec, c_pm, c_const, v_start, v_trans, v_logw, v_means, v_prec,
            v_pm, v_const)
    lane = (np.zeros((w, dv, nl)), np.zeros((w, dv, nl)), np.zeros((w, kc, nl)),
            np.zeros((w, kc, nl)), np.zeros((w, kc, dv, nl)), np.zeros((w, kc, dv, nl)),
            np.zeros((w, kc, dv, nl)), np.zeros((kv, mv, nl)), np.zeros((kv, mv, nl)),
            np.zeros((kv, mv, dv, nl)), np.zeros((kv, mv, dv, nl)), np.zeros((kv, mv, dv, nl)),
            np.zeros((kv, nl)), np.zeros((kv, kv, nl)))
    fb = (np.zeros((w, kv, nl)), np.zeros((w, kv, nl)), np.zeros((w, kv, nl)),
          np.zeros((w, kv, nl)), np.zeros((w, kv, nl)), np.zeros((w, nl)),
          np.zeros(nl, np.bool_), np.zeros(nl), np.zeros(nl), np.zeros(nl))
    alpha, failed = fb[2], fb[6]
    h, hv = np.zeros((w, kc, nl)), np.zeros((w, kv, mv, nl))
    coupling, visual, g, top, z = (np.zeros(nl), np.zeros(nl), np.zeros(nl), np.zeros(nl),
                                   np.zeros(nl))
    num, den, moved = np.zeros((dv, nl)), np.zeros((dv, nl)), np.zeros(nl)
    window = np.full(nl, -1, np.int64)          # each lane's window, -1 when idle
    it = np.zeros(nl, np.int64)
    logb1, beta1 = np.empty((w, kv)), np.empty((w, kv))
    no_xi = np.empty((0, 0))
    x, den_last = lane[0], lane[1]
    nxt, busy = 0, 0
    for l in range(min(nl, n)):
        _load_lane(l, l, o, chosen, paths, bank, lane)
        window[l] = l
        nxt, busy = l + 1, l + 1
    while busy > 0:
        _lane_e_step(lane, h, hv, fb, coupling, visual, g, top, z)
        logm, acc = fb[0], fb[1]
        for l in range(nl):
            q = window[l]
            if q < 0:
                continue
            if failed[l]:                   # every reachable state underflowed: log space
                visual[l] = _log_space_posteriors(v_logstart[chosen[q]], v_logtrans[chosen[q]],
                                                  logm[:, :, l], acc[:, :, l], logb1,
                                                  alpha[:, :, l], beta1, no_xi)
            objective[it[l], q] = k1 * coupling[l] + k2 * visual[l]
        for t in range(w):                  # hv = alpha x the mixture responsibilities
            for i in range(kv):
                for m in range(mv):
                    for l in range(nl):
                        hv[t, i, m, l] *= alpha[t, i, l]
        _lane_m_step(lane, h, hv, k1, k2, window, moved, num, den, g)
        for l in range(nl):
            q = window[l]
            if q < 0:
                continue
            it[l] += 1
            if it[l] < max_iter and moved[l] >= tol:
                continue
            iterations[q] = it[l]
            for later in range(it[l], max_iter):
                objective[later, q] = objective[it[l] - 1, q]
            for t in range(w):
                for d in range(dv):
                    o[q, t, d], prec[q, t, d] = x[t, d, l], den_last[t, d, l]
            if nxt < n:
                _load_lane(l, nxt, o, chosen, paths, bank, lane)
                window[l], it[l] = nxt, 0
                nxt += 1
            else:
                window[l] = -1
                busy -= 1
    return objective, iterations, prec


@njit(cache=True, nogil=True)
def log_forward_backward(logstart, logtrans, logb):
    """Log-space forward and backward variables (N, W, K) of N windows of state
    log-likelihoods logb (N, W, K) under logstart (K,) and logtrans (K, K), and their
    log-likelihoods (N,): :func:`avmap.fhmm.forward_backward`'s recursions, each sum over
    states a left-to-right chain of logaddexp as numpy's reduction does it (equal to it bit
    for bit), without its (N, K, K) temporaries."""
    n, w, k = logb.shape
    alpha, beta = np.empty((n, w, k)), np.zeros((n, w, k))
    loglik = np.empty(n)
    tail = np.empty(k)
    for q in range(n):
        for i in range(k):
            alpha[q, 0, i] = logstart[i] + logb[q, 0, i]
        for j in range(1, w):
            for b in range(k):
                acc = alpha[q, j - 1, 0] + logtrans[0, b]
                for a in range(1, k):
                    acc = np.logaddexp(acc, alpha[q, j - 1, a] + logtrans[a, b])
                alpha[q, j, b] = acc + logb[q, j, b]
        for j in range(w - 2, -1, -1):
            for b in range(k):
                tail[b] = logb[q, j + 1, b] + beta[q, j + 1, b]
            for a in range(k):
                acc = logtrans[a, 0] + tail[0]
                for b in range(1, k):
                    acc = np.logaddexp(acc, logtrans[a, b] + tail[b])
                beta[q, j, a] = acc
        acc = alpha[q, w - 1, 0]
        for i in range(1, k):
            acc = np.logaddexp(acc, alpha[q, w - 1, i])
        loglik[q] = acc
    return loglik, alpha, beta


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
    full = covering_gaussians(means, precisions, t_count)     # with every window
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


@njit(cache=True, nogil=True)
def mel_cepstrum(spec, nfft, lo, weights, cepstra, out):
    """One frame's MFCCs as python_speech_features' mfcc (appendEnergy) makes them, from the
    frame's spectrum spec (nfft // 2 + 1,) complex: the power spectrum |spec| ** 2 / nfft
    through the mel filter bank (filter j weights the bins lo[j], lo[j] + 1, ... by
    weights[j] (F, B), zero-padded: each filter's band, not all bins), the logs of the F
    energies (0 taken as the float eps) times cepstra (F, C), and c0 replaced by the log of
    the frame's energy; into out (C,)."""
    nb = spec.shape[0]
    power = np.empty(nb)
    energy = 0.0
    for b in range(nb):                   # |z| ** 2 as re ** 2 + im ** 2 (numpy: hypot, squared)
        power[b] = (spec[b].real ** 2 + spec[b].imag ** 2) / nfft
        energy += power[b]
    f, c = cepstra.shape
    out[:] = 0.0
    for j in range(f):
        e = 0.0
        for k in range(min(weights.shape[1], nb - lo[j])):
            e += power[lo[j] + k] * weights[j, k]
        e = np.log(e if e != 0.0 else np.finfo(np.float64).eps)
        for i in range(c):
            out[i] += e * cepstra[j, i]
    out[0] = np.log(energy if energy != 0.0 else np.finfo(np.float64).eps)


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
