"""The parts of the small networks avmap trains (the window MLP and the mouth-shape
classifier) and of the cross-validation they and the ridge share: folds by source take,
held-out rows for early stopping, the whitened PCA input layer folded into the first layer,
and the forward pass in the layers' precision.
"""
from __future__ import annotations

import numpy as np
from sklearn.decomposition import PCA

#: Rows per block when the ridge's fold statistics are accumulated (bounds the copies).
ROWS_PER_BLOCK = 20000


def folds(groups: np.ndarray, n_folds: int = 5) -> np.ndarray:
    """The fold (N,) of each row: the i-th group (in order of ``groups``' values; a source
    take with its augmented copies, :meth:`FrameSet.source_ids`) is in fold i mod
    ``n_folds`` (fewer folds when there are fewer groups)."""
    ids = np.unique(groups, return_inverse=True)[1]
    return ids % max(1, min(n_folds, ids.max() + 1))


def forward(layers: list, x: np.ndarray) -> np.ndarray:
    """x (N, Dx) through ``layers`` [(weights (n_in, n_out), bias (n_out,))], a ReLU between
    consecutive layers (one layer: a linear map): (N, n_out of the last), float64, computed
    in the layers' floating-point type (x is cast to it)."""
    x = x.astype(layers[0][0].dtype, copy=False)
    for weights, bias in layers[:-1]:
        x = np.maximum(x @ weights + bias, 0.0)
    weights, bias = layers[-1]
    return (x @ weights + bias).astype(np.float64, copy=False)


def in_float32(layers: list) -> list:
    """``layers`` cast to float32, the window MLP's precision: it is trained in float32, and
    its products then read half the bytes (the streaming path is bound by that: 1.3 MB of
    float64 weights per frame at paper scale). Its outputs move by float32 rounding,
    ~1e-6 relative."""
    return [(w.astype(np.float32), b.astype(np.float32)) for w, b in layers]


def blocks(rows: np.ndarray) -> list:
    """``rows`` in blocks of about :data:`ROWS_PER_BLOCK`."""
    return np.array_split(rows, max(1, len(rows) // ROWS_PER_BLOCK))


def held_out_rows(groups: np.ndarray, n_folds: int, max_rows: int):
    """(fit rows, held-out rows) for training a network with early stopping: the held-out
    ones are the rows of fold 0's takes (:func:`folds`: held-out takes with their augmented
    copies, not frames, whose neighbours 10 ms away are near copies), the fit ones those of
    the other folds (all rows with one utterance); both every k-th row, k the smallest
    leaving at most ``max_rows``."""
    out = folds(groups, n_folds) == 0
    k = max(1, -(-len(groups) // max_rows))
    fit_rows = (np.flatnonzero(~out) if (~out).any() else np.flatnonzero(out))[::k]
    return fit_rows, np.flatnonzero(out)[::k]


def whitened_pca(x: np.ndarray, rows: np.ndarray, dims: int, max_rows: int, seed: int):
    """(the whitened ``dims``-dim PCA of x (N, Dx) fitted on at most ``max_rows`` of ``rows``
    (an even stride), a function of row indices giving their PCA scores (n, dims) in
    float32, computed in blocks)."""
    sample = x[rows[even_stride(len(rows), max_rows)]]
    pca = PCA(min(dims, *sample.shape), whiten=True, random_state=seed).fit(sample)
    return pca, lambda r: np.vstack([pca.transform(x[b]).astype(np.float32)
                                     for b in blocks(r)])


def fold_pca(pca: PCA, weights: np.ndarray, bias: np.ndarray) -> tuple:
    """A first layer (weights (P, H), bias (H,)) acting on whitened PCA scores, folded into
    one acting on the raw input: (weights (Dx, H), bias (H,)), float64."""
    w_in = (pca.components_.T / np.sqrt(pca.explained_variance_)) @ weights.astype(np.float64)
    return w_in, bias.astype(np.float64) - pca.mean_ @ w_in


def even_stride(n: int, max_rows: int) -> np.ndarray:
    """Indices of every k-th of ``n`` rows, k the smallest stride leaving <= ``max_rows``."""
    return np.arange(0, n, max(1, -(-n // max_rows)))
