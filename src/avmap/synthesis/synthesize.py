"""The synthesis methods' per-utterance orchestration, offline and blockwise.

Every method (a record of :mod:`avmap.synthesis.methods`) starts from the audio of one
utterance (T, Da), standardised: the subsets and audio state paths of its windows
(:mod:`avmap.synthesis.subsets`), the inverted windows (:mod:`avmap.synthesis.inversion`),
then frames (:mod:`avmap.synthesis.assembly`). Outputs are standardised visual frames (T,
Dv); :meth:`avmap.frontend.windows.FrameSet.prediction_table` turns them into FAPU.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from joblib import delayed

from avmap import parallel, settings
from avmap.frontend import windows
from avmap.model.bank import ModelBank
from avmap.synthesis import assembly, methods, subsets, trajectory
from avmap.synthesis.inversion import coupling_means, invert, mix


@dataclass
class SynthesisConfig:
    """The ``synthesis`` section of config.yaml.

    Only the ratio k1 : k2 matters to the EM (k1 = 8, k2 = 2 inverts like 0.8, 0.2).
    """

    k1: float = 0.8
    k2: float = 0.2
    tol: float = 0.01
    max_iter: int = 5
    methods: str = "core"
    assembly: str = "auto"
    max_delay_ms: float | None = None
    stream_max_delay_ms: float | None = 172.5
    n_best: int = 3
    subset_scale: float = 0.02
    hybrid_calibration: int = 32
    hybrid_folds: int = 5
    hybrid_expert: str = "mlp"

    @classmethod
    def from_dict(cls, d: dict | None) -> "SynthesisConfig":
        cfg = settings.from_mapping(cls, d, "synthesis")
        errors = settings.em_weight_errors(cfg.k1, cfg.k2, "synthesis.")
        if errors:
            raise ValueError(errors[0])
        if cfg.max_iter < 1 or not cfg.tol > 0:
            raise ValueError(f"synthesis.max_iter {cfg.max_iter} must be >= 1 and tol "
                             f"{cfg.tol} > 0")
        methods.selected(cfg.methods)                 # a clear error for an unknown set
        names = candidates(cfg.methods)
        if cfg.assembly != "auto" and cfg.assembly not in names:
            raise ValueError(f"synthesis.assembly {cfg.assembly!r} is not auto or one of the "
                             f"{cfg.methods} set's FHMM methods: {', '.join(names)}")
        if cfg.hybrid_expert not in ("mlp", "ridge"):
            raise ValueError(f"synthesis.hybrid_expert {cfg.hybrid_expert!r} is not mlp or "
                             "ridge")
        if cfg.n_best < 1 or not cfg.subset_scale >= 0:
            raise ValueError(f"synthesis.n_best {cfg.n_best} must be >= 1 and subset_scale "
                             f"{cfg.subset_scale} >= 0")
        return cfg


def candidates(which: str = "core") -> tuple[str, ...]:
    """The methods of a set that ``synthesis.assembly: auto`` picks the default among."""
    return methods.names(m for m in methods.selected(which) if m.candidate)


def _predicted(method: methods.Method, hybrid=None) -> np.ndarray | None:
    """The precisions (2, Dv) of the windows' own deltas in ``method``'s trajectory: the
    hybrid's for the hybrid and expert sources, else None (deltas of mean 0)."""
    if method.source == "hybrid":
        return hybrid.delta_precision
    if method.source == "expert":
        return hybrid.expert_delta_precision
    return None


#: The windows on either side of frame t (their centres' distance, a function of the half
#: window h) that an assembly reads for frame t (the offline trajectory: for frame t's
#: Gaussians, its system solved over the utterance once they are all in). Frames are assembled
#: as soon as these windows are in and the windows no frame still needs are let go: the
#: memory of a block of windows, not of the utterance.
REACH = {"middle": lambda h: 0, "causal": lambda h: h, "overlap-add": lambda h: h,
         "trajectory-lag": lambda h: trajectory.HISTORY + 2 * h, "trajectory": lambda h: h}


