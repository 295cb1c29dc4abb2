"""Feature-space MLLR: the affine map of a new voice's features under which a model set's
audio models find them most likely, from its audio alone (no lips, no transcript).

A new voice's standardised features z (T, Da) become z' = A z + b, (A, b) maximising the
likelihood of z' under the audio HMMs' Gaussians of every subset, pooled as one mixture of
equal weights, with the Jacobian log |det A| (constrained MLLR, Gales 1998: "Maximum
likelihood linear transformations for HMM-based speech recognition", Computer Speech and
Language 12). EM: the posteriors of the Gaussians given the current z', then the rows of
W = [A b] one at a time in closed form (each row's update solves a quadratic in the
cofactor direction). The models are untouched: every consumer of an adapted model set
(:class:`avmap.frontend.windows.Standardiser`) applies (A, b) to its z-scored features, so
the Fused HMMs, the window regression and the shape classifier all hear the new voice as one
of the training voices. Diagonal covariances.
"""
from __future__ import annotations

import numpy as np

from avmap.synthesis import subsets


def gaussians(bank) -> tuple[np.ndarray, np.ndarray]:
    """The audio states of every subset of ``bank`` as one pool: means and variances (M, Da)."""
    da = bank.a_means.shape[-1]
    return bank.a_means.reshape(-1, da), bank.a_vars.reshape(-1, da)


#: Frames per block of the E-step (bounds its (frames x Gaussians) arrays).
BLOCK = 2000


def statistics(z: np.ndarray, zt: np.ndarray, bank):
    """The E-step: the rows' sufficient statistics G (Da, Da + 1, Da + 1), k (Da, Da + 1)
    and beta (frames) from the posteriors of the pooled Gaussians of ``bank`` at the
    transformed frames ``zt`` (T, Da) (their densities are the frame emissions,
    :func:`avmap.synthesis.subsets.frame_emissions`), for the frames z (T, Da) before the
    transform; and the mean log-likelihood per frame of ``zt`` under the pool of equal weights
    (without the Jacobian)."""
    means, var = gaussians(bank)
    da, log_m = z.shape[1], np.log(len(means))
    g, k, beta, total = np.zeros((da, da + 1, da + 1)), np.zeros((da, da + 1)), 0.0, 0.0
    for a in range(0, len(z), BLOCK):
        block = zt[a:a + BLOCK]
        ll = subsets.frame_emissions(bank, block).reshape(len(block), -1)
        top = ll.max(axis=1, keepdims=True)
        gap = ll - top
        post = np.where(gap > -50.0, np.exp(np.maximum(gap, -50.0)), 0.0)  # no denormals
        mass = post.sum(axis=1, keepdims=True)
        post /= mass
        xi = np.hstack([z[a:a + BLOCK], np.ones((len(ll), 1))])
        outer = (xi[:, :, None] * xi[:, None, :]).reshape(len(xi), -1)
        g += ((post @ (1.0 / var)).T @ outer).reshape(g.shape)   # sum_m gamma / var_mi
        k += (post @ (means / var)).T @ xi                       # sum_m gamma mu_mi / var_mi
        beta += float(post.sum())
        total += float((top + np.log(mass) - log_m).sum())
    return g, k, beta, total / len(z)


def _row(w: np.ndarray, i: int, g_inv: np.ndarray, k: np.ndarray, beta: float) -> np.ndarray:
    """Row i of W = [A b] maximising beta log|det A| - 1/2 w G w' + w k' with the other rows
    fixed (Gales 1998, eq. 5-6): w = (alpha p + k) G^-1, p the extended cofactor row."""
    a = w[:, :-1]
    cof = np.linalg.det(a) * np.linalg.inv(a).T[i]              # cofactors of row i
    p = np.append(cof, 0.0)
    e1, e2 = p @ g_inv @ p, p @ g_inv @ k
    roots = np.roots([e1, e2, -beta]).real
    score = lambda al: beta * np.log(abs(al * e1 + e2)) - 0.5 * al ** 2 * e1
    alpha = max(roots, key=score)
    return (alpha * p + k) @ g_inv


