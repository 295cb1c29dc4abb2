"""The Fused HMM of one subset (structure 1: audio is the reliable stream).

- audio component HMM: left-right Gaussian HMM on audio frames (hmmlearn GaussianHMM);
- visual component HMM: left-right HMM with Gaussian-mixture emissions (hmmlearn GMMHMM);
- coupling: one Gaussian mixture per audio state over the visual frames that the audio Viterbi
  path assigns to it (scikit-learn GaussianMixture).

Observation sequences are windows: arrays (N, T, D) of N windows of T frames of D features.
Covariances are "diag" (variances (.., D)) or "full" (matrices (.., D, D)) for all three parts.
Saved as .npz (no pickle) + .json metadata.
"""
from __future__ import annotations

import copy
import json
import warnings
from pathlib import Path

import numpy as np
from hmmlearn import hmm
from sklearn.base import BaseEstimator
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture
from sklearn.utils.validation import check_is_fitted

from avmap.model.hmm import (baum_welch_sums, forward_backward, gauss_terms, log_normal_diag,
                             logsumexp, viterbi)


def left_right(n: int, stay: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Start probabilities (n,) and transition matrix (n, n) of a left-right chain."""
    start = np.zeros(n)
    start[0] = 1.0
    trans = np.eye(n) * stay + np.eye(n, k=1) * (1 - stay)
    trans[-1, -1] = 1.0
    return start, trans


def flat_segments(n_windows: int, length: int, n_states: int) -> np.ndarray:
    """State of each frame under a flat start: every window split evenly, shape (N * T,)."""
    per = np.minimum((np.arange(length) * n_states) // length, n_states - 1)
    return np.tile(per, n_windows)


COVARIANCE_TYPES = ("diag", "full")


def _cov(x: np.ndarray, kind: str, floor: float) -> np.ndarray:
    """Floored covariance of frames x (N, D): variances (D,) or a matrix (D, D)."""
    if kind == "diag":
        return x.var(axis=0) + floor
    return np.atleast_2d(np.cov(x, rowvar=False, bias=True)) + floor * np.eye(x.shape[1])


def _fit_gmm(x: np.ndarray, n_mix: int, floor: float, seed: int,
             kind: str = "diag") -> GaussianMixture:
    """A diagonal GMM with at most ``n_mix`` components, fewer when data are scarce.

    Each component needs at least max(4, D // 5 + 2) of the (N, D) frames ``x``.
    """
    per_component = max(4, x.shape[1] // 5 + 2)
    n_mix = int(max(1, min(n_mix, len(x) // per_component)))
    gmm = GaussianMixture(n_mix, covariance_type=kind, reg_covar=floor, random_state=seed,
                          max_iter=100)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gmm.fit(x)
    return gmm


class FusedHMM(BaseEstimator):
    """Fused HMM of one subset: audio HMM, visual GMM-HMM and coupling GMMs (structure 1).

    Parameters
    ----------
    n_audio_states : int, default 4
        States of the left-right audio component HMM.
    n_visual_states : int, default 3
        States of the left-right visual component HMM.
    n_visual_mix : int, default 2
        Gaussians per visual state.
    n_coupling_mix : int, default 2
        Gaussians of the coupling distribution b^av_j per audio state j.
    covariance_type : {"diag", "full"}, default "diag"
        Covariances of all three parts (inversion needs "diag").
    n_iter : int, default 20
        Baum-Welch iterations of each component HMM.
    tol : float, default 0.01
        Baum-Welch stops when the total log-likelihood gains less.
    var_floor : float, default 0.01
        Variance floor, in units of the standardised features.
    n_segmental : int, default 5
        Rounds of segmental k-means refining the audio HMM's flat start.
    random_state : int, default 0
        Seed of the mixture initialisations.

    Attributes
    ----------
    audio_hmm_ : hmmlearn.hmm.GaussianHMM
    visual_hmm_ : hmmlearn.hmm.GMMHMM
    coupling_ : list of (weights (K,), means (K, Dv), covariances) per audio state
    audio_converged_, visual_converged_ : bool
    audio_loglik_, visual_loglik_ : float, per-frame training log-likelihoods
    n_windows_ : int, windows fitted on
    """

    def __init__(self, n_audio_states=4, n_visual_states=3, n_visual_mix=2, n_coupling_mix=2,
                 covariance_type="diag", n_iter=20, tol=1e-2, var_floor=1e-2, n_segmental=5,
                 random_state=0):
        self.n_audio_states = n_audio_states
        self.n_visual_states = n_visual_states
        self.n_visual_mix = n_visual_mix
        self.n_coupling_mix = n_coupling_mix
        self.covariance_type = covariance_type
        self.n_iter = n_iter
        self.tol = tol
        self.var_floor = var_floor
        self.n_segmental = n_segmental
        self.random_state = random_state

    # ------------------------------------------------------------------ fitting
    def fit(self, audio: np.ndarray, visual: np.ndarray) -> "FusedHMM":
        """Fit on paired windows.

        Parameters
        ----------
        audio : (N, T, Da) audio windows, standardised.
        visual : (N, T, Dv) the visual windows of the same frames.

        Returns
        -------
        self
        """
        if self.covariance_type not in COVARIANCE_TYPES:
            raise ValueError(f"covariance_type {self.covariance_type!r} is not one of "
                             f"{COVARIANCE_TYPES}")
        n, t, _ = audio.shape
        if n < 2:
            raise ValueError(f"a Fused HMM needs at least 2 windows, got {n}")
        self.audio_hmm_ = self._fit_audio(audio)
        self.visual_hmm_ = self._fit_visual(visual)
        states = decode_windows(self.audio_hmm_, audio)
        self.audio_loglik_ = score_windows(self.audio_hmm_, audio) / (n * t)
        self.visual_loglik_ = score_windows(self.visual_hmm_, visual) / (n * t)
        xv = visual.reshape(n * t, -1)
        self.coupling_ = [self._coupling(xv[states == j], xv) for j in range(self.n_audio_states)]
        self.audio_converged_ = _converged(self.audio_hmm_)
        self.visual_converged_ = _converged(self.visual_hmm_)
        self.n_windows_ = int(n)
        return self

    def _fit_audio(self, windows):
        """The audio component HMM on windows (N, T, Da)."""
        n, t, _ = windows.shape
        x = windows.reshape(n * t, -1)
        k = self.n_audio_states
        seg = flat_segments(n, t, k)
        kind = self.covariance_type
        model = hmm.GaussianHMM(k, covariance_type=kind, n_iter=self.n_iter, tol=self.tol,
                                min_covar=self.var_floor, init_params="", params="stmc",
                                implementation="scaling", random_state=self.random_state)
        model.n_features = x.shape[1]
        model.startprob_, model.transmat_ = left_right(k, 1 - k / t)
        for _ in range(self.n_segmental):  # segmental k-means from the flat segmentation
            used = [j for j in range(k) if (seg == j).sum() > 1]
            if len(used) < k:
                break
            model.means_ = np.stack([x[seg == j].mean(axis=0) for j in range(k)])
            model.covars_ = np.stack([_cov(x[seg == j], kind, self.var_floor)
                                      for j in range(k)])
            seg = decode_windows(model, windows)
        return _fit_guarded(model, windows)

    def _fit_visual(self, windows):
        """The visual component HMM on windows (N, T, Dv)."""
        n, t, _ = windows.shape
        x = windows.reshape(n * t, -1)
        k, m = self.n_visual_states, self.n_visual_mix
        seg = flat_segments(n, t, k)
        kind = self.covariance_type
        model = hmm.GMMHMM(k, n_mix=m, covariance_type=kind, n_iter=self.n_iter, tol=self.tol,
                           min_covar=self.var_floor, init_params="", params="stmcw",
                           implementation="scaling", random_state=self.random_state)
        model.startprob_, model.transmat_ = left_right(k, 1 - k / t)
        w, mu, var = [], [], []
        for j in range(k):
            g = _fit_gmm(x[seg == j], m, self.var_floor, self.random_state, kind)
            pad = m - g.n_components  # scarce data: duplicate components with tiny weight
            w.append(np.concatenate([g.weights_, np.full(pad, 1e-3)]))
            mu.append(np.concatenate([g.means_, np.repeat(g.means_[:1], pad, 0)]))
            var.append(np.concatenate([g.covariances_, np.repeat(g.covariances_[:1], pad, 0)]))
        model.weights_ = np.stack([wi / wi.sum() for wi in w])
        model.means_, model.covars_ = np.stack(mu), np.stack(var)
        return _fit_guarded(model, windows)

    def _coupling(self, x, everything):
        """Coupling GMM of one audio state: weights (K,), means (K, Dv), covariances (K, Dv)
        or (K, Dv, Dv); reg_covar adds the variance floor."""
        if len(x) < 2:  # an audio state the Viterbi path never visits: the visual prior
            x = everything
        g = _fit_gmm(x, self.n_coupling_mix, self.var_floor, self.random_state,
                     self.covariance_type)
        return g.weights_, g.means_, g.covariances_

    # ------------------------------------------------------------------ inference
    def audio_decode(self, audio: np.ndarray) -> tuple[float, np.ndarray]:
        """Viterbi log-likelihood and state path (T,) of one audio window (T, Da)."""
        check_is_fitted(self, "audio_hmm_")
        return self.audio_hmm_.decode(audio, algorithm="viterbi")

    # ------------------------------------------------------------------ storage
    def to_arrays(self) -> dict[str, np.ndarray]:
        """All fitted parameters as plain arrays (names are stable; see from_arrays)."""
        check_is_fitted(self, "audio_hmm_")
        a, v = self.audio_hmm_, self.visual_hmm_
        out = {"a_start": a.startprob_, "a_trans": a.transmat_, "a_means": a.means_,
               "a_vars": (np.diagonal(a.covars_, axis1=1, axis2=2)
                          if self.covariance_type == "diag" else a.covars_),
               "v_start": v.startprob_, "v_trans": v.transmat_, "v_weights": v.weights_,
               "v_means": v.means_, "v_vars": v.covars_}
        k = max(len(c[0]) for c in self.coupling_)
        cw = np.zeros((self.n_audio_states, k))
        d = v.means_.shape[-1]
        cm = np.zeros((self.n_audio_states, k, d))
        cv = np.ones((self.n_audio_states, k, d)) if self.covariance_type == "diag" \
            else np.tile(np.eye(d), (self.n_audio_states, k, 1, 1))
        for j, (w, mu, var) in enumerate(self.coupling_):
            cw[j, :len(w)], cm[j, :len(w)], cv[j, :len(w)] = w, mu, var
        out.update(c_weights=cw, c_means=cm, c_vars=cv)
        return out

    def metadata(self) -> dict:
        """The hyper-parameters (``get_params``) and fit statistics, for the .json file."""
        check_is_fitted(self, "audio_hmm_")
        return {"params": self.get_params(),
                "n_windows": self.n_windows_, "audio_converged": self.audio_converged_,
                "visual_converged": self.visual_converged_,
                "audio_loglik": self.audio_loglik_, "visual_loglik": self.visual_loglik_,
                "implementation": [self.audio_hmm_.implementation,
                                   self.visual_hmm_.implementation]}

    @classmethod
    def from_arrays(cls, arrays: dict, meta: dict) -> "FusedHMM":
        model = cls(**meta["params"])
        kind = model.covariance_type
        a = hmm.GaussianHMM(model.n_audio_states, covariance_type=kind, implementation="scaling")
        a.n_features = arrays["a_means"].shape[1]
        a.startprob_, a.transmat_ = arrays["a_start"], arrays["a_trans"]
        a.means_, a.covars_ = arrays["a_means"], arrays["a_vars"]
        v = hmm.GMMHMM(model.n_visual_states, n_mix=model.n_visual_mix, covariance_type=kind,
                       implementation="scaling")
        v.n_features = arrays["v_means"].shape[-1]
        v.startprob_, v.transmat_ = arrays["v_start"], arrays["v_trans"]
        v.weights_, v.means_, v.covars_ = arrays["v_weights"], arrays["v_means"], arrays["v_vars"]
        a.implementation, v.implementation = meta.get("implementation", ["scaling"] * 2)
        model.audio_hmm_, model.visual_hmm_ = a, v
        model.coupling_ = [(w[w > 0], m[w > 0], s[w > 0]) for w, m, s in
                           zip(arrays["c_weights"], arrays["c_means"], arrays["c_vars"])]
        for key in ("n_windows", "audio_converged", "visual_converged", "audio_loglik",
                    "visual_loglik"):
            setattr(model, key + "_", meta[key])
        return model


def map_adapt(prior: FusedHMM, audio: np.ndarray, visual: np.ndarray, tau: float,
              adapt_audio: bool = True) -> FusedHMM:
    """A copy of ``prior`` whose Gaussian means are MAP-adapted to paired windows.

    One E-step of ``prior`` on the windows (audio (N, T, Da), visual (N, T, Dv)); every mean
    becomes (tau mu_prior + sum_t gamma_t x_t) / (tau + sum_t gamma_t), gamma the posterior of
    its state (and mixture component): the relevance-MAP adaptation of speaker-adapted HMM
    systems (Gauvain & Lee 1994; Reynolds et al. 2000), here from the pooled model of a
    visual class to one of its subsets. A component the windows hardly visit keeps the prior
    mean; one they visit much more than ``tau`` frames takes theirs. Weights, variances and
    transitions stay the prior's. Diagonal covariances only. Without ``adapt_audio`` the audio
    HMM stays the prior's too (only the visual and coupling means move: a new face, not a new
    voice, :mod:`avmap.app.adaptation`).
    """
    if prior.covariance_type != "diag":
        raise ValueError("MAP adaptation supports covariance_type = diag only")
    n, t, _ = audio.shape
    xa, xv = audio.reshape(n * t, -1), visual.reshape(n * t, -1)
    model = copy.deepcopy(prior)
    a, v = model.audio_hmm_, model.visual_hmm_
    adapt = lambda mu, g, x: (tau * mu + g.T @ x) / (tau + g.sum(axis=0))[:, None]
    if adapt_audio:
        a.means_ = adapt(a.means_, posteriors_windows(a, audio)[0].reshape(n * t, -1), xa)
    post, within = posteriors_windows(v, visual)                          # (N, T, Kv[, Mv])
    resp = (post[..., None] * within).reshape(n * t, v.n_components, v.n_mix)
    v.means_ = np.stack([adapt(v.means_[i], resp[:, i], xv) for i in range(v.n_components)])
    states = decode_windows(a, audio)                     # along the (adapted) audio HMM
    coupling = []
    for j, (w, mu, var) in enumerate(model.coupling_):
        x = xv[states == j]
        comp = np.log(w)[None] + np.stack([log_normal_diag(x, mu[k], var[k])
                                           for k in range(len(w))], 1)
        resp = np.exp(comp - logsumexp(comp, axis=1)[:, None]) if len(x) else \
            np.zeros((0, len(w)))
        coupling.append((w, adapt(mu, resp, x), var))
    model.coupling_ = coupling
    model.audio_loglik_ = score_windows(a, audio) / (n * t)
    model.visual_loglik_ = score_windows(v, visual) / (n * t)
    model.n_windows_ = int(n)
    return model


def save(models: dict[int, FusedHMM], path: str | Path) -> None:
    """Save models keyed by subset id to ``path``.npz (no pickle) and ``path``.json."""
    path = Path(path)
    arrays, meta = {}, {}
    for sid, m in models.items():
        for k, v in m.to_arrays().items():
            arrays[f"s{sid}/{k}"] = np.asarray(v, dtype=np.float64)
        meta[str(sid)] = m.metadata()
    np.savez(path.with_suffix(".npz"), **arrays)
    path.with_suffix(".json").write_text(json.dumps(meta, indent=1))


class ModelError(ValueError):
    """A model file that cannot be used; the message names the file, subset and array."""


#: The arrays of one subset in a shard file, as :meth:`FusedHMM.to_arrays` names them.
ARRAYS = ("a_start", "a_trans", "a_means", "a_vars", "v_start", "v_trans", "v_weights",
          "v_means", "v_vars", "c_weights", "c_means", "c_vars")
_META_KEYS = ("params", "n_windows", "audio_converged", "visual_converged", "audio_loglik",
              "visual_loglik")


def check_arrays(arrays: dict, params: dict, where: str) -> None:
    """Refuse a subset's arrays that a fitted FusedHMM cannot have: missing, non-finite, of
    shapes that disagree with ``params`` (state and mixture counts) or with each other,
    non-positive variances, probability rows that do not sum to one. ``where`` starts every
    message (file and subset)."""
    missing = [k for k in ARRAYS if k not in arrays]
    if missing:
        raise ModelError(f"{where}: arrays {missing} are missing")
    ka, kv, mv = params["n_audio_states"], params["n_visual_states"], params["n_visual_mix"]
    da, dv = arrays["a_means"].shape[-1], arrays["v_means"].shape[-1]
    kc = arrays["c_weights"].shape[-1]
    diag = params.get("covariance_type", "diag") == "diag"
    shapes = {"a_start": (ka,), "a_trans": (ka, ka), "a_means": (ka, da),
              "a_vars": (ka, da) if diag else (ka, da, da), "v_start": (kv,),
              "v_trans": (kv, kv), "v_weights": (kv, mv), "v_means": (kv, mv, dv),
              "v_vars": (kv, mv, dv) if diag else (kv, mv, dv, dv), "c_weights": (ka, kc),
              "c_means": (ka, kc, dv), "c_vars": (ka, kc, dv) if diag else (ka, kc, dv, dv)}
    for name, shape in shapes.items():
        a = arrays[name]
        if a.shape != shape:
            raise ModelError(f"{where}: array {name} has shape {a.shape}, expected {shape}")
        if not np.isfinite(a).all():
            raise ModelError(f"{where}: array {name} holds NaN or infinite values")
    for name in ("a_vars", "v_vars", "c_vars"):
        v = arrays[name] if diag else np.diagonal(arrays[name], axis1=-2, axis2=-1)
        if (v <= 0).any():
            raise ModelError(f"{where}: array {name} holds variances <= 0")
    for name in ("a_start", "a_trans", "v_start", "v_trans", "v_weights", "c_weights"):
        a = arrays[name]
        sums = a.sum(-1)
        if (a < 0).any() or not np.allclose(sums, 1.0, atol=1e-6):
            raise ModelError(f"{where}: array {name} is not a probability distribution per "
                             f"row (rows sum to {np.round(np.ravel(sums), 6).tolist()})")


def load(path: str | Path) -> dict[int, FusedHMM]:
    """Load models saved by :func:`save` (arrays read with allow_pickle=False), checking every
    array (:func:`check_arrays`); a damaged file is a :class:`ModelError` naming it."""
    path = Path(path)
    meta_path, npz_path = path.with_suffix(".json"), path.with_suffix(".npz")
    try:
        meta = json.loads(meta_path.read_text())
    except FileNotFoundError:
        raise ModelError(f"{meta_path}: model metadata not found") from None
    except (OSError, ValueError) as exc:
        raise ModelError(f"{meta_path}: not readable model metadata ({exc})") from None
    if not isinstance(meta, dict):
        raise ModelError(f"{meta_path}: model metadata must be an object of subsets, "
                         f"not a {type(meta).__name__}")
    try:
        with np.load(npz_path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise ModelError(f"{npz_path}: model arrays not found") from None
    except Exception as exc:       # BadZipFile, EOFError, ValueError (pickled data), ...
        raise ModelError(f"{npz_path}: not a readable .npz model file "
                         f"({type(exc).__name__}: {exc})") from None
    out = {}
    for sid, m in meta.items():
        where = f"{npz_path}: subset {sid}"
        if not (isinstance(sid, str) and sid.isdigit()) or not isinstance(m, dict):
            raise ModelError(f"{meta_path}: entry {sid!r} is not a subset id with its metadata")
        lacking = [k for k in _META_KEYS if k not in m]
        if lacking:
            raise ModelError(f"{meta_path}: subset {sid} lacks {lacking}")
        unknown = sorted(set(m["params"]) - set(FusedHMM().get_params()))
        if unknown:
            raise ModelError(f"{meta_path}: subset {sid}: unknown parameters {unknown}")
        pre = f"s{sid}/"
        mine = {k[len(pre):]: v for k, v in arrays.items() if k.startswith(pre)}
        check_arrays(mine, {**FusedHMM().get_params(), **m["params"]}, where)
        out[int(sid)] = FusedHMM.from_arrays(mine, m)
    return out


def _converged(model) -> bool:
    return bool(model.fit_converged_) and not model.em_failed_








def _diag_emissions(model):
    """Log weights (K, M), means (K, M, D) and variances (K, M, D) of a diagonal hmmlearn
    GMMHMM, or of a diagonal GaussianHMM as one component per state (M = 1)."""
    if isinstance(model, hmm.GMMHMM):
        with np.errstate(divide="ignore"):
            return np.log(model.weights_), model.means_, model.covars_
    return np.zeros((model.n_components, 1)), model.means_[:, None], model._covars_[:, None]


def emission_logliks(model, x: np.ndarray):
    """Per-component and per-state log-likelihoods of windows x (N, W, D) under a diagonal
    hmmlearn GaussianHMM or GMMHMM: (N, W, K, M) and (N, W, K).

    The expanded quadratic form, as hmmlearn computes it (one matrix product per term)."""
    logw, mu, var = _diag_emissions(model)
    k, m, d = mu.shape
    mu, var = mu.reshape(k * m, d), var.reshape(k * m, d)
    flat = x.reshape(-1, d)
    lpr = -0.5 * (d * np.log(2 * np.pi) + np.log(var).sum(1) + (mu ** 2 / var).sum(1)
                  - 2 * flat @ (mu / var).T + (flat ** 2) @ (1.0 / var).T)
    comp = logw + lpr.reshape(x.shape[0], x.shape[1], k, m)
    return comp, logsumexp(comp, axis=3)


def _log_topology(model):
    with np.errstate(divide="ignore"):
        return np.log(model.startprob_), np.log(model.transmat_)




def _flat(x: np.ndarray):
    """Windows (N, W, D) as hmmlearn takes them: frames (N * W, D) and lengths (N,)."""
    return x.reshape(-1, x.shape[-1]), np.full(x.shape[0], x.shape[1])


def decode_windows(model, x: np.ndarray) -> np.ndarray:
    """Viterbi state of every frame of windows x (N, W, D) under an hmmlearn GaussianHMM or
    GMMHMM, flattened (N * W,) as ``model.predict(x.reshape(N * W, D), lengths)`` returns it
    (vectorised over the windows for diagonal covariances, hmmlearn's loop otherwise)."""
    if model.covariance_type != "diag":
        return model.predict(*_flat(x))
    return viterbi(*_log_topology(model), emission_logliks(model, x)[1])[1].ravel()


def score_windows(model, x: np.ndarray) -> float:
    """Total log-likelihood of windows x (N, W, D), as ``model.score(x.reshape(N * W, D),
    lengths)`` (vectorised for diagonal covariances)."""
    if model.covariance_type != "diag":
        return float(model.score(*_flat(x)))
    return float(forward_backward(*_log_topology(model), emission_logliks(model, x)[1])[0].sum())


def posteriors_windows(model, x: np.ndarray):
    """State posteriors (N, W, K) and, within each state, mixture-component
    responsibilities (N, W, K, M) of windows x (N, W, D) under a diagonal hmmlearn model."""
    comp, b = emission_logliks(model, x)
    gamma = forward_backward(*_log_topology(model), b)[1]
    return gamma, np.exp(comp - b[..., None])


def baum_welch(model, x: np.ndarray, n_iter: int, tol: float, floor: float) -> bool:
    """Baum-Welch of a diagonal hmmlearn GaussianHMM or GMMHMM on equal-length windows x
    (N, W, D), in place: each E-step one compiled pass over the windows
    (:func:`avmap.model.hmm.baum_welch_sums`: forward-backward with per-frame scaling, in log
    space for a window where it underflows); hmmlearn handles one sequence at a time in
    Python, which dominated training time.

    The schedule is hmmlearn's: E-step, M-step, stop when the total log-likelihood (before
    the M-step) gained less than ``tol``; zeros of startprob_ / transmat_ stay zero, so a
    left-right topology is kept. M-step of the variances: GMMHMM, floored at ``floor`` (added);
    GaussianHMM, hmmlearn's own (its default covars_prior 0.01 over the state occupancy).
    Returns True when it stopped by ``tol`` (hmmlearn also calls reaching ``n_iter``
    converged; this does not).
    """
    gmm = isinstance(model, hmm.GMMHMM)
    x = np.ascontiguousarray(x, dtype=np.float64)
    prev = -np.inf
    for _ in range(n_iter):
        logpi, loga = _log_topology(model)
        logw, mu, var = _diag_emissions(model)
        if np.isnan(logw).any() or not all(np.isfinite(a).all() for a in (
                model.startprob_, model.transmat_, mu, var)):
            return False      # a state lost its occupancy: failed (the caller checks for it)
        prec, const = gauss_terms(var)
        total, first, xi, rk, obs, sq = baum_welch_sums(
            x, *(np.ascontiguousarray(a, dtype=np.float64) for a in (
                model.startprob_, model.transmat_, logpi, loga, logw, mu, prec, const)))
        model.startprob_ = first / len(x)
        model.transmat_ = xi / np.maximum(xi.sum(axis=1, keepdims=True), 1e-300)
        if gmm:
            denom = np.maximum(rk, 1e-10)[..., None]
            model.weights_ = rk / np.maximum(rk.sum(axis=1, keepdims=True), 1e-300)
            model.means_ = obs / denom
            model.covars_ = np.maximum(sq / denom - model.means_ ** 2, 0.0) + floor
        else:
            post, obs, sq = rk[:, 0, None], obs[:, 0], sq[:, 0]
            means = obs / post
            model.means_ = means
            model._covars_ = (model.covars_prior + sq - 2 * means * obs + means ** 2 * post) \
                / np.maximum(post, 1e-5)
        if total - prev < tol:
            return True
        prev = total
    return False


_PARAMS = ("startprob_", "transmat_", "means_", "covars_", "weights_")


def _fit_guarded(model, windows: np.ndarray):
    """Baum-Welch from the model's initial parameters on windows (N, W, D), with guards for
    small data.

    Diagonal covariances: :func:`baum_welch` (vectorised over the windows); full ones:
    hmmlearn's ``fit`` (it loops over the windows in Python). When EM fails or yields
    non-finite parameters with hmmlearn's "scaling" forward pass (it underflows on extreme
    likelihoods), it is tried again in "log" space; if that fails too (degenerate data, e.g.
    constant features), the initial parameters are kept, in log space, and the model is
    marked not converged. Zero rows of transmat_ become self-loops.
    """
    def fit(m):
        if m.covariance_type == "diag":
            return baum_welch(m, windows, m.n_iter, m.tol, m.min_covar)
        m.fit(*_flat(windows))
        return m.monitor_.converged

    result, converged = None, False
    for implementation in dict.fromkeys((model.implementation, "log")):
        candidate = copy.deepcopy(model)
        candidate.implementation = implementation
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            try:
                converged = fit(candidate)
                if all(np.isfinite(getattr(candidate, k)).all()
                       for k in _PARAMS if hasattr(candidate, k)):
                    result = candidate
                    break
            except (ValueError, np.linalg.LinAlgError):  # hmmlearn on degenerate data
                pass
    failed = result is None
    if failed:
        result, converged = copy.deepcopy(model), False
        result.implementation = "log"
    result.em_failed_ = failed
    result.fit_converged_ = bool(converged)
    t = result.transmat_
    bad = t.sum(axis=1) <= 0
    if bad.any():
        t[bad] = np.eye(len(t))[bad]
    result.transmat_ = t / t.sum(axis=1, keepdims=True)
    floor_covariances(result, result.min_covar)
    return result


def floor_covariances(model, floor: float) -> None:
    """Floor a fitted hmmlearn model's covariances at ``floor``, in place: diagonal variances
    below it are raised to it; full matrices get ``floor`` added where their smallest
    eigenvalue is below it. (hmmlearn applies ``min_covar`` only when it initialises the
    covariances, never after EM; with ``init_params=""`` nothing floors them.)"""
    attr = "_covars_" if hasattr(model, "_covars_") else "covars_"   # GaussianHMM / GMMHMM
    cov = np.array(getattr(model, attr), dtype=float)
    if model.covariance_type == "diag":
        cov = np.maximum(cov, floor)
    elif model.covariance_type == "full":
        low = np.linalg.eigvalsh(cov)[..., 0] < floor
        cov[low] += floor * np.eye(cov.shape[-1])
    setattr(model, attr, cov)