def _output(method: methods.Method, win: np.ndarray, prec: np.ndarray, dynamics,
            half: int, hybrid=None) -> np.ndarray:
    """Frames (T, Dv) of ``method`` from its windows (T, W, Dv) and their precisions: its
    assembly (:func:`avmap.synthesis.assembly.assemble`) or MLPG trajectory, offline or with
    a fixed lag; the hybrid and expert trajectories weigh the windows' own deltas by the hybrid's
    delta precisions (:func:`avmap.synthesis.trajectory.offline`)."""
    predicted = _predicted(method, hybrid)
    if method.assembly == "trajectory":
        return trajectory.offline(win, prec, dynamics, predicted)
    if method.assembly == "trajectory-lag":
        return trajectory.fixed_lag(win, prec, dynamics, half, predicted=predicted)
    return assembly.assemble(win, method.assembly)


def candidate_windows(bank: ModelBank, emis: np.ndarray, cfg: SynthesisConfig, length: int,
                      n_best: int):
    """Each window's ``n_best`` best subsets and their inversions.

    emis: frame emissions (T, S, Ka) of the windows (N = T - length + 1). Returns (chosen
    (N, n), paths (N, n, W), windows (N, n, W, Dv), precisions (N, n, W, Dv), weights
    (N, n) from :func:`avmap.synthesis.subsets.posteriors`); rank 0 is the per-window best subset.
    """
    top, scores, _ = subsets.top_subsets(bank, emis, length, n_best)
    n, r = top.shape
    paths = subsets.state_paths(bank, emis, top, length)                   # (N, n, W)
    res = invert(bank, top.reshape(-1), paths.reshape(n * r, length), cfg.k1, cfg.k2,
                 cfg.tol, cfg.max_iter)
    shape = (n, r) + res.windows.shape[1:]
    return (top, paths, res.windows.reshape(shape),
            res.precisions.reshape(shape), subsets.posteriors(scores, cfg.subset_scale))


def _missing(method: methods.Method, dynamics, hybrid) -> str | None:
    """What ``method`` needs and was not given, or None."""
    if method.trajectory and dynamics is None:
        return "the visual dynamics of the training data"
    if method.needs_regression and hybrid is None:
        return "the hybrid's window regression (models/hybrid.npz)"
    return None


def window_sources(bank: ModelBank, frames: np.ndarray, cfg: SynthesisConfig, length: int,
                   sources, hybrid=None, log_transitions: np.ndarray | None = None,
                   emis: np.ndarray | None = None) -> dict:
    """The windows of each of ``sources`` (keys of :data:`avmap.synthesis.methods.SOURCES` that the
    synthesize rule computes) for the N windows sliding over ``frames`` (N + W - 1, Da)
    standardised audio: {source: (windows (N, W, Dv), precisions (N, W, Dv))}.

    The candidate subsets are searched and inverted once for every FHMM source; ``hybrid``
    (:class:`avmap.synthesis.hybrid.Hybrid`) serves the hybrid and expert sources,
    ``log_transitions`` (S, S) the smoothed one. ``emis``: the frames' emissions (N + W - 1, S, Ka) where the
    caller has them (:func:`avmap.synthesis.subsets.frame_emissions`; the FHMM sources need only
    these, ``frames`` may then be None for them).
    """
    sources = set(sources)
    out = {}
    prior = hybrid.regression.prior(frames) if sources & {"expert", "hybrid"} else None
    if "expert" in sources:
        out["expert"] = prior, hybrid.regression.precisions(len(prior))
    if not sources - {"expert"}:
        return out
    if emis is None:
        emis = subsets.frame_emissions(bank, frames)
    if sources & {"hard", "soft", "hybrid"}:
        n_best = cfg.n_best if sources & {"soft", "hybrid"} else 1
        top, paths, win, prec, weights = candidate_windows(bank, emis, cfg, length, n_best)
        chosen, paths = top[:, 0], paths[:, 0]
        out["hard"] = win[:, 0], prec[:, 0]
        out["soft"] = mix(win, prec, weights) if n_best > 1 else out["hard"]
        if "hybrid" in sources:
            out["hybrid"] = hybrid.fuse(*out["soft"], prior)
    elif sources & {"coupling", "coupling-means"}:
        chosen, paths = subsets.subset_paths(bank, emis, length)
    if "coupling" in sources:
        res = invert(bank, chosen, paths, 1.0, 0.0, cfg.tol, cfg.max_iter)
        out["coupling"] = res.windows, res.precisions
    if "coupling-means" in sources:
        means = coupling_means(bank, chosen, paths)
        out["coupling-means"] = means, np.ones_like(means)
    if "smoothed" in sources:
        smooth = subsets.smoothed_subsets(subsets.window_scores(bank, emis, length),
                                          log_transitions)
        res = invert(bank, smooth, subsets.state_paths(bank, emis, smooth, length), cfg.k1,
                     cfg.k2, cfg.tol, cfg.max_iter)
        out["smoothed"] = res.windows, res.precisions
    return out


