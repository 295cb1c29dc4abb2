"""The model bank: every subset's Fused HMM as stacked arrays, for bulk scoring and inversion
(:mod:`avmap.synthesis`)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avmap.model.fhmm import flat_segments, FusedHMM
from avmap.model.hmm import gauss_terms, window_scores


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
    def from_models(cls, models: dict[int, FusedHMM]) -> "ModelBank":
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
        self._path_bounds, self._start_windows = {}, {}
        self.c_prec, self.c_const = gauss_terms(self.c_vars)
        self.v_prec, self.v_const = gauss_terms(self.v_vars)
        self.c_pm, self.v_pm = self.c_prec * self.c_means, self.v_prec * self.v_means
        self.v_start, self.v_trans = np.exp(self.v_logstart), np.exp(self.v_logtrans)
        # audio emissions as one product [x^2, x, 1] @ a_terms: (Da * 2 + 1, S * Ka)
        prec, const = gauss_terms(self.a_vars.reshape(-1, self.a_vars.shape[-1]))
        mu = self.a_means.reshape(prec.shape)
        self.a_terms = np.vstack([-0.5 * prec.T, (mu * prec).T,
                                   (const - 0.5 * (mu ** 2 * prec).sum(1))[None]])

    def path_bound(self, length: int) -> np.ndarray:
        """Best log-probability (S,) of any audio state path of ``length`` frames."""
        if length not in self._path_bounds:
            zeros = np.zeros((length,) + self.a_logstart.shape)
            self._path_bounds[length] = window_scores(zeros, self.a_logstart,
                                                              self.a_logtrans, length)[0]
        return self._path_bounds[length]

    def start_windows(self, length: int) -> np.ndarray:
        """Every subset's EM start (S, W, Dv): each visual state's mean (mixture mean) laid
        along a window of ``length`` frames (flat segmentation)."""
        if length not in self._start_windows:
            state_means = np.einsum("nkm,nkmd->nkd", np.exp(self.v_logweights),
                                    self.v_means)                          # (S, Kv, Dv)
            kv = self.v_means.shape[1]
            self._start_windows[length] = state_means[:, flat_segments(1, length, kv)]
        return self._start_windows[length]
