"""Hybrid synthesis: the FHMM inversion's per-frame Gaussians fused with a window regression's.

Each inverted window gives a Gaussian per frame and FAP: the fhmmi-soft mixture of the
candidate subsets' inversions, mean m and precision p (:func:`avmap.synthesis.inversion.mix`). A
regression from the same audio window (W x Da values) to the whole visual window (W x Dv),
the expert (``synthesis.hybrid_expert``: the window MLP or the window ridge of
:mod:`avmap.synthesis.baselines`), gives a second Gaussian, mean r and precision q: the inverse of its
held-out residual variance (on utterances it did not train on) at that window position and
FAP. They are fused as a product of experts (the generative FHMM and a discriminative map of
the same audio, as hybrid HMM / neural-network speech systems combine the two):

    precision = trust p + q,    mean = (trust p m + q r) / precision.

``trust`` (Dv,) calibrates the EM's precisions, which are too sure: they come from the chosen
subsets' Gaussians and ignore that the subset or audio path may be wrong. It is set so that
the calibrated standardised squared error is 1 on average, trust = 1 / mean(p e^2), e the
soft inversion's error on a sample of training utterances. (Picking trust instead by the
fused windows' error on training utterances the expert held out, i.e. stacking, measured
worse: the FHMM was trained on those utterances, so its in-sample error is too small and the
pick sat at the top of its range for 3 of 10 FAPs; default demo, hybrid-middle test ACC 0.329
-> 0.299.) The fused windows are assembled like the others (middle, causal, overlap-add;
:mod:`avmap.synthesis`); the MLPG trajectories take the windows' own deltas as the dynamic
features' means (the hard and soft trajectories use mean 0), with precisions measured on the
same training utterances.

The pipeline fits both experts in the baselines rule (``models/expert_ridge.npz``,
``models/expert_mlp.npz``) and the calibration in the hybrid rule, once the subsets are
trained (``models/hybrid.npz``, what :meth:`avmap.app.modelset.ModelSet.hybrid` reads).

Arrays: windows (N, W, Dv); audio frames (N + W - 1, Da) for N windows.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from avmap.frontend import windows
from avmap.model import files, network, training
from avmap.synthesis import synthesize, trajectory

FILE = "hybrid.npz"


def _read_npz(path) -> dict:
    """The arrays of an .npz (no pickle); a clear error naming the file if it cannot be read."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise ValueError(f"{path}: not found") from None
    except Exception as exc:       # BadZipFile, EOFError, ValueError (pickled data), ...
        raise ValueError(f"{path}: not a readable .npz file ({type(exc).__name__}: {exc})") \
            from None