def synthesize_all(bank: ModelBank, audio: np.ndarray, cfg: SynthesisConfig,
                   length: int = 13, log_transitions: np.ndarray | None = None,
                   dynamics: np.ndarray | None = None, hybrid=None,
                   which=None) -> dict[str, np.ndarray]:
    """The standardised visual frames of several methods for one utterance.

    Parameters
    ----------
    bank : the subsets' Fused HMMs.
    audio : (T, Da) standardised audio features.
    cfg : EM weights and stopping rule; ``cfg.methods`` the set computed by default.
    length : window length W (odd).
    log_transitions : (S, S) subset transitions
        (:func:`avmap.synthesis.subsets.subset_transitions`);
        ``fhmmi-smoothed`` is computed only when given.
    dynamics : (2, Dv) precisions of the visual deltas
        (:func:`avmap.synthesis.trajectory.dynamics`);
        the trajectory methods are computed only when given.
    hybrid : the window regression and calibration (:class:`avmap.synthesis.hybrid.Hybrid`); the
        hybrid and expert methods are computed only when given.
    which : the method names to compute (default: the synthesize rule's methods of
        ``cfg.methods``).

    Returns
    -------
    {method: (T, Dv) standardised visual frames}
    """
    chosen = [methods.get(m) for m in which] if which is not None else \
        [m for m in methods.selected(cfg.methods) if m.source not in methods.BASELINE_SOURCES]
    chosen = [m for m in chosen if _missing(m, dynamics, hybrid) is None
              and (m.source != "smoothed" or log_transitions is not None)]
    h = length // 2
    src = window_sources(bank, windows.pad_edges(audio, h), cfg, length,
                         {m.source for m in chosen}, hybrid, log_transitions)
    return {m.name: _output(m, *src[m.source], dynamics, h, hybrid) for m in chosen}


#: Frames synthesised at a time by default (bounds memory on long inputs).
BLOCK = 2000

#: Frames of context either side of each stretch of the offline trajectory solved on its
#: own on a long input. MLPG's band system couples frames by a factor that falls
#: exponentially with their distance (measured on the default demo run's trajectory:
#: 3e-5 at 100 frames, 2e-9 at 200, 6e-14 at 400, the rounding of float64 beyond), so each
#: stretch equals the whole utterance's solve to rounding.
MARGIN = 1000


def synthesize_method(bank: ModelBank, audio: np.ndarray, cfg: SynthesisConfig, method: str,
                      length: int = 13, block: int = BLOCK, progress=None,
                      dynamics: np.ndarray | None = None, jobs: int = 1,
                      hybrid=None) -> np.ndarray:
    """One method's standardised visual frames (T, Dv) for audio (T, Da) of any length:
    :func:`synthesize_blocks` of it, gathered; equal to ``synthesize_all(...)[method]`` (the
    offline trajectory to rounding beyond ``block`` + :data:`MARGIN` frames)."""
    out = list(synthesize_blocks(bank, [audio], len(audio), cfg, method, length, block,
                                 progress, dynamics, jobs, hybrid))
    return np.concatenate(out) if out else np.empty((0, bank.v_means.shape[-1]))


