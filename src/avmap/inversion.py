"""Synthesis of visual frames from audio by Fused HMM inversion.

For every 10 ms frame t: the W-frame audio window around t is scored (Viterbi) against the
audio HMM of every subset, in bulk; the best subset's audio state path U^a is kept, and that
subset's Fused HMM is inverted by EM (paper eqs. 1, 2, 5), maximising

    L(O^v) = k1 log P(O^v | U^a) + k2 log P(O^v | visual HMM),

where log P(O^v | U^a) = sum_t log b^av_{u_t}(o_t) (coupling GMMs along the path). Frames are
then assembled from the inverted windows (see :data:`ASSEMBLY`). Diagonal covariances.

Arrays: audio (T, Da) standardised frames of one utterance; windows (N, W, D); S subsets.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from avmap import fhmm, kernels, settings, windows

#: Frame assembly from the inverted windows: "middle" = the middle frame of the window
#: centred on t (the paper); "overlap_add" = the mean of every window covering t;
#: "causal_average" = the mean of the windows covering t that are complete at t + h.
ASSEMBLY = ("middle", "overlap_add", "causal_average")


def _stack(arrays: list[np.ndarray], fill: float) -> np.ndarray:
    """Stack arrays that may differ in size along axis 1 (padding with ``fill``)."""
    if len({a.shape for a in arrays}) == 1:
        return np.stack(arrays)
    k = max(a.shape[1] for a in arrays)
    out = []
    for a in arrays:
        pad = [(0, 0)] * a.ndim
        pad[1] = (0, k - a.shape[1])
        out.append(np.pad(a, pad, constant_values=fill))
    return np.stack(out)


@dataclass
class ModelBank:
    """The Fused HMMs of all subsets as stacked arrays, for bulk scoring and inversion.

    Shapes: a_* (S, Ka[, Ka or Da]); v_* (S, Kv[, Kv or Mv[, Dv]]); c_* (S, Ka, Kc[, Dv]).
    Probabilities are stored as logs (zeros as -inf).
    """

    subsets: np.ndarray
    a_logstart: np.ndarray
    a_logtrans: np.ndarray
    a_means: np.ndarray
    a_vars: np.ndarray
    v_logstart: np.ndarray
    v_logtrans: np.ndarray
    v_logweights: np.ndarray
    v_means: np.ndarray
    v_vars: np.ndarray
    c_logweights: np.ndarray
    c_means: np.ndarray
    c_vars: np.ndarray

    @classmethod
    def from_models(cls, models: dict[int, fhmm.FusedHMM]) -> "ModelBank":
        """Stack fitted FusedHMMs {subset id: model} of equal state counts."""
        if not models:
            raise ValueError("no trained subset to synthesise with")
        ids = np.array(sorted(models))
        if any(models[i].covariance_type != "diag" for i in ids):
            raise ValueError("inversion supports fhmm.covariance_type = diag only")
        arrs = [models[i].to_arrays() for i in ids]
        get = lambda key, fill=0.0: _stack([a[key] for a in arrs], fill)
        with np.errstate(divide="ignore"):
            return cls(ids, np.log(get("a_start")), np.log(get("a_trans")), get("a_means"),
                       get("a_vars", 1.0), np.log(get("v_start")), np.log(get("v_trans")),
                       np.log(get("v_weights")), get("v_means"), get("v_vars", 1.0),
                       np.log(get("c_weights")), get("c_means"), get("c_vars", 1.0))

    def __len__(self) -> int:
        return len(self.subsets)

    def __post_init__(self):
        self._path_bounds = {}
        self.c_prec, self.c_const = kernels.gauss_terms(self.c_vars)
        self.v_prec, self.v_const = kernels.gauss_terms(self.v_vars)
        self.c_pm, self.v_pm = self.c_prec * self.c_means, self.v_prec * self.v_means
        self.v_start, self.v_trans = np.exp(self.v_logstart), np.exp(self.v_logtrans)
        # audio emissions as one product [x^2, x, 1] @ _a_terms: (Da * 2 + 1, S * Ka)
        prec, const = kernels.gauss_terms(self.a_vars.reshape(-1, self.a_vars.shape[-1]))
        mu = self.a_means.reshape(prec.shape)
        self._a_terms = np.vstack([-0.5 * prec.T, (mu * prec).T,
                                   (const - 0.5 * (mu ** 2 * prec).sum(1))[None]])

    def path_bound(self, length: int) -> np.ndarray:
        """Best log-probability (S,) of any audio state path of ``length`` frames."""
        if length not in self._path_bounds:
            zeros = np.zeros((length,) + self.a_logstart.shape)
            self._path_bounds[length] = kernels.window_scores(zeros, self.a_logstart,
                                                              self.a_logtrans, length)[0]
        return self._path_bounds[length]


def pad_edges(x: np.ndarray, half: int) -> np.ndarray:
    """Repeat the first and last frame ``half`` times, so every frame has a whole window."""
    return np.concatenate([np.repeat(x[:1], half, 0), x, np.repeat(x[-1:], half, 0)])


def score_windows(bank: ModelBank, audio: np.ndarray, length: int = 13):
    """Viterbi log-likelihood of every frame's audio window under every subset's audio HMM.

    audio: (T, Da). Returns scores (T, S): emissions of all frames under all states of all
    subsets at once (one matrix product), then the compiled window recursions.
    """
    return scores_from_emissions(bank, frame_emissions(bank, pad_edges(audio, length // 2)),
                                 length)


def frame_emissions(bank: ModelBank, audio: np.ndarray) -> np.ndarray:
    """Log-likelihood of frames (T, Da) under every audio state of every subset: (T, S, Ka)."""
    x = np.hstack([audio ** 2, audio, np.ones((len(audio), 1))])
    return (x @ bank._a_terms).reshape((len(audio),) + bank.a_means.shape[:2])


def scores_from_emissions(bank: ModelBank, emis: np.ndarray, length: int = 13) -> np.ndarray:
    """Viterbi scores (N, S) of the N = len(emis) - length + 1 windows sliding over ``emis``."""
    return kernels.window_scores(emis, bank.a_logstart, bank.a_logtrans, length)


def best_from_emissions(bank: ModelBank, emis: np.ndarray, length: int = 13):
    """Best subset index (N,) of each window sliding over ``emis`` (the argmax of
    :func:`scores_from_emissions`, by branch and bound), and the Viterbi runs it took (N,)."""
    return kernels.best_windows(emis, bank.a_logstart, bank.a_logtrans, length,
                                bank.path_bound(length))


def paths_from_emissions(bank: ModelBank, emis: np.ndarray, chosen: np.ndarray,
                         length: int = 13) -> np.ndarray:
    """Audio state paths (N, W) of the windows sliding over ``emis`` under ``chosen`` (N,)."""
    return kernels.window_paths(emis, chosen, bank.a_logstart, bank.a_logtrans, length)


def subset_paths(bank: ModelBank, emis: np.ndarray, length: int = 13):
    """The best subset (N,) of each window sliding over ``emis`` and its audio state path
    (N, W): what the inversion of each window needs."""
    chosen = best_from_emissions(bank, emis, length)[0]
    return chosen, paths_from_emissions(bank, emis, chosen, length)


def viterbi_paths(bank: ModelBank, audio: np.ndarray, chosen: np.ndarray,
                  length: int = 13) -> np.ndarray:
    """Audio state path (T, W) of each frame's window under its chosen subset index (T,)."""
    emis = frame_emissions(bank, pad_edges(audio, length // 2))
    return paths_from_emissions(bank, emis, chosen, length)


def choose_subsets(scores: np.ndarray, log_transitions: np.ndarray | None = None) -> np.ndarray:
    """Index (T,) of the chosen subset of each frame.

    Without transitions: the best-scoring subset per frame (the paper). With
    ``log_transitions`` (S, S): a Viterbi over the subset sequence of the whole utterance,
    with the window scores as emissions (an offline choice: it waits for the utterance end).
    """
    if log_transitions is None:
        return scores.argmax(axis=1)
    t, s = scores.shape
    delta = scores[0].copy()
    back = np.zeros((t, s), np.int64)
    for i in range(1, t):
        cand = delta[:, None] + log_transitions
        back[i] = cand.argmax(axis=0)
        delta = cand.max(axis=0) + scores[i]
    out = np.zeros(t, np.int64)
    out[-1] = delta.argmax()
    for i in range(t - 1, 0, -1):
        out[i - 1] = back[i, out[i]]
    return out


def subset_transitions(assignments, subsets: np.ndarray) -> np.ndarray:
    """Log transition matrix (S, S) between the subsets of consecutive training windows.

    assignments: table with utterance, frame (window centre) and subset (the clustering's
    output); windows one frame apart in one utterance are consecutive. Add-one smoothing
    keeps every transition possible.
    """
    pos = {int(s): i for i, s in enumerate(subsets)}
    counts = np.ones((len(subsets), len(subsets)))
    for _, grp in assignments.sort_values(["utterance", "frame"]).groupby("utterance"):
        idx = np.array([pos.get(int(s), -1) for s in grp["subset"]])
        step = np.diff(grp["frame"].to_numpy()) == 1
        a, b = idx[:-1], idx[1:]
        ok = step & (a >= 0) & (b >= 0)
        np.add.at(counts, (a[ok], b[ok]), 1.0)
    return np.log(counts / counts.sum(axis=1, keepdims=True))


@dataclass
class Inversion:
    """Inverted windows (N, W, Dv), objective L per EM iteration (iters + 1, N), iterations."""

    windows: np.ndarray
    objective: np.ndarray
    iterations: np.ndarray


def initial_windows(bank: ModelBank, chosen: np.ndarray, length: int = 13) -> np.ndarray:
    """Start of the EM: each visual state's mean laid along the window (flat segmentation)."""
    kv = bank.v_means.shape[1]
    state_means = np.einsum("nkm,nkmd->nkd", np.exp(bank.v_logweights[chosen]),
                            bank.v_means[chosen])                          # (N, Kv, Dv)
    return state_means[:, fhmm.flat_segments(1, length, kv)]               # (N, W, Dv)


def invert(bank: ModelBank, chosen: np.ndarray, paths: np.ndarray, k1: float = 0.8,
           k2: float = 0.2, tol: float = 1e-3, max_iter: int = 20) -> Inversion:
    """Invert the chosen subsets' Fused HMMs for windows with audio state ``paths`` (N, W).

    EM: E-step h_tk (coupling responsibilities, eqs. 1, 3) and H_til (visual state x mixture
    posteriors, eqs. 2, 4); M-step the precision-weighted mean of eq. 5. A window stops when
    no coordinate moves more than ``tol`` (standardised units) or after ``max_iter``.
    The result depends on the window only through (subset, path), so each distinct pair is
    inverted once.
    """
    if len(chosen) == 0:
        return Inversion(np.empty((0,) + paths.shape[1:] + bank.v_means.shape[-1:]),
                         np.empty((1, 0)), np.zeros(0, np.int64))
    key = np.column_stack([chosen, paths])
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    c, pth = chosen[first], np.ascontiguousarray(paths[first])
    o = initial_windows(bank, c, paths.shape[1])
    objective, iterations = kernels.invert_windows(
        o, c, pth, bank.c_logweights, bank.c_means, bank.c_prec, bank.c_pm, bank.c_const,
        bank.v_start, bank.v_logstart, bank.v_trans, bank.v_logtrans, bank.v_logweights,
        bank.v_means, bank.v_prec, bank.v_pm, bank.v_const, float(k1), float(k2), float(tol),
        int(max_iter))
    rows = iterations.max() + 1
    return Inversion(o[inverse], objective[:rows, inverse], iterations[inverse])


def coupling_means(bank: ModelBank, chosen: np.ndarray, paths: np.ndarray) -> np.ndarray:
    """The no-inversion baseline: each frame's coupling mixture mean along the path (N, W, Dv)."""
    w = np.exp(bank.c_logweights[chosen[:, None], paths])                 # (N, W, Kc)
    return np.einsum("nwk,nwkd->nwd", w, bank.c_means[chosen[:, None], paths])


def assemble(win: np.ndarray, method: str) -> np.ndarray:
    """Frames (T, Dv) from the windows (T, W, Dv) centred on every frame t = 0..T-1."""
    if method not in ASSEMBLY:
        raise ValueError(f"unknown assembly {method!r}; one of {sorted(ASSEMBLY)}")
    t, w, _ = win.shape
    h = w // 2
    if method == "middle":
        return win[:, h]
    lo = -h
    hi = 0 if method == "causal_average" else h
    total = np.zeros((t, win.shape[2]))
    count = np.zeros((t, 1))
    for j in range(lo, hi + 1):          # window centred on c = t + j holds frame t at h - j
        c = np.arange(t) + j
        ok = (c >= 0) & (c < t)
        total[ok] += win[c[ok], h - j]
        count[ok] += 1
    return total / count


@dataclass
class SynthesisConfig:
    """The ``synthesis`` section of config.yaml."""

    k1: float = 0.8
    k2: float = 0.2
    tol: float = 1e-3
    max_iter: int = 20
    assembly: str = "auto"

    @classmethod
    def from_dict(cls, d: dict | None) -> "SynthesisConfig":
        cfg = settings.from_mapping(cls, d, "synthesis")
        if cfg.assembly != "auto" and cfg.assembly not in CANDIDATES:
            raise ValueError(f"synthesis.assembly {cfg.assembly!r} is not auto or one of "
                             f"{CANDIDATES}")
        return cfg


#: The variants among which ``assembly: auto`` picks the default (best on validation).
CANDIDATES = ("fhmmi-middle", "fhmmi-overlap-add", "fhmmi-causal", "fhmmi-smoothed")

#: The synthesis variants computed for every utterance: name -> (what, look-ahead frames as
#: a function of the half window h; None = waits for the end of the utterance).
VARIANTS = {
    "fhmmi-middle": ("FHMM inversion, middle frame of each window (the paper)", lambda h: h),
    "fhmmi-overlap-add": ("FHMM inversion, mean of all windows covering the frame",
                          lambda h: 2 * h),
    "fhmmi-causal": ("FHMM inversion, mean of the windows complete at the paper's deadline",
                     lambda h: h),
    "fhmmi-smoothed": ("FHMM inversion, middle frame, subsets chosen by a Viterbi over the "
                       "utterance with training transition counts", lambda h: None),
    "fhmmi-k1=1": ("FHMM inversion with k1 = 1, k2 = 0 (coupling only), middle frame",
                   lambda h: h),
    "coupling-means": ("no inversion: the chosen subset's coupling means along the audio "
                       "state path, middle frame", lambda h: h),
}


def synthesize_utterance(bank: ModelBank, audio: np.ndarray, cfg: SynthesisConfig,
                         length: int = 13,
                         log_transitions: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Every variant's standardised visual frames (T, Dv) for one utterance's audio (T, Da).

    ``fhmmi-smoothed`` needs ``log_transitions`` (see :func:`subset_transitions`).
    """
    emis = frame_emissions(bank, pad_edges(audio, length // 2))
    chosen, paths = subset_paths(bank, emis, length)
    inv = invert(bank, chosen, paths, cfg.k1, cfg.k2, cfg.tol, cfg.max_iter).windows
    out = {"fhmmi-middle": assemble(inv, "middle"),
           "fhmmi-overlap-add": assemble(inv, "overlap_add"),
           "fhmmi-causal": assemble(inv, "causal_average"),
           "fhmmi-k1=1": invert(bank, chosen, paths, 1.0, 0.0, cfg.tol,
                                cfg.max_iter).windows[:, length // 2],
           "coupling-means": coupling_means(bank, chosen, paths)[:, length // 2]}
    if log_transitions is not None:
        smooth = choose_subsets(scores_from_emissions(bank, emis, length), log_transitions)
        spaths = paths_from_emissions(bank, emis, smooth, length)
        out["fhmmi-smoothed"] = invert(bank, smooth, spaths, cfg.k1, cfg.k2, cfg.tol,
                                       cfg.max_iter).windows[:, length // 2]
    return out


#: The variants :func:`synthesize_method` computes block by block (all but the smoothed one,
#: whose subset Viterbi runs over the whole utterance with the training transitions).
BLOCKWISE = ("fhmmi-middle", "fhmmi-overlap-add", "fhmmi-causal", "fhmmi-k1=1", "coupling-means")


def synthesize_method(bank: ModelBank, audio: np.ndarray, cfg: SynthesisConfig, method: str,
                      length: int = 13, block: int = 2000, progress=None) -> np.ndarray:
    """One variant's standardised visual frames (T, Dv) for audio (T, Da) of any length.

    Works through blocks of ``block`` window centres, so memory stays bounded on long inputs;
    equal to :func:`synthesize_utterance`. ``progress(done, total)`` is called per block.
    """
    if method not in BLOCKWISE:
        raise ValueError(f"method {method!r} is not one of {BLOCKWISE}")
    k1, k2 = (1.0, 0.0) if method == "fhmmi-k1=1" else (cfg.k1, cfg.k2)
    h, t = length // 2, len(audio)
    win = np.empty((t, length, bank.v_means.shape[-1]))
    for a in range(0, t, block):
        b = min(t, a + block)
        emis = frame_emissions(bank, audio[np.clip(np.arange(a - h, b + h), 0, t - 1)])
        chosen, paths = subset_paths(bank, emis, length)
        win[a:b] = (coupling_means(bank, chosen, paths) if method == "coupling-means" else
                    invert(bank, chosen, paths, k1, k2, cfg.tol, cfg.max_iter).windows)
        if progress is not None:
            progress(b, t)
    assembly = {"fhmmi-overlap-add": "overlap_add", "fhmmi-causal": "causal_average"}
    return assemble(win, assembly.get(method, "middle"))


def synthesize_frames(bank: ModelBank, fs: windows.FrameSet, cfg: SynthesisConfig,
                      length: int = 13, log_transitions: np.ndarray | None = None,
                      progress=None):
    """Every variant for every utterance of ``fs``: a table utterance, frame, method, FAPs.

    ``progress(done, total, utterance)`` is called after each utterance.
    """
    parts = []
    for i, audio in enumerate(fs.audio):
        for method, z in synthesize_utterance(bank, audio, cfg, length, log_transitions).items():
            parts.append(fs.prediction_table(i, method, z))
        if progress is not None:
            progress(i + 1, len(fs.audio), fs.utterances[i])
    return pd.concat(parts, ignore_index=True)


def load_models(models_dir) -> dict[int, fhmm.FusedHMM]:
    """All shards' models in ``models_dir`` (shard*.npz + .json): {subset id: model}."""
    paths = sorted(Path(models_dir).glob("shard*.npz"))
    if not paths:
        raise FileNotFoundError(f"{models_dir}: no model shards (shard*.npz) found")
    models = {}
    for p in paths:
        models.update(fhmm.load(p.with_suffix("")))
    return models


def load_bank(models_dir) -> ModelBank:
    """All shards' models in ``models_dir`` as one bank."""
    return ModelBank.from_models(load_models(models_dir))
