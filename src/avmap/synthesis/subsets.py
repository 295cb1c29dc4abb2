"""Which subset explains each audio window, and its audio state path (paper section 3.3 b).

For every 10 ms frame t the W-frame audio window around t is scored by Viterbi against the
audio component HMM of every subset; the best subset is kept with its audio state path U^a,
which the inversion (:mod:`avmap.synthesis.inversion`) then follows. Emissions of all frames under all
states of all subsets are one matrix product; the recursions are compiled
(:mod:`avmap.model.hmm`).

Arrays: emis (T, S, Ka) frame log-likelihoods; N = T - W + 1 windows slide over them.
"""
from __future__ import annotations

import numpy as np

from avmap.model import hmm
from avmap.model.bank import ModelBank


def frame_emissions(bank: ModelBank, audio: np.ndarray) -> np.ndarray:
    """Log-likelihood of frames (T, Da) under every audio state of every subset: (T, S, Ka)."""
    x = np.hstack([audio ** 2, audio, np.ones((len(audio), 1))])
    return (x @ bank.a_terms).reshape((len(audio),) + bank.a_means.shape[:2])


def window_scores(bank: ModelBank, emis: np.ndarray, length: int = 13) -> np.ndarray:
    """Viterbi scores (N, S) of the windows sliding over ``emis`` under every subset."""
    return hmm.window_scores(emis, bank.a_logstart, bank.a_logtrans, length)


def best_subsets(bank: ModelBank, emis: np.ndarray, length: int = 13):
    """Best subset index (N,) of each window sliding over ``emis`` (the argmax of
    :func:`window_scores`, found by branch and bound), and the Viterbi runs it took (N,)."""
    chosen, _, runs = top_subsets(bank, emis, length, 1)
    return chosen[:, 0], runs


def top_subsets(bank: ModelBank, emis: np.ndarray, length: int = 13, n_best: int = 3):
    """The ``n_best`` best subsets (N, n_best) of each window sliding over ``emis``, best
    first, their Viterbi scores (N, n_best) and the Viterbi runs it took (N,)."""
    return hmm.best_windows(emis, bank.a_logstart, bank.a_logtrans, length,
                                bank.path_bound(length), int(n_best))


def posteriors(scores: np.ndarray, scale: float) -> np.ndarray:
    """Weights (N, n) of each window's candidate subsets from their Viterbi scores (N, n):
    softmax of ``scale`` x score. The scores treat the 13 x 39 feature values of a window as
    independent, which they are not (deltas, overlapping frames), so they are far too sure:
    ``scale`` < 1 tempers them (0: equal weights), as ASR tempers acoustic scores."""
    w = np.exp(scale * (scores - scores[:, :1]))
    return w / w.sum(axis=1, keepdims=True)


def state_paths(bank: ModelBank, emis: np.ndarray, chosen: np.ndarray,
                length: int = 13) -> np.ndarray:
    """Audio state paths U^a (N, W) of the windows sliding over ``emis`` under ``chosen``
    (N,), or (N, R, W) under each of R subsets per window, ``chosen`` (N, R)."""
    paths = hmm.window_paths(emis, np.ascontiguousarray(chosen).reshape(len(chosen), -1),
                                 bank.a_logstart, bank.a_logtrans, length)
    return paths.reshape(chosen.shape + (length,))


def subset_paths(bank: ModelBank, emis: np.ndarray, length: int = 13):
    """The best subset (N,) of each window sliding over ``emis`` and its audio state path
    (N, W): what the inversion of each window needs."""
    chosen = best_subsets(bank, emis, length)[0]
    return chosen, state_paths(bank, emis, chosen, length)


def smoothed_subsets(scores: np.ndarray, log_transitions: np.ndarray) -> np.ndarray:
    """Subset index (T,) of each frame by a Viterbi over the subset sequence of the whole
    utterance: window scores (T, S) as emissions, ``log_transitions`` (S, S) between the
    subsets of consecutive windows (an offline choice: it waits for the utterance end)."""
    return hmm.sequence_viterbi(np.ascontiguousarray(scores, dtype=float),
                                    np.ascontiguousarray(log_transitions, dtype=float))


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
