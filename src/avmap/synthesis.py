"""The named synthesis methods and their per-utterance orchestration, offline and blockwise.

Every method starts from the audio of one utterance (T, Da), standardised: the subsets and
audio state paths of its windows (:mod:`avmap.subsets`), the inverted windows
(:mod:`avmap.inversion`), then frames (:mod:`avmap.assembly`). Outputs are standardised
visual frames (T, Dv); :meth:`avmap.windows.FrameSet.prediction_table` turns them into FAPU.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from joblib import delayed

from avmap import assembly, parallel, settings, subsets, trajectory, windows
from avmap.inversion import ModelBank, coupling_means, invert, mix


@dataclass
class SynthesisConfig:
    """The ``synthesis`` section of config.yaml.

    Only the ratio k1 : k2 matters to the EM (k1 = 8, k2 = 2 inverts like 0.8, 0.2).
    """

    k1: float = 0.8
    k2: float = 0.2
    tol: float = 1e-3
    max_iter: int = 20
    assembly: str = "auto"
    max_delay_ms: float | None = None
    n_best: int = 3
    subset_scale: float = 0.02
    hybrid_calibration: int = 32
    hybrid_expert: str = "mlp"

    @classmethod
    def from_dict(cls, d: dict | None) -> "SynthesisConfig":
        cfg = settings.from_mapping(cls, d, "synthesis")
        if cfg.assembly != "auto" and cfg.assembly not in CANDIDATES:
            raise ValueError(f"synthesis.assembly {cfg.assembly!r} is not auto or one of "
                             f"{CANDIDATES}")
        if cfg.hybrid_expert not in ("mlp", "ridge"):
            raise ValueError(f"synthesis.hybrid_expert {cfg.hybrid_expert!r} is not mlp or "
                             "ridge")
        if cfg.n_best < 1 or not cfg.subset_scale >= 0:
            raise ValueError(f"synthesis.n_best {cfg.n_best} must be >= 1 and subset_scale "
                             f"{cfg.subset_scale} >= 0")
        return cfg


#: The variants among which ``assembly: auto`` picks the default (best on validation).
CANDIDATES = ("fhmmi-middle", "fhmmi-overlap-add", "fhmmi-causal", "fhmmi-smoothed",
              "fhmmi-trajectory", "fhmmi-trajectory-lag", "fhmmi-soft-middle",
              "fhmmi-soft-causal", "fhmmi-soft-overlap-add", "fhmmi-soft-trajectory",
              "fhmmi-soft-trajectory-lag", "fhmmi-hybrid-middle", "fhmmi-hybrid-causal",
              "fhmmi-hybrid-overlap-add", "fhmmi-hybrid-trajectory",
              "fhmmi-hybrid-trajectory-lag")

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
    "fhmmi-coupling-only": ("FHMM inversion with k1 = 1, k2 = 0 (the coupling term only), "
                            "middle frame", lambda h: h),
    "coupling-means": ("no inversion: the chosen subset's coupling means along the audio "
                       "state path, middle frame", lambda h: h),
    "fhmmi-trajectory": ("FHMM inversion, the windows' Gaussians combined by precision, "
                         "smooth trajectory by MLPG over the utterance", lambda h: None),
    "fhmmi-trajectory-lag": ("FHMM inversion, MLPG trajectory with a fixed lag within the "
                             "paper's look-ahead (only windows complete by t + h)",
                             lambda h: h),
}
#: Soft subset choice: each window's n_best best subsets inverted and mixed by their tempered
#: posteriors, then the hard variant's assembly (same delays).
VARIANTS.update({f"fhmmi-soft-{m[6:]}": (f"soft subset choice (n_best subsets mixed by "
                                         f"posterior): {VARIANTS[m][0][16:]}".replace(
                                             " (the paper)", ""), VARIANTS[m][1])
                 for m in ("fhmmi-middle", "fhmmi-causal", "fhmmi-overlap-add",
                           "fhmmi-trajectory", "fhmmi-trajectory-lag")})

#: Hybrid: the soft windows fused by precision with a ridge regression's windows of the same
#: audio (:mod:`avmap.hybrid`), then the hard variant's assembly (same delays).
VARIANTS.update({f"fhmmi-hybrid-{m[6:]}": (f"hybrid (soft windows fused with a window "
                                           f"regression's by precision): "
                                           f"{VARIANTS[m][0][16:]}".replace(" (the paper)", ""),
                                           VARIANTS[m][1])
                 for m in ("fhmmi-middle", "fhmmi-causal", "fhmmi-overlap-add",
                           "fhmmi-trajectory", "fhmmi-trajectory-lag")})

#: The hybrid's expert alone (the window regression of ``synthesis.hybrid_expert``, no FHMM),
#: its windows assembled like the hybrid's (same delays): what the FHMM adds is the
#: difference. Its middle frame is the mlp baseline (or, with the ridge expert, the ridge).
VARIANTS.update({f"expert-{m[6:]}": (f"the hybrid's window regression alone (no FHMM): "
                                     f"{VARIANTS[m][0][16:]}", VARIANTS[m][1])
                 for m in ("fhmmi-causal", "fhmmi-overlap-add", "fhmmi-trajectory",
                           "fhmmi-trajectory-lag")})

#: The variants :func:`synthesize_method` computes block by block (all but the smoothed one,
#: whose subset Viterbi runs over the whole utterance with the training transitions).
BLOCKWISE = tuple(m for m in VARIANTS if m != "fhmmi-smoothed")

#: How each method makes frames from its inverted windows: an assembly of
#: :func:`avmap.assembly.assemble` or an MLPG trajectory (offline or with a fixed lag).
OUTPUT_OF = {m: ("overlap_add" if m.endswith("overlap-add") else
                 "causal_average" if m.endswith("causal") else
                 "trajectory-lag" if m.endswith("trajectory-lag") else
                 "trajectory" if m.endswith("trajectory") else "middle") for m in VARIANTS}


def _output(kind: str, win: np.ndarray, prec: np.ndarray | None, dynamics, half: int,
            predicted: np.ndarray | None = None):
    """Frames (T, Dv) from inverted windows (T, W, Dv) and their precisions by ``kind``
    (a value of :data:`OUTPUT_OF`); ``predicted``: the precisions (2, Dv) of the windows'
    own deltas, for the hybrid trajectories (:func:`avmap.trajectory.offline`)."""
    if kind == "trajectory":
        return trajectory.offline(win, prec, dynamics, predicted)
    if kind == "trajectory-lag":
        return trajectory.fixed_lag(win, prec, dynamics, half, predicted=predicted)
    return assembly.assemble(win, kind)


def _predicted(method: str, hybrid):
    """The delta precisions of the windows' own deltas: the hybrid's for an fhmmi-hybrid
    method, its expert's for an expert method, else None."""
    if method.startswith("fhmmi-hybrid"):
        return hybrid.delta_precision
    return hybrid.expert_delta_precision if method.startswith("expert") else None