def synthesize_blocks(bank: ModelBank, blocks, total: int, cfg: SynthesisConfig, method: str,
                      length: int = 13, block: int = BLOCK, progress=None,
                      dynamics: np.ndarray | None = None, jobs: int = 1, hybrid=None):
    """One method's standardised visual frames for a stream of audio, block by block.

    Parameters
    ----------
    bank, cfg, length, dynamics, hybrid : as for :func:`synthesize_all` (``dynamics`` needed
        by the trajectory methods, ``hybrid`` by the hybrid and expert ones).
    blocks : consecutive arrays (n, Da) of standardised audio features, ``total`` frames in
        all (e.g. :class:`avmap.frontend.features.FileFeatures`, standardised), drawn as the
        synthesis needs them.
    method : the name of a method whose record is ``blockwise``.
    block : window centres per block (bounds the inversion's memory on long inputs).
    progress : called as ``progress(done, total)`` after each block.
    jobs : threads (joblib) inverting blocks at once; blocks shrink to give each at least
        4 (the output does not depend on the block size).

    Yields
    ------
    consecutive (n, Dv) standardised visual frames, as soon as every window they read is in
    (the offline trajectory: each stretch once :data:`MARGIN` frames beyond it are), the
    windows no later frame reads let go: the memory of a few blocks on an input of any
    length.
    """
    rec = methods.get(method)
    if not rec.blockwise:
        raise ValueError(f"method {method!r} cannot run block by block; one of "
                         f"{', '.join(m.name for m in methods.REGISTRY.values() if m.blockwise)}")
    missing = _missing(rec, dynamics, hybrid)
    if missing:
        raise ValueError(f"{method} needs {missing}")
    t, h = total, length // 2
    if jobs > 1:
        block = max(1, min(block, -(-t // (4 * jobs))))
    spans = [(a, min(t, a + block)) for a in range(0, t, block)]
    tasks = (delayed(window_sources)(bank, frames, cfg, length, (rec.source,), hybrid)
             for _, _, frames in windows.padded_spans(blocks, t, block, h))
    done = parallel.ordered(tasks, jobs, threads=True)
    reach = REACH[rec.assembly](h)
    whole = rec.assembly == "trajectory"       # solved a stretch at a time, MARGIN around it
    predicted = _predicted(rec, hybrid)
    lo, win, prec, ready = 0, None, None, 0    # the windows lo.. held; frames ..ready done
    gauss, g_lo, sent = None, 0, 0             # trajectory: frames g_lo..ready; ..sent out
    for (a, b), src in zip(spans, done):
        w, p = src[rec.source]
        win = w if win is None else np.concatenate([win, w])
        prec = p if prec is None else np.concatenate([prec, p])
        upto = t if b == t else b - reach      # frames whose windows have all arrived
        if upto > ready:
            if whole:
                part = trajectory.frame_gaussians(win, prec, ready - lo, upto - lo)
                gauss = part if gauss is None else tuple(
                    np.concatenate(x) for x in zip(gauss, part))
            else:
                yield _output(rec, win, prec, dynamics, h, hybrid)[ready - lo:upto - lo]
            ready = upto
            keep = max(0, ready - reach) - lo  # windows no later frame reads are let go
            win, prec, lo = win[keep:], prec[keep:], lo + keep
        stop = t if ready == t else ready - MARGIN
        if whole and (stop - sent >= block or ready == t and stop > sent):
            first = max(0, sent - MARGIN)
            path = trajectory.from_gaussians(tuple(x[first - g_lo:] for x in gauss),
                                             dynamics, predicted)
            yield path[sent - first:stop - first]
            sent = stop
            cut = max(0, sent - MARGIN) - g_lo
            gauss, g_lo = tuple(x[cut:] for x in gauss), g_lo + cut
        if progress is not None:
            progress(b, t)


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
