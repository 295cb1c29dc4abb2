"""Baselines a user would try instead of Fused HMM inversion, on the same windows and splits.

- ridge: ridge regression from the flattened W-frame audio window to the centre FAP frame
  (regularisation chosen by 5-fold cross-validation over training utterances,
  :class:`UtteranceRidge`);
- gmm: joint-density GMM regression (MMSE): a full-covariance GMM over [PCA of the audio
  window, FAP frame]; the estimate is the posterior-weighted conditional mean;
- gmm-mlpg: the GMM mapping with dynamic features (Toda, Black & Tokuda 2007/2008): a joint
  GMM over [PCA of the audio window, FAP frame, its delta and delta-delta]; per frame the
  conditional mixture's mean and (diagonal) variance of the three, then the most likely
  trajectory over the utterance (MLPG, :func:`avmap.synthesis.trajectory.mlpg_dynamic`). Offline;
- mlp: a feed-forward network (one ReLU hidden layer) from the whitened PCA of the audio
  window to the whole visual window, as DNN articulatory inversion maps a context window
  (:class:`WindowMLP`); the baseline is its centre frame, the whole window the hybrid's
  expert (:mod:`avmap.synthesis.hybrid`).

All arrays are standardised features; audio windows (N, W * Da), visual frames (N, Dv).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from sklearn.base import BaseEstimator, RegressorMixin, clone
from sklearn.decomposition import PCA
from sklearn.mixture import GaussianMixture
from sklearn.neural_network import MLPRegressor

from avmap import settings
from avmap.frontend import windows
from avmap.model import network
from avmap.model.hmm import logsumexp
from avmap.synthesis import trajectory


@dataclass
class BaselineConfig:
    """The ``baselines`` section of config.yaml."""

    ridge_alphas: tuple = (0.1, 1.0, 10.0, 100.0, 1000.0, 10000.0)
    gmm_components: int = 16
    gmm_pca_dims: int = 24
    gmm_max_frames: int = 40000
    mlp_hidden: int = 256
    mlp_alphas: tuple = (3.0, 10.0, 30.0)
    mlp_pca_dims: int = 128
    mlp_max_frames: int = 100000
    seed: int = 0

    @classmethod
    def from_dict(cls, d: dict | None) -> "BaselineConfig":
        return settings.from_mapping(cls, d, "baselines")


def training_pairs(fs: windows.FrameSet, length: int = 13):
    """Every valid training window: audio windows (N, W * Da), the visual frames of all
    utterances one after another (F, Dv), each window's centre among them (N,) and the
    index of the utterance each comes from (N,) (its held-out group:
    ``fs.source_ids()[utterance]``). The audio windows are filled in place: they
    are the largest array of the baselines (0.86 GB at paper scale), so they are never held
    twice; visual windows are cut from the frames when needed (:func:`visual_windows`)."""
    centres = [windows.valid_centres(ok, length) for ok in fs.valid]
    n, da = sum(map(len, centres)), fs.audio[0].shape[1]
    xa = np.empty((n, length * da))
    starts = np.cumsum([0] + [len(v) for v in fs.visual])
    utterance = np.empty(n, np.int64)
    at = 0
    for i, (audio, c) in enumerate(zip(fs.audio, centres)):
        rows = slice(at, at + len(c))
        xa[rows] = windows.stack(audio, c, length).reshape(len(c), -1)
        utterance[rows] = i
        at += len(c)
    return (xa, np.vstack(fs.visual), np.concatenate(centres).astype(np.int64) +
            np.repeat(starts[:-1], [len(c) for c in centres]), utterance)


def visual_windows(visual: np.ndarray, centres: np.ndarray, length: int = 13) -> np.ndarray:
    """The flattened visual windows (N, W * Dv) around ``centres`` (N,) of ``visual`` (F, Dv)."""
    return windows.stack(visual, centres, length).reshape(len(centres), -1)


def dynamic_targets(visual: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """The centre frames with their delta and delta-delta: (N, 3 Dv)."""
    before, y, after = visual[centres - 1], visual[centres], visual[centres + 1]
    return np.hstack([y, (after - before) / 2, after - 2 * y + before])


def audio_windows(audio: np.ndarray, length: int = 13) -> np.ndarray:
    """The window around every frame of one utterance (edges repeated): (T, W * Da)."""
    h = length // 2
    return windows.stack(windows.pad_edges(audio, h), np.arange(len(audio)) + h,
                         length).reshape(len(audio), -1)


class UtteranceRidge(BaseEstimator, RegressorMixin):
    """Ridge regression whose penalty is chosen by cross-validation over utterances.

    Leave-one-out / generalised cross-validation (sklearn's RidgeCV) leaves out one window,
    whose neighbours one frame away are near copies of it, so it rewards fitting noise: on
    the demo corpus with ``frontend.cmvn: mean`` it picked the smallest penalty and the fit
    exploded at utterance edges (up to 17 000 FAPU). Here each fold leaves out whole takes,
    each with its augmented copies (:func:`folds`); the errors of all penalties come from
    per-fold Gram matrices (Dx, Dx), accumulated over blocks of rows, so x is never copied
    whole. With one utterance the largest penalty is used. ``residual_var_`` (Dy,): each
    output's held-out mean squared error at the chosen penalty (in-sample with one
    utterance).
    """

    def __init__(self, alphas=(0.1, 1.0, 10.0, 100.0, 1000.0, 10000.0), n_folds: int = 5):
        self.alphas = alphas
        self.n_folds = n_folds

    def fit(self, x: np.ndarray, y: np.ndarray, groups: np.ndarray) -> "UtteranceRidge":
        """x (N, Dx), y (N, Dy), groups (N,) source take of each row (:func:`folds`)."""
        return self.fit_stats(*fold_stats(x, [lambda rows: y[rows]], groups, self.n_folds))[0]

    def fit_stats(self, x_mean: np.ndarray, y_means: list, stats: list, n: int):
        """Fit from :func:`fold_stats` (several targets sharing one x: a fitted copy of this
        estimator per target, in order)."""
        out = []
        for t, y_mean in enumerate(y_means):
            est = clone(self) if t else self
            est._solve(x_mean, y_mean, [(g, c[t], yy[t]) for g, c, yy in stats], n)
            out.append(est)
        return out

    def _solve(self, x_mean, y_mean, stats, n):
        alphas = np.sort(np.asarray(self.alphas, np.float64))
        gram, cross = sum(s[0] for s in stats), sum(s[1] for s in stats)
        eye = np.eye(len(gram))
        sse = lambda w, g, c, yy: yy - 2 * (w * c).sum(axis=0) + (w * (g @ w)).sum(axis=0)
        errors = np.zeros((len(alphas), cross.shape[1]))
        for a, alpha in enumerate(alphas):
            for g, c, yy in stats if len(stats) > 1 else ():
                errors[a] += sse(np.linalg.solve(gram - g + alpha * eye, cross - c), g, c, yy)
        self.cv_mse_ = errors.sum(axis=1) / (n * cross.shape[1])
        best = int(np.argmin(self.cv_mse_)) if len(stats) > 1 else len(alphas) - 1
        self.alpha_ = float(alphas[best])
        self.x_mean_ = x_mean
        self.coef_ = np.linalg.solve(gram + self.alpha_ * eye, cross)           # (Dx, Dy)
        self.intercept_ = y_mean - self.x_mean_ @ self.coef_
        self.residual_var_ = (errors[best] if len(stats) > 1 else
                              sse(self.coef_, gram, cross, sum(s[2] for s in stats))) / n

    def predict(self, x: np.ndarray) -> np.ndarray:
        return x @ self.coef_ + self.intercept_


def fold_stats(x: np.ndarray, targets: list, groups: np.ndarray, n_folds: int = 5):
    """Per-fold sufficient statistics of ridge regressions of several targets on one x
    (N, Dx), both centred on their overall means. targets: functions of row indices giving
    those rows' targets (rows, Dy), so that no target array need exist whole. Returns
    (x mean (Dx,), [y mean (Dy,)], stats, N); stats per fold: (Gram (Dx, Dx), [x'y (Dx, Dy)],
    [sum of y^2 (Dy,)]), the folds of :func:`folds`; rows go in blocks of
    :data:`avmap.model.network.ROWS_PER_BLOCK`."""
    blocks = lambda rows: (rows[at:at + network.ROWS_PER_BLOCK]
                           for at in range(0, len(rows), network.ROWS_PER_BLOCK))
    every = np.arange(len(x))
    x_mean = x.mean(axis=0)
    y_means = [sum(y(r).sum(axis=0) for r in blocks(every)) / len(x) for y in targets]
    fold = network.folds(groups, n_folds)
    stats = []
    for f in np.unique(fold):
        gram = np.zeros((x.shape[1], x.shape[1]))
        cross = [np.zeros((x.shape[1], len(m))) for m in y_means]
        sq = [np.zeros(len(m)) for m in y_means]
        for r in blocks(np.flatnonzero(fold == f)):
            xb = x[r] - x_mean
            gram += xb.T @ xb
            for t, (y, m) in enumerate(zip(targets, y_means)):
                yb = y(r) - m
                cross[t] += xb.T @ yb
                sq[t] += (yb ** 2).sum(axis=0)
        stats.append((gram, cross, sq))
    return x_mean, y_means, stats, len(x)


class WindowMLP(BaseEstimator, RegressorMixin):
    """A one-hidden-layer ReLU network from the audio window to the visual window.

    Input: the whitened ``pca_dims``-dim PCA of the flattened audio window (fitted on at most
    ``max_pca_rows`` training rows, an even stride); output: the window's W * Dv values
    (standardised). scikit-learn's MLPRegressor (Adam, minibatches of ``batch_size``) is
    trained one epoch at a time on every k-th row (k the smallest leaving at most
    ``max_rows``) of the utterances outside fold 0 (:func:`folds`) and stopped
    when its squared error on fold 0's utterances has not fallen by ``tol`` (relative) for
    ``patience`` epochs: held-out utterances, not held-out frames, whose neighbours 10 ms away
    are near copies. The L2 penalty is picked from ``alphas`` by the same held-out error,
    the weights kept are those of the best epoch, and ``residual_var_`` (W * Dv,) is their
    held-out squared error per output (in-sample with one utterance). The PCA is folded into
    the first layer: ``layers_`` [(weights (Dx, H), bias (H,)), (weights (H, Dy), bias
    (Dy,))] act on the raw window. Trained in float32, stored in float64, run in float32.
    """

    def __init__(self, hidden: int = 256, alphas=(3.0, 10.0, 30.0),
                 pca_dims: int = 128, max_epochs: int = 60, patience: int = 3,
                 tol: float = 1e-3, batch_size: int = 256, max_rows: int = 100000,
                 max_pca_rows: int = 40000, n_folds: int = 5, random_state: int = 0):
        self.hidden = hidden
        self.alphas = alphas
        self.pca_dims = pca_dims
        self.max_epochs = max_epochs
        self.patience = patience
        self.tol = tol
        self.batch_size = batch_size
        self.max_rows = max_rows
        self.max_pca_rows = max_pca_rows
        self.n_folds = n_folds
        self.random_state = random_state

    def fit(self, x: np.ndarray, y, groups: np.ndarray) -> "WindowMLP":
        """x (N, Dx); y: the targets (N, Dy) or a function of row indices giving them (as
        :func:`fold_stats` takes); groups (N,) source take of each row (:func:`folds`)."""
        target = y if callable(y) else (lambda rows: y[rows])
        fit_rows, held = network.held_out_rows(groups, self.n_folds, self.max_rows)
        pca, z = network.whitened_pca(x, fit_rows, self.pca_dims, self.max_pca_rows,
                                      self.random_state)
        t = lambda rows: np.vstack([target(b).astype(np.float32)
                                    for b in network.blocks(rows)])
        z_fit, z_held, y_fit, y_held = z(fit_rows), z(held), t(fit_rows), t(held)
        best = None
        for alpha in sorted(self.alphas):
            net, err, epochs = self._train(alpha, z_fit, y_fit, z_held, y_held)
            if best is None or err.mean() < best[1].mean():
                best = (alpha, err, epochs, net)
        self.alpha_, err, self.n_epochs_, (w, b) = best
        self.residual_var_ = err.astype(np.float64)
        self.layers_ = [network.fold_pca(pca, w[0], b[0]), (w[1].astype(np.float64),
                                                    b[1].astype(np.float64))]
        return self

    def _train(self, alpha, z_fit, y_fit, z_held, y_held):
        """One penalty: ((weights, biases) of the best epoch, its held-out squared error per
        output (Dy,), the epochs run)."""
        net = MLPRegressor(hidden_layer_sizes=(self.hidden,), alpha=alpha,
                           batch_size=min(self.batch_size, len(z_fit)),
                           random_state=self.random_state)
        best, ref, stale, epoch = None, np.inf, 0, 0
        while epoch < self.max_epochs and stale < self.patience:
            net.partial_fit(z_fit, y_fit)
            epoch += 1
            err = ((net.predict(z_held) - y_held) ** 2).mean(axis=0)
            if best is None or err.mean() < best[2].mean():
                best = ([c.copy() for c in net.coefs_], [c.copy() for c in net.intercepts_],
                        err)
            if err.mean() < ref * (1 - self.tol):
                ref, stale = err.mean(), 0
            else:
                stale += 1
        return (best[0], best[1]), best[2], epoch

    def predict(self, x: np.ndarray) -> np.ndarray:
        """The visual windows (N, Dy) of audio windows x (N, Dx), computed in float32
        (:func:`avmap.model.network.in_float32`)."""
        return network.forward(network.in_float32(self.layers_), x)


class CentreFrame:
    """The centre frame (N, Dv) of a window regression's output (N, W * Dv): a baseline."""

    def __init__(self, model: WindowMLP, length: int):
        self.model = model
        self.length = length

    def predict(self, x: np.ndarray) -> np.ndarray:
        win = self.model.predict(x)
        dv = win.shape[1] // self.length
        return win[:, self.length // 2 * dv:(self.length // 2 + 1) * dv]


class GMMRegression:
    """Joint-density GMM regression (MMSE) from x (N, Dx) to y (N, Dy)."""

    def __init__(self, n_components=16, pca_dims=24, random_state=0):
        self.n_components = n_components
        self.pca_dims = pca_dims
        self.random_state = random_state

    def fit(self, x: np.ndarray, y: np.ndarray) -> "GMMRegression":
        self.pca_ = PCA(min(self.pca_dims, x.shape[1]), random_state=self.random_state).fit(x)
        z = self.pca_.transform(x)
        self.gmm_ = GaussianMixture(self.n_components, covariance_type="full", reg_covar=1e-3,
                                    random_state=self.random_state, max_iter=200)
        self.gmm_.fit(np.hstack([z, y]))
        dz = z.shape[1]
        cov = self.gmm_.covariances_
        self.dz_ = dz
        self.szz_inv_ = np.linalg.inv(cov[:, :dz, :dz])
        self.gain_ = np.einsum("kyz,kzw->kyw", cov[:, dz:, :dz], self.szz_inv_)
        sign, logdet = np.linalg.slogdet(cov[:, :dz, :dz])
        self.log_norm_ = np.log(self.gmm_.weights_) - 0.5 * (logdet + dz * np.log(2 * np.pi))
        return self

    def _posterior_and_conditional(self, x: np.ndarray):
        """Component posteriors (N, K) given the audio and each component's conditional
        mean of y (N, K, Dy)."""
        z = self.pca_.transform(x)
        mu = self.gmm_.means_
        dz = self.dz_
        diff = z[:, None, :] - mu[None, :, :dz]                          # (N, K, Dz)
        maha = np.einsum("nkz,kzw,nkw->nk", diff, self.szz_inv_, diff)
        post = np.exp((self.log_norm_ - 0.5 * maha)
                      - logsumexp(self.log_norm_ - 0.5 * maha, axis=1)[:, None])
        return post, mu[None, :, dz:] + np.einsum("kyz,nkz->nky", self.gain_, diff)

    def predict(self, x: np.ndarray) -> np.ndarray:
        post, cond = self._posterior_and_conditional(x)
        return np.einsum("nk,nky->ny", post, cond)


class GMMMLPG(GMMRegression):
    """GMM mapping with dynamic features and MLPG, from the audio windows x (T, Dx) of one
    utterance to its visual trajectory (T, Dv); fitted on y = [frame, delta, delta-delta]
    (N, 3 Dv) (:func:`dynamic_targets`)."""

    def fit(self, x: np.ndarray, y: np.ndarray) -> "GMMMLPG":
        super().fit(x, y)
        cov = self.gmm_.covariances_
        dz = self.dz_
        cond = cov[:, dz:, dz:] - np.einsum("kyz,kzw->kyw", self.gain_, cov[:, :dz, dz:])
        self.cond_var_ = np.maximum(np.diagonal(cond, axis1=1, axis2=2), 1e-6)    # (K, 3 Dv)
        return self

    def gaussians(self, x: np.ndarray):
        """Per-frame mean and variance (T, 3 Dv) of [frame, delta, delta-delta] under the
        conditional mixture (its first two moments, diagonal)."""
        post, cond = self._posterior_and_conditional(x)
        mean = np.einsum("nk,nky->ny", post, cond)
        second = np.einsum("nk,nky->ny", post, cond ** 2 + self.cond_var_[None])
        return mean, np.maximum(second - mean ** 2, 1e-6)

    def predict(self, x: np.ndarray) -> np.ndarray:
        mean, var = self.gaussians(x)
        dv = mean.shape[1] // 3
        m, p = np.split(mean, 3, axis=1), np.split(1.0 / var, 3, axis=1)
        return trajectory.mlpg_dynamic((m[0], p[0]), (m[1], p[1]), (m[2], p[2]))[:, :dv]


def fit(fs: windows.FrameSet, cfg: BaselineConfig, length: int = 13,
        which=("ridge", "mlp", "gmm", "gmm-mlpg")):
    """Fit the baselines named in ``which`` on the training frames (the two window
    regressions always); returns ({name: fitted regressor}, {name:
    window regression}): the two maps of the audio window to the whole visual window (N,
    W * Dv) the hybrid can take as its expert (:mod:`avmap.synthesis.hybrid`): "ridge" (an
    :class:`UtteranceRidge`) and "mlp" (the :class:`WindowMLP` whose centre frame is the mlp
    baseline).

    Both ridges use every training window and share their fold statistics; the MLP every
    window outside fold 0; the two full-covariance GMMs (and their PCA) an even stride of at
    most ``cfg.gmm_max_frames`` of them: frames 10 ms apart are near copies, and EM on all
    211 000 frames of the paper-scale corpus took 5 of the pipeline's 12.5 minutes (measured
    there: every 4th or 8th frame moved their test and validation ACC by at most 0.011).
    """
    x, visual, centres, utterance = training_pairs(fs, length)
    groups = fs.source_ids()[utterance]
    target = lambda rows: visual_windows(visual, centres[rows], length)
    ridge, window = UtteranceRidge(cfg.ridge_alphas).fit_stats(*fold_stats(
        x, [lambda rows: visual[centres[rows]], target], groups))
    mlp = WindowMLP(cfg.mlp_hidden, cfg.mlp_alphas, cfg.mlp_pca_dims,
                    max_rows=cfg.mlp_max_frames, random_state=cfg.seed).fit(x, target, groups)
    fitted = {"ridge": ridge, "mlp": CentreFrame(mlp, length)}
    pick = network.even_stride(len(x), cfg.gmm_max_frames)
    x, y = x[pick], dynamic_targets(visual, centres[pick])
    dv = visual.shape[1]
    if "gmm" in which:
        fitted["gmm"] = GMMRegression(cfg.gmm_components, cfg.gmm_pca_dims,
                                      cfg.seed).fit(x, y[:, :dv])
    if "gmm-mlpg" in which:
        fitted["gmm-mlpg"] = GMMMLPG(cfg.gmm_components, cfg.gmm_pca_dims, cfg.seed).fit(x, y)
    return ({k: v for k, v in fitted.items() if k in which}, {"ridge": window, "mlp": mlp})


def predict_frames(fitted: dict, fs: windows.FrameSet, length: int = 13):
    """Every baseline for every utterance of ``fs``: a table utterance, frame, method, FAPs."""
    parts = []
    for i, audio in enumerate(fs.audio):
        x = audio_windows(audio, length)
        for name, model in fitted.items():
            parts.append(fs.prediction_table(i, name, model.predict(x)))
    return pd.concat(parts, ignore_index=True)