def candidate_windows(bank: ModelBank, emis: np.ndarray, cfg: SynthesisConfig, length: int,
                      n_best: int, k1: float | None = None, k2: float | None = None):
    """Each window's ``n_best`` best subsets and their inversions.

    emis: frame emissions (T, S, Ka) of the windows (N = T - length + 1). Returns (chosen
    (N, n), paths (N, n, W), windows (N, n, W, Dv), precisions (N, n, W, Dv), weights
    (N, n) from :func:`avmap.subsets.posteriors`); rank 0 is the per-window best subset.
    """
    top, scores, _ = subsets.top_subsets(bank, emis, length, n_best)
    n, r = top.shape
    paths = subsets.state_paths(bank, emis, top, length)                   # (N, n, W)
    res = invert(bank, top.reshape(-1), paths.reshape(n * r, length),
                 cfg.k1 if k1 is None else k1, cfg.k2 if k2 is None else k2, cfg.tol,
                 cfg.max_iter)
    shape = (n, r) + res.windows.shape[1:]
    return (top, paths, res.windows.reshape(shape),
            res.precisions.reshape(shape), subsets.posteriors(scores, cfg.subset_scale))


def _skipped(method: str, dynamics, hybrid) -> bool:
    """Whether ``method`` lacks what it needs: the visual dynamics (trajectory methods) or
    the hybrid's regression (fhmmi-hybrid and expert methods)."""
    return (OUTPUT_OF[method].startswith("trajectory") and dynamics is None) or \
        (method.startswith(("fhmmi-hybrid", "expert")) and hybrid is None)