@dataclass
class WindowRegression:
    """A map of a flattened audio window (W * Da,) to the whole visual window (W * Dv,):
    linear (the window ridge: one layer) or a ReLU network (the window MLP: two).

    layers: [(weights (n_in, n_out), bias (n_out,))], a ReLU between consecutive layers;
    precision (W, Dv): 1 / its held-out residual variance per window position and FAP;
    alpha: the penalty its held-out error chose.
    """

    layers: list
    precision: np.ndarray
    alpha: float

    @classmethod
    def from_fitted(cls, model, length: int) -> "WindowRegression":
        """From a fitted :class:`avmap.synthesis.baselines.UtteranceRidge` or
        :class:`avmap.synthesis.baselines.WindowMLP` of the visual windows."""
        layers = getattr(model, "layers_", None) or [(model.coef_, model.intercept_)]
        return cls(layers, 1.0 / np.maximum(model.residual_var_.reshape(length, -1), 1e-12),
                   model.alpha_)

    def __post_init__(self):
        # the MLP runs in float32, as WindowMLP.predict does; a ridge in float64
        self._compute = network.in_float32(self.layers) if self.kind == "mlp" else self.layers

    @property
    def window(self) -> int:
        return self.precision.shape[0]

    @property
    def kind(self) -> str:
        """"ridge" or "mlp"."""
        return "ridge" if len(self.layers) == 1 else "mlp"

    def prior(self, audio: np.ndarray) -> np.ndarray:
        """The regression's windows (N, W, Dv) of the N windows sliding over ``audio``
        (N + W - 1, Da) standardised frames."""
        w = self.window
        n = len(audio) - w + 1
        x = windows.stack(audio, np.arange(n) + w // 2, w).reshape(n, -1)
        return network.forward(self._compute, x).reshape((n,) + self.precision.shape)

    def precisions(self, n: int) -> np.ndarray:
        """Its precision for each of ``n`` windows (n, W, Dv): the windows of the expert
        methods (the regression alone)."""
        return np.broadcast_to(self.precision, (n,) + self.precision.shape).copy()

    def arrays(self) -> dict:
        out = {"precision": self.precision, "alpha": np.float64(self.alpha)}
        for i, (weights, bias) in enumerate(self.layers):
            out[f"weights{i}"], out[f"bias{i}"] = weights, bias
        return out

    def save(self, path) -> Path:
        """An .npz (no pickle)."""
        np.savez(path, **self.arrays())
        return Path(path)

    @classmethod
    def from_arrays(cls, path, z: dict, window: int, audio_dims: int,
                    visual_dims: int) -> "WindowRegression":
        """From the arrays of an .npz at ``path``, checked against a model set of ``window``
        frames and these features (a clear error naming the file if they do not fit)."""
        n_layers = sum(k.startswith("weights") for k in z)
        width = window * audio_dims
        shapes = {"precision": (window, visual_dims), "alpha": ()}
        for i in range(n_layers):
            out = z[f"weights{i}"].shape[-1] if i < n_layers - 1 else window * visual_dims
            shapes.update({f"weights{i}": (width, out), f"bias{i}": (out,)})
            width = out
        if not n_layers:
            raise ValueError(f"{path}: no weights0: not a window regression" + (
                " (an older format, a ridge's coef / intercept: rerun the pipeline's baselines "
                "and hybrid rules)" if "coef" in z else ""))
        files.check_arrays(path, z, shapes)
        return cls([(z[f"weights{i}"], z[f"bias{i}"]) for i in range(n_layers)],
                   z["precision"], float(z["alpha"]))

    @classmethod
    def load(cls, path, window: int, audio_dims: int, visual_dims: int) -> "WindowRegression":
        return cls.from_arrays(path, _read_npz(path), window, audio_dims, visual_dims)


@dataclass
class Hybrid:
    """The window regression, the FHMM precisions' calibration trust (Dv,), and the
    precisions (2, Dv) of the fused windows' own deltas and delta-deltas (the MLPG
    trajectories' dynamic features, :func:`avmap.synthesis.trajectory.window_deltas`), and those of
    the regression's windows alone (the expert methods')."""

    regression: WindowRegression
    trust: np.ndarray
    delta_precision: np.ndarray
    expert_delta_precision: np.ndarray

    def fuse(self, mean: np.ndarray, prec: np.ndarray, prior: np.ndarray):
        """Fused (mean, precision) windows (N, W, Dv) of the FHMM's (mean, prec) and the
        regression's windows ``prior`` (:meth:`WindowRegression.prior` of the same audio)."""
        return fuse(mean, self.trust * prec, prior, self.regression.precision)

    def save(self, directory) -> Path:
        """``directory``/hybrid.npz (no pickle) and hybrid.json (the same figures, readable)."""
        path = Path(directory) / FILE
        np.savez(path, trust=self.trust, delta_precision=self.delta_precision,
                 expert_delta_precision=self.expert_delta_precision,
                 **self.regression.arrays())
        reg = self.regression
        path.with_suffix(".json").write_text(json.dumps(
            {"expert": reg.kind, "alpha": reg.alpha, "trust": self.trust.tolist(),
             "residual_var_centre": (1.0 / reg.precision[reg.window // 2]).tolist(),
             "delta_precision": self.delta_precision.tolist(),
             "expert_delta_precision": self.expert_delta_precision.tolist()}, indent=1))
        return path

    @classmethod
    def random(cls, audio_dims: int, visual_dims: int, length: int = 13, seed: int = 0,
               hidden: int = 8) -> "Hybrid":
        """A hybrid with random weights, for the kernel warm-up and equivalence tests: a ReLU
        window regression with ``hidden`` units (linear with ``hidden=0``) of ``length``-frame
        windows, random trust and delta precisions."""
        rng = np.random.default_rng(seed)
        sizes = [length * audio_dims] + ([hidden] if hidden else []) + [length * visual_dims]
        layers = [(0.3 * rng.normal(size=(a, b)) / np.sqrt(a), rng.normal(size=b))
                  for a, b in zip(sizes[:-1], sizes[1:])]
        precision = rng.uniform(0.5, 2, (length, visual_dims))
        return cls(WindowRegression(layers, precision, 1.0), rng.uniform(0.2, 1, visual_dims),
                   *rng.uniform(1, 5, (2, 2, visual_dims)))

    @classmethod
    def load(cls, path, window: int, audio_dims: int, visual_dims: int) -> "Hybrid":
        """Read hybrid.npz, checking it fits a model set of ``window`` frames and
        ``audio_dims`` / ``visual_dims`` features (a clear error naming the file if not)."""
        z = _read_npz(path)
        if "delta_precision" in z and "expert_delta_precision" not in z:
            raise ValueError(f"{path}: an older format without expert_delta_precision: "
                             "rerun the pipeline's hybrid rule")
        files.check_arrays(path, z, {"trust": (visual_dims,), "delta_precision": (2, visual_dims),
                         "expert_delta_precision": (2, visual_dims)})
        return cls(WindowRegression.from_arrays(path, z, window, audio_dims, visual_dims),
                   z["trust"], z["delta_precision"], z["expert_delta_precision"])


def calibration(prec: np.ndarray, errors: np.ndarray) -> np.ndarray:
    """trust (Dv,) = 1 / mean(p e^2) over windows and positions: precisions and errors
    (N, W, Dv) of the soft inversion against the truth."""
    return 1.0 / np.maximum((prec * errors ** 2).mean(axis=(0, 1)), 1e-12)


def calibrate(bank, fs: windows.FrameSet, cfg, regression: WindowRegression,
              length: int = 13, max_utterances: int = 32, among=None) -> Hybrid:
    """The hybrid of ``regression`` calibrated on at most ``max_utterances`` training
    utterances of ``fs`` (an even stride): trust (:func:`calibration`) from the soft
    inversion's errors on every valid window; then, with it, the delta precisions
    (:func:`delta_precision`) of the fused windows and of the regression's alone.

    bank: the subsets' models (:class:`avmap.model.bank.ModelBank`) that invert them; cfg:
    the synthesis settings (:class:`avmap.synthesis.synthesize.SynthesisConfig`); among: the
    indices of the utterances to draw from (default: all). With the subsets of
    :func:`avmap.model.training.held_out_bank` and its held-out utterances, the trust
    measures the errors of audio the FHMMs have not heard; with the set's own, the in-sample
    errors (too small: the models trained on those utterances).
    """
    among = np.arange(len(fs.audio)) if among is None else np.asarray(among)
    soft, prec, err = [], [], []
    for i in among[network.even_stride(len(among), max_utterances)]:
        centres = windows.valid_centres(fs.valid[i], length)
        if not len(centres):
            continue
        mean, p, p_at, err_at = soft_errors(bank, fs.audio[i], fs.visual[i], centres, cfg,
                                            length)
        soft.append((i, regression.prior(windows.pad_edges(fs.audio[i], length // 2)),
                     mean, p))
        prec.append(p_at)
        err.append(err_at)
    if not prec:
        raise ValueError("no valid training window to calibrate the hybrid on")
    trust = calibration(np.concatenate(prec), np.concatenate(err))
    q = regression.precision
    return Hybrid(regression, trust,
                  delta_precision(fs, [(i, fuse(m, trust * p, r, q)[0]) for i, r, m, p in soft]),
                  delta_precision(fs, [(i, r) for i, r, _, _ in soft]))


def held_out_calibration(bank, fs: windows.FrameSet, cfg, regression: WindowRegression,
                         assignments, fhmm_cfg, length: int = 13, n_shards: int = 1,
                         jobs: int = 1) -> tuple[Hybrid, str]:
    """:func:`calibrate` on held-out takes: one fold of ``cfg.hybrid_folds`` by source take,
    inverted by the subsets trained again without it (:func:`avmap.model.training.held_out_bank`
    of the subsets' ``assignments`` and ``fhmm_cfg``, ``n_shards`` shards in ``jobs``
    processes); in-sample, by ``bank``, when ``cfg.hybrid_folds`` is 1 or ``fs`` has a
    single source take. Returns the hybrid and how it was calibrated (a phrase for the log)."""
    if cfg.hybrid_folds < 2 or fs.source_ids().max() == 0:
        how = "in-sample" + ("" if cfg.hybrid_folds < 2 else ": one source take, none held out")
        return calibrate(bank, fs, cfg, regression, length, cfg.hybrid_calibration), how
    among, held_out = training.held_out_bank(fs, assignments, fhmm_cfg, length, n_shards,
                                             cfg.hybrid_folds, jobs)
    how = (f"held out: {len(among)} takes of 1 fold in {cfg.hybrid_folds}, inverted by "
           f"{len(held_out.subsets)} of the {len(bank.subsets)} subsets trained without them")
    return calibrate(held_out, fs, cfg, regression, length, cfg.hybrid_calibration, among), how


def soft_errors(bank, audio: np.ndarray, visual: np.ndarray, centres: np.ndarray, cfg,
                length: int = 13) -> tuple:
    """The soft inversion of one utterance, standardised audio (T, Da) and its FAPs (T, Dv):
    every frame's window, mean and precision (T, W, Dv); and at the windows centred on
    ``centres`` (N,) their precisions and their errors against the FAPs' windows (N, W, Dv)
    each, what :func:`calibration` weighs. bank, cfg: as :func:`calibrate`'s."""
    padded = windows.pad_edges(audio, length // 2)
    mean, p = synthesize.window_sources(bank, padded, cfg, length, ("soft",))["soft"]
    return mean, p, p[centres], mean[centres] - windows.stack(visual, centres, length)


def fuse(mean: np.ndarray, p: np.ndarray, prior: np.ndarray, q: np.ndarray):
    """The product of two Gaussians per frame and FAP: (mean, precision p) and (prior,
    precision q), arrays (N, W, Dv) or broadcastable; returns its (mean, precision)."""
    total = p + q
    return (p * mean + q * prior) / total, total


def delta_precision(fs: windows.FrameSet, items) -> np.ndarray:
    """(2, Dv): 1 / the mean squared error of windows' own deltas and delta-deltas
    (:func:`avmap.synthesis.trajectory.window_deltas`) against the truth's, on frames of ``fs`` whose
    neighbours are valid. items: (utterance index, its windows (T, W, Dv))."""
    sq, count = 0.0, 0
    for i, win in items:
        d1, d2, _ = trajectory.window_deltas(win)
        v, ok = fs.visual[i], fs.valid[i]
        inner = np.flatnonzero(ok[1:-1] & ok[:-2] & ok[2:]) + 1
        true1 = 0.5 * (v[inner + 1] - v[inner - 1])
        true2 = v[inner + 1] - 2 * v[inner] + v[inner - 1]
        sq = sq + np.array([((d1[inner] - true1) ** 2).sum(axis=0),
                            ((d2[inner] - true2) ** 2).sum(axis=0)])
        count += len(inner)
    return count / np.maximum(sq, 1e-12)
