"""The EM inversion's compiled loops (paper eqs. 1-5), one window at a time or LANES windows
side by side (SIMD across windows); both give the same bits.

The paper's symbols, once: o (W, Dv) is the visual window O^v; path (W,) the audio state
path U^a; s the subset; c_* the coupling Gaussians b^av_j (weights c_jk, means mu_jk,
precisions P_jk = S_jk^-1); v_* the visual HMM's state-mixture Gaussians (c_il, mu_il, S_il);
h (W, Kc) the responsibilities h_tk; hv (W, Kv, Mv) the posteriors H_til; k1, k2 the weights
of the objective L = k1 log P(O^v | U^a) + k2 log P(O^v | visual HMM). The driver is
:func:`avmap.synthesis.inversion.invert`.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from avmap.model.hmm import (hmm_posteriors, lane_forward_backward, lane_log_gauss,
                             lane_normalise, log_space_posteriors, normalise, quad_forms)


@njit(cache=True, nogil=True)
def _e_step(o, xt, s, along, bank, h, hv, scratch):
    """E-step of the inversion for one window o (W, Dv) of subset s.

    Paper eqs. 1 and 3: h[t, k] = c_k N(o_t; mu_k, S_k) / sum_k' (...), the posterior of
    coupling component k of the GMM b^av of audio state u_t; its log-weights cw and log
    normalisers cc (Kc, W), means cm and precisions cp (Kc, Dv, W) gathered along the path.
    Paper eqs. 2 and 4: hv[t, i, l] = H_til = P(visual state i at t | o) * c_il N(o_t; mu_il,
    S_il) / b_i(o_t), by forward-backward on the visual HMM (eq. 4 prints b_il(o^a_t): it is
    o^v_t). along: (cw, cc, cm, cp); bank: the :class:`BankArrays` (its visual HMMs); h, hv:
    the posteriors, written; xt (Dv, W) receives o transposed; scratch: (comp, logm, acc,
    logb, alpha, beta, scale, quad, no_xi), work arrays of :func:`_invert_each`, no_xi an
    empty (0, 0) array. Returns (log P(o | audio path), log P(o | visual HMM)), the two terms
    of the objective L.
    """
    cw, cc, cm, cp = along
    v_start, v_logstart, v_trans, v_logtrans = bank.v_start, bank.v_logstart, bank.v_trans, \
        bank.v_logtrans
    v_logw, v_means, v_prec, v_const = bank.v_logw, bank.v_means, bank.v_prec, bank.v_const
    comp, logm, acc, logb, alpha, beta, scale, quad, no_xi = scratch
    w, dv = o.shape
    kc, kv, mv = h.shape[1], hv.shape[1], hv.shape[2]
    for t in range(w):
        for d in range(dv):
            xt[d, t] = o[t, d]
    for c in range(kc):
        quad_forms(xt, cm[c], cp[c], quad)
        for t in range(w):
            h[t, c] = cw[c, t] + (cc[c, t] - 0.5 * quad[t])
    coupling, prod = 0.0, 1.0
    for t in range(w):
        top, z = normalise(h[t])
        coupling += top
        prod *= z
    coupling += np.log(prod)
    for i in range(kv):                   # comp: each state's mixture responsibilities
        for m in range(mv):
            quad_forms(xt, v_means[s, i, m], v_prec[s, i, m], quad)
            for t in range(w):
                comp[t, i, m] = v_logw[s, i, m] + (v_const[s, i, m] - 0.5 * quad[t])
    visual = hmm_posteriors(v_start[s], v_trans[s], v_logstart[s], v_logtrans[s], comp, logm,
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


class BankArrays(NamedTuple):
    """The model bank's arrays the EM reads, stacked over the S subsets: log-weights, means,
    precisions, precision x mean and log normalisers (:func:`avmap.model.hmm.gauss_terms`)
    of the coupling Gaussians (c_: (S, Ka, Kc[, Dv])) and of the visual HMMs' state-mixture
    Gaussians (v_: (S, Kv, Mv[, Dv])), and the visual HMMs' start and transition
    probabilities and their logs (S, Kv[, Kv])."""

    c_logw: np.ndarray
    c_means: np.ndarray
    c_prec: np.ndarray
    c_pm: np.ndarray
    c_const: np.ndarray
    v_start: np.ndarray
    v_logstart: np.ndarray
    v_trans: np.ndarray
    v_logtrans: np.ndarray
    v_logw: np.ndarray
    v_means: np.ndarray
    v_prec: np.ndarray
    v_pm: np.ndarray
    v_const: np.ndarray


#: Windows :func:`invert_windows` runs side by side, one per SIMD lane (arrays (..., LANES)):
#: 32 is the smallest count numba's loop vectoriser packs (with 8 it unrolls to scalar code),
#: and 64 measured no faster.
LANES = 32
#: From this many windows on, :func:`invert_windows` runs the lanes (fewer would leave most
#: of a round's lanes idle) and :func:`avmap.synthesis.inversion.invert` de-duplicates them first.
BULK = 2 * LANES


def invert_windows(o, chosen, paths, bank, k1, k2, tol, max_iter):
    """EM inversion of every window, in place on the start windows o (N, W, Dv).

    bank: the model bank's :class:`BankArrays`, indexed by the chosen subset (N,) and the
    audio state path (N, W); k1, k2: the objective's weights; a window stops when no
    coordinate moves more than ``tol`` or after ``max_iter`` iterations.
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
    return run(o, chosen, paths, bank, k1, k2, tol, max_iter)