def synthesize_all(bank: ModelBank, audio: np.ndarray, cfg: SynthesisConfig,
                   length: int = 13, log_transitions: np.ndarray | None = None,
                   dynamics: np.ndarray | None = None, hybrid=None) -> dict[str, np.ndarray]:
    """Every variant's standardised visual frames for one utterance.

    Parameters
    ----------
    bank : the subsets' Fused HMMs.
    audio : (T, Da) standardised audio features.
    cfg : EM weights and stopping rule.
    length : window length W (odd).
    log_transitions : (S, S) subset transitions (:func:`avmap.subsets.subset_transitions`);
        ``fhmmi-smoothed`` is computed only when given.
    dynamics : (2, Dv) precisions of the visual deltas (:func:`avmap.trajectory.dynamics`);
        the ``fhmmi-trajectory`` methods are computed only when given.
    hybrid : the window regression and calibration (:class:`avmap.hybrid.Hybrid`); the
        ``fhmmi-hybrid`` methods are computed only when given.

    Returns
    -------
    {method: (T, Dv) standardised visual frames}
    """
    h = length // 2
    padded = windows.pad_edges(audio, h)
    emis = subsets.frame_emissions(bank, padded)
    top, paths, win, prec, weights = candidate_windows(bank, emis, cfg, length, cfg.n_best)
    chosen, paths, inv, inv_prec = top[:, 0], paths[:, 0], win[:, 0], prec[:, 0]
    soft = {"fhmmi-soft": mix(win, prec, weights)}
    if hybrid is not None:
        soft["expert"] = hybrid.expert_windows(padded)
        soft["fhmmi-hybrid"] = hybrid.fuse(*soft["fhmmi-soft"], soft["expert"][0])
    out = {"fhmmi-coupling-only": invert(bank, chosen, paths, 1.0, 0.0, cfg.tol,
                                         cfg.max_iter).windows[:, h],
           "coupling-means": coupling_means(bank, chosen, paths)[:, h]}
    for method, kind in OUTPUT_OF.items():
        if method in out or method == "fhmmi-smoothed" or _skipped(method, dynamics, hybrid):
            continue
        w, p = next((v for k, v in soft.items() if method.startswith(k)), (inv, inv_prec))
        out[method] = _output(kind, w, p, dynamics, h, _predicted(method, hybrid))
    if log_transitions is not None:
        smooth = subsets.smoothed_subsets(subsets.window_scores(bank, emis, length),
                                          log_transitions)
        spaths = subsets.state_paths(bank, emis, smooth, length)
        out["fhmmi-smoothed"] = invert(bank, smooth, spaths, cfg.k1, cfg.k2, cfg.tol,
                                       cfg.max_iter).windows[:, length // 2]
    return out


def method_windows(bank: ModelBank, emis: np.ndarray, cfg: SynthesisConfig, method: str,
                   length: int, hybrid=None, audio: np.ndarray | None = None):
    """The windows a method assembles, and their precisions, (N, W, Dv) each, from frame
    emissions (T, S, Ka) of N = T - length + 1 windows: the best subset's inversion, the
    posterior mixture of the ``cfg.n_best`` best for the fhmmi-soft methods (fused with
    ``hybrid``'s regression of the standardised ``audio`` frames (T, Da) the emissions come
    from, for the fhmmi-hybrid methods), the coupling means for coupling-means (precisions
    1), the coupling term alone for fhmmi-coupling-only, the regression's alone for the
    expert methods (which need no ``emis``: None will do)."""
    if method.startswith("expert"):
        return hybrid.expert_windows(audio)
    if method == "coupling-means":
        chosen, paths = subsets.subset_paths(bank, emis, length)
        win = coupling_means(bank, chosen, paths)
        return win, np.ones_like(win)
    k1, k2 = (1.0, 0.0) if method == "fhmmi-coupling-only" else (cfg.k1, cfg.k2)
    fused = method.startswith("fhmmi-hybrid")
    n_best = cfg.n_best if fused or method.startswith("fhmmi-soft") else 1
    _, _, w, p, weights = candidate_windows(bank, emis, cfg, length, n_best, k1, k2)
    out = mix(w, p, weights) if n_best > 1 else (w[:, 0], p[:, 0])
    return hybrid.fuse(*out, hybrid.regression.prior(audio)) if fused else out


def _block(bank: ModelBank, audio: np.ndarray, cfg: SynthesisConfig, method: str,
           length: int, a: int, b: int, hybrid=None):
    """:func:`method_windows` of the windows centred on frames a..b-1 of ``audio`` (edges
    repeated)."""
    h = length // 2
    frames = windows.edge_frames(audio, a - h, b + h)
    emis = None if method.startswith("expert") else subsets.frame_emissions(bank, frames)
    return method_windows(bank, emis, cfg, method, length, hybrid, frames)


def synthesize_method(bank: ModelBank, audio: np.ndarray, cfg: SynthesisConfig, method: str,
                      length: int = 13, block: int = 2000, progress=None,
                      dynamics: np.ndarray | None = None, jobs: int = 1,
                      hybrid=None) -> np.ndarray:
    """One variant's standardised visual frames for audio of any length, block by block.

    Parameters
    ----------
    bank, cfg, length, dynamics, hybrid : as for :func:`synthesize_all` (``dynamics`` needed
        by the trajectory methods, ``hybrid`` by the fhmmi-hybrid ones).
    audio : (T, Da) standardised audio features.
    method : one of :data:`BLOCKWISE`.
    block : window centres per block (bounds the inversion's memory on long inputs).
    progress : called as ``progress(done, total)`` after each block.
    jobs : threads (joblib) inverting blocks at once; blocks shrink to give each at least
        4 (the output does not depend on the block size).

    Returns
    -------
    (T, Dv) standardised visual frames, equal to ``synthesize_all(...)[method]``.
    """
    if method not in BLOCKWISE:
        raise ValueError(f"method {method!r} is not one of {BLOCKWISE}")
    kind = OUTPUT_OF[method]
    if _skipped(method, dynamics, hybrid):
        raise ValueError(f"{method} needs the visual dynamics of the training data and, for "
                         f"a hybrid method, the hybrid's window regression")
    t = len(audio)
    if jobs > 1:
        block = max(1, min(block, -(-t // (4 * jobs))))
    spans = [(a, min(t, a + block)) for a in range(0, t, block)]
    tasks = (delayed(_block)(bank, audio, cfg, method, length, a, b, hybrid)
             for a, b in spans)
    done = parallel.ordered(tasks, jobs, threads=True)
    win = np.empty((t, length, bank.v_means.shape[-1]))
    prec = np.empty_like(win)
    for (a, b), (w, p) in zip(spans, done):
        win[a:b], prec[a:b] = w, p
        if progress is not None:
            progress(b, t)
    return _output(kind, win, prec, dynamics, length // 2, _predicted(method, hybrid))


def synthesize_frames(bank: ModelBank, fs: windows.FrameSet, cfg: SynthesisConfig,
                      length: int = 13, log_transitions: np.ndarray | None = None,
                      progress=None, dynamics: np.ndarray | None = None,
                      jobs: int = 1, hybrid=None) -> pd.DataFrame:
    """Every variant for every utterance of ``fs``: a table utterance, frame, method, FAPs
    (FAPU). ``progress(done, total, utterance)`` is called after each utterance; ``jobs``
    threads (joblib) synthesise utterances at once (the same table)."""
    tasks = (delayed(synthesize_all)(bank, audio, cfg, length, log_transitions, dynamics,
                                     hybrid) for audio in fs.audio)
    done = parallel.ordered(tasks, jobs, threads=True)
    parts = []
    for i, result in enumerate(done):
        parts += [fs.prediction_table(i, method, z) for method, z in result.items()]
        if progress is not None:
            progress(i + 1, len(fs.audio), fs.utterances[i])
    return pd.concat(parts, ignore_index=True)