def diagonal_rows(g_aa, g_ab, g_bb, k_a, k_b, beta: float) -> tuple:
    """The scales a (Da,) and offsets b (Da,) of a diagonal A maximising, per feature,
    beta log a - 1/2 [a b] G [a b]' + [a b] k, from its statistics (each (Da,)): b = (k_b -
    a g_ab) / g_bb and a the positive root of P a^2 - Q a - beta = 0, P = g_aa - g_ab^2 /
    g_bb, Q = k_a - g_ab k_b / g_bb. A feature that does not vary in the data (P ~ 0, e.g. a
    phone-shape column of a shape never heard) keeps the scale 1 and gets the best offset."""
    p = g_aa - g_ab ** 2 / g_bb
    q = k_a - g_ab * k_b / g_bb
    varies = p > 1e-9 * g_aa
    safe = np.where(varies, p, 1.0)
    a = np.where(varies, (q + np.sqrt(q ** 2 + 4 * safe * beta)) / (2 * safe), 1.0)
    return a, (k_b - a * g_ab) / g_bb


def estimate(z_list, bank, n_iter: int = 5, n_rows: int = 10, diagonal: bool = False) -> tuple:
    """(A (Da, Da), b (Da,), mean log-likelihood per frame before and after, Jacobian
    included) for the takes of one voice, z_list [(T_i, Da)] standardised features;
    ``n_iter`` EM iterations, each with ``n_rows`` passes over the rows (a full A), or
    with ``diagonal`` a scale and an offset per feature (closed form per row)."""
    z = np.vstack(list(z_list))
    da = z.shape[1]
    flat = np.flatnonzero(z.std(axis=0) < 1e-6)
    if len(flat) and not diagonal:
        raise ValueError(f"fMLLR with a full matrix needs features that vary in the new "
                         f"voice's audio; features {flat.tolist()} are constant in it (e.g. "
                         "phone shapes never heard): use the diagonal transform (fmllr-diag)")
    w = np.hstack([np.eye(da), np.zeros((da, 1))])
    loglik = []
    for it in range(n_iter + 1):
        g, k, beta, ll = statistics(z, z @ w[:, :-1].T + w[:, -1], bank)
        loglik.append(ll + np.log(abs(np.linalg.det(w[:, :-1]))))
        if it == n_iter:
            break
        if diagonal:
            rows = np.arange(da)
            a, b = diagonal_rows(g[rows, rows, rows], g[rows, rows, -1], g[:, -1, -1],
                                 k[rows, rows], k[:, -1], beta)
            w[rows, rows], w[:, -1] = a, b
            continue
        g_inv = np.linalg.inv(g)
        for _ in range(n_rows):
            for i in range(da):
                w[i] = _row(w, i, g_inv[i], k[i], beta)
    return w[:, :-1], w[:, -1], loglik[0], loglik[-1]


class RunningVoice:
    """Diagonal feature-space MLLR while listening (``avmap stream`` / ``serve``
    ``--adapt-voice``): each frame z (Da,) is transformed with the current scales and offsets,
    and its statistics, from the posteriors of the pooled Gaussians at the transformed frame
    (the stream's own frame emissions), are added; every ``every`` frames the transform is
    estimated anew (:func:`diagonal_rows`: one EM step per update, online) and shrunk toward
    the identity with the weight of ``prior_frames`` frames: (n a + prior) / (n + prior)."""

    def __init__(self, bank, prior_frames: float = 500.0, every: int = 100):
        self.means, var = gaussians(bank)
        self.prec = 1.0 / var
        self.target = self.means * self.prec
        da = self.means.shape[1]
        self.scale, self.offset = np.ones(da), np.zeros(da)
        self.stats = np.zeros((5, da))           # g_aa, g_ab, g_bb, k_a, k_b
        self.frames, self.prior_frames, self.every = 0, float(prior_frames), int(every)

    def transform(self, z: np.ndarray) -> np.ndarray:
        """The frame z (Da,) as the models hear it now."""
        return self.scale * z + self.offset

    def update(self, z: np.ndarray, logliks: np.ndarray) -> None:
        """Add the frame z (Da,) before the transform, with the log-likelihoods (M,) of the
        pooled Gaussians at its transformed value."""
        post = np.exp(logliks - logliks.max())
        post /= post.sum()
        weight, target = post @ self.prec, post @ self.target
        self.stats += np.stack([weight * z ** 2, weight * z, weight, target * z, target])
        self.frames += 1
        if self.frames % self.every == 0:
            a, b = diagonal_rows(*self.stats, float(self.frames))
            n, prior = self.frames, self.prior_frames
            self.scale, self.offset = (n * a + prior) / (n + prior), n * b / (n + prior)