@njit(cache=True, nogil=True)
def _invert_each(o, chosen, paths, bank, k1, k2, tol, max_iter):
    """:func:`invert_windows` one window after the other (the fastest way for a few)."""
    c_logw, c_means, c_prec, c_pm, c_const = (bank.c_logw, bank.c_means, bank.c_prec, bank.c_pm,
                                              bank.c_const)
    v_logw, v_prec, v_pm = bank.v_logw, bank.v_prec, bank.v_pm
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
    along, scratch = (cw, cc, cm, cp), (comp, logm, acc, logb, alpha, beta, scale, quad, no_xi)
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
            cl, vl = _e_step(x, xt, s, along, bank, h, hv, scratch)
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
            lane_log_gauss(x[t], cm[t, c], cp[t, c], cc[t, c], g)
            for l in range(nl):
                h[t, c, l] = cw[t, c, l] + g[l]
        lane_normalise(h[t], top, g, total)
        for l in range(nl):
            coupling[l] += top[l]
            z[l] *= g[l]
    for l in range(nl):
        coupling[l] += np.log(z[l])
    for t in range(w):
        for i in range(kv):
            for m in range(mv):
                lane_log_gauss(x[t], vm[i, m], vp[i, m], vc[i, m], g)
                for l in range(nl):
                    hv[t, i, m, l] = vw[i, m, l] + g[l]
            lane_normalise(hv[t, i], logm[t, i], acc[t, i], total)
    lane_forward_backward(vs, vt, logm, acc, alpha, beta, b, scale, visual, failed, v, total,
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
def _invert_lanes(o, chosen, paths, bank, k1, k2, tol, max_iter):
    """:func:`invert_windows` with LANES windows in lock step: each round is an E-step and
    an M-step of every busy lane; a window that stops is written out and its lane takes the
    next window (its E-step comes next round). A lane whose scaled forward-backward
    underflows is redone in log space, as the scalar code."""
    (c_logw, c_means, c_prec, c_pm, c_const, v_start, v_logstart, v_trans, v_logtrans, v_logw,
     v_means, v_prec, v_pm, v_const) = bank
    n, w, dv = o.shape
    kc, kv, mv = c_logw.shape[2], v_logw.shape[1], v_logw.shape[2]
    nl = LANES
    objective = np.empty((max_iter, n))
    iterations = np.zeros(n, np.int64)
    prec = np.zeros((n, w, dv))
    params = (c_logw, c_means, c_prec, c_pm, c_const, v_start, v_trans, v_logw, v_means, v_prec,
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
        _load_lane(l, l, o, chosen, paths, params, lane)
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
                visual[l] = log_space_posteriors(v_logstart[chosen[q]], v_logtrans[chosen[q]],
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
                _load_lane(l, nxt, o, chosen, paths, params, lane)
                window[l], it[l] = nxt, 0
                nxt += 1
            else:
                window[l] = -1
                busy -= 1
    return objective, iterations, prec
