"""Baselines a user would try instead of Fused HMM inversion, on the same windows and splits.

- ridge: ridge regression from the flattened W-frame audio window to the centre FAP frame
  (regularisation chosen by 5-fold cross-validation over training utterances,
  :class:`UtteranceRidge`);
- gmm: joint-density GMM regression (MMSE): a full-covariance GMM over [PCA of the audio
  window, FAP frame]; the estimate is the posterior-weighted conditional mean;
- gmm-mlpg: the GMM mapping with dynamic features (Toda, Black & Tokuda 2007/2008): a joint
  GMM over [PCA of the audio window, FAP frame, its delta and delta-delta]; per frame the
  conditional mixture's mean and (diagonal) variance of the three, then the most likely
  trajectory over the utterance (MLPG, :func:`avmap.trajectory.mlpg_dynamic`). Offline.

All arrays are standardised features; audio windows (N, W * Da), visual frames (N, Dv).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from sklearn.decomposition import PCA
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.mixture import GaussianMixture

from avmap import settings, trajectory, windows
from avmap.fhmm import logsumexp


@dataclass
class BaselineConfig:
    """The ``baselines`` section of config.yaml."""

    ridge_alphas: tuple = (0.1, 1.0, 10.0, 100.0, 1000.0, 10000.0)
    gmm_components: int = 16
    gmm_pca_dims: int = 24
    gmm_max_frames: int = 40000
    seed: int = 0

    @classmethod
    def from_dict(cls, d: dict | None) -> "BaselineConfig":
        return settings.from_mapping(cls, d, "baselines")


def training_pairs(fs: windows.FrameSet, length: int = 13, dynamic: bool = False,
                   window: bool = False):
    """Every valid training window: audio windows (N, W * Da), centre FAP frames (N, Dv)
    (with ``dynamic``, with their delta and delta-delta, (N, 3 Dv); with ``window``, the
    whole visual window, (N, W * Dv)) and the index of the utterance each comes from (N,).
    Filled in place: the audio windows are the largest array of the baselines (0.86 GB at
    paper scale), so they are never held twice."""
    centres = [windows.valid_centres(ok, length) for ok in fs.valid]
    n, da, dv = sum(map(len, centres)), fs.audio[0].shape[1], fs.visual[0].shape[1]
    xa = np.empty((n, length * da))
    yv = np.empty((n, length * dv if window else 3 * dv if dynamic else dv))
    groups = np.empty(n, np.int64)
    at = 0
    for i, (audio, visual, c) in enumerate(zip(fs.audio, fs.visual, centres)):
        rows = slice(at, at + len(c))
        xa[rows] = windows.stack(audio, c, length).reshape(len(c), -1)
        y = windows.stack(visual, c, length).reshape(len(c), -1) if window else visual[c]
        if dynamic and not window:
            before, after = visual[c - 1], visual[c + 1]
            y = np.hstack([y, (after - before) / 2, after - 2 * y + before])
        yv[rows], groups[rows] = y, i
        at += len(c)
    return xa, yv, groups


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
    exploded at utterance edges (up to 17 000 FAPU). Here each fold leaves out whole
    utterances (utterance i in fold i mod ``n_folds``); the errors of all penalties come from
    per-fold Gram matrices (Dx, Dx), so x is never copied whole. With one utterance the
    largest penalty is used. ``residual_var_`` (Dy,): each output's held-out mean squared
    error at the chosen penalty (in-sample with one utterance).
    """

    def __init__(self, alphas=(0.1, 1.0, 10.0, 100.0, 1000.0, 10000.0), n_folds: int = 5):
        self.alphas = alphas
        self.n_folds = n_folds

    def fit(self, x: np.ndarray, y: np.ndarray, groups: np.ndarray) -> "UtteranceRidge":
        """x (N, Dx), y (N, Dy), groups (N,) utterance of each row."""
        alphas = np.sort(np.asarray(self.alphas, np.float64))
        self.x_mean_, y_mean = x.mean(axis=0), y.mean(axis=0)
        ids = np.unique(groups, return_inverse=True)[1]
        folds = ids % max(1, min(self.n_folds, ids.max() + 1))
        stats = []
        for f in np.unique(folds):
            xf = x[folds == f]
            xf -= self.x_mean_                                  # in place: one copy of a fold
            yf = y[folds == f] - y_mean
            stats.append((xf.T @ xf, xf.T @ yf, (yf ** 2).sum(axis=0)))
            del xf
        gram, cross = sum(s[0] for s in stats), sum(s[1] for s in stats)
        eye = np.eye(len(gram))
        sse = lambda w, g, c, yy: yy - 2 * (w * c).sum(axis=0) + (w * (g @ w)).sum(axis=0)
        errors = np.zeros((len(alphas), y.shape[1]))
        for a, alpha in enumerate(alphas):
            for g, c, yy in stats if len(stats) > 1 else ():
                errors[a] += sse(np.linalg.solve(gram - g + alpha * eye, cross - c), g, c, yy)
        self.cv_mse_ = errors.sum(axis=1) / (len(x) * y.shape[1])
        best = int(np.argmin(self.cv_mse_)) if len(stats) > 1 else len(alphas) - 1
        self.alpha_ = float(alphas[best])
        self.coef_ = np.linalg.solve(gram + self.alpha_ * eye, cross)           # (Dx, Dy)
        self.intercept_ = y_mean - self.x_mean_ @ self.coef_
        self.residual_var_ = (errors[best] if len(stats) > 1 else
                              sse(self.coef_, gram, cross, sum(s[2] for s in stats))) / len(x)
        return self

    def predict(self, x: np.ndarray) -> np.ndarray:
        return x @ self.coef_ + self.intercept_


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
    (N, 3 Dv) of :func:`training_pairs` with ``dynamic=True``."""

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


def even_stride(n: int, max_rows: int) -> np.ndarray:
    """Indices of every k-th of ``n`` rows, k the smallest stride leaving <= ``max_rows``."""
    return np.arange(0, n, max(1, -(-n // max_rows)))


def fit(fs: windows.FrameSet, cfg: BaselineConfig, length: int = 13) -> dict:
    """Fit the baselines on the training frames; returns {name: fitted regressor}.

    Ridge uses every training window; the two full-covariance GMMs (and their PCA) an even
    stride of at most ``cfg.gmm_max_frames`` of them: frames 10 ms apart are near copies, and
    EM on all 211 000 frames of the paper-scale corpus took 5 of the pipeline's 12.5 minutes
    (measured there: every 4th or 8th frame moved their test and validation ACC by at most
    0.011).
    """
    x, y, groups = training_pairs(fs, length, dynamic=True)
    dv = y.shape[1] // 3
    ridge = UtteranceRidge(cfg.ridge_alphas).fit(x, y[:, :dv], groups)
    pick = even_stride(len(x), cfg.gmm_max_frames)
    x, y = x[pick], y[pick]
    gmm = GMMRegression(cfg.gmm_components, cfg.gmm_pca_dims, cfg.seed).fit(x, y[:, :dv])
    mlpg = GMMMLPG(cfg.gmm_components, cfg.gmm_pca_dims, cfg.seed).fit(x, y)
    return {"ridge": ridge, "gmm": gmm, "gmm-mlpg": mlpg}


def predict_frames(fitted: dict, fs: windows.FrameSet, length: int = 13):
    """Every baseline for every utterance of ``fs``: a table utterance, frame, method, FAPs."""
    parts = []
    for i, audio in enumerate(fs.audio):
        x = audio_windows(audio, length)
        for name, model in fitted.items():
            parts.append(fs.prediction_table(i, name, model.predict(x)))
    return pd.concat(parts, ignore_index=True)
