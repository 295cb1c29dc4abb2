"""Baselines a user would try instead of Fused HMM inversion, on the same windows and splits.

- ridge: ridge regression from the flattened W-frame audio window to the centre FAP frame
  (regularisation chosen by generalised cross-validation on the training split);
- gmm: joint-density GMM regression (MMSE): a full-covariance GMM over [PCA of the audio
  window, FAP frame]; the estimate is the posterior-weighted conditional mean.

All arrays are standardised features; audio windows (N, W * Da), visual frames (N, Dv).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from sklearn.decomposition import PCA
from sklearn.linear_model import RidgeCV
from sklearn.mixture import GaussianMixture

from avmap import settings, windows
from avmap.fhmm import logsumexp


@dataclass
class BaselineConfig:
    """The ``baselines`` section of config.yaml."""

    ridge_alphas: tuple = (0.1, 1.0, 10.0, 100.0, 1000.0, 10000.0)
    gmm_components: int = 16
    gmm_pca_dims: int = 24
    seed: int = 0

    @classmethod
    def from_dict(cls, d: dict | None) -> "BaselineConfig":
        return settings.from_mapping(cls, d, "baselines")


def training_pairs(fs: windows.FrameSet, length: int = 13):
    """Every valid training window: audio windows (N, W * Da) and centre FAP frames (N, Dv)."""
    xa, yv = [], []
    for audio, visual, ok in zip(fs.audio, fs.visual, fs.valid):
        c = windows.valid_centres(ok, length)
        xa.append(windows.stack(audio, c, length).reshape(len(c), -1))
        yv.append(visual[c])
    return np.concatenate(xa), np.concatenate(yv)


def audio_windows(audio: np.ndarray, length: int = 13) -> np.ndarray:
    """The window around every frame of one utterance (edges repeated): (T, W * Da)."""
    h = length // 2
    return windows.stack(windows.pad_edges(audio, h), np.arange(len(audio)) + h,
                         length).reshape(len(audio), -1)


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

    def predict(self, x: np.ndarray) -> np.ndarray:
        z = self.pca_.transform(x)
        mu = self.gmm_.means_
        dz = self.dz_
        diff = z[:, None, :] - mu[None, :, :dz]                          # (N, K, Dz)
        maha = np.einsum("nkz,kzw,nkw->nk", diff, self.szz_inv_, diff)
        post = np.exp((self.log_norm_ - 0.5 * maha)
                      - logsumexp(self.log_norm_ - 0.5 * maha, axis=1)[:, None])
        cond = mu[None, :, dz:] + np.einsum("kyz,nkz->nky", self.gain_, diff)
        return np.einsum("nk,nky->ny", post, cond)


def fit(fs: windows.FrameSet, cfg: BaselineConfig, length: int = 13) -> dict:
    """Fit the baselines on the training frames; returns {name: fitted regressor}."""
    x, y = training_pairs(fs, length)
    ridge = RidgeCV(alphas=np.asarray(cfg.ridge_alphas)).fit(x, y)
    gmm = GMMRegression(cfg.gmm_components, cfg.gmm_pca_dims, cfg.seed).fit(x, y)
    return {"ridge": ridge, "gmm": gmm}


def predict_frames(fitted: dict, fs: windows.FrameSet, length: int = 13):
    """Every baseline for every utterance of ``fs``: a table utterance, frame, method, FAPs."""
    parts = []
    for i, audio in enumerate(fs.audio):
        x = audio_windows(audio, length)
        for name, model in fitted.items():
            parts.append(fs.prediction_table(i, name, model.predict(x)))
    return pd.concat(parts, ignore_index=True)
