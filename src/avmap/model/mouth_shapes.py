"""Which Rhubarb mouth shape the audio shows: a classifier of audio windows.

Trained on the takes that have a phone alignment (:mod:`avmap.frontend.phones`: the shapes
Rhubarb Lip Sync's rules give each phone are the labels), from the same standardised 13-frame
audio windows the Fused HMMs and the window regressions see, so it needs no phone recogniser
at synthesis time and costs the same look-ahead (6 frames, 60 ms). A one-hidden-layer ReLU
network (scikit-learn's MLPClassifier) on the whitened PCA of the window, stopped by its
log-loss on held-out utterances (as :class:`avmap.synthesis.baselines.WindowMLP`). Stored as .npz
(``allow_pickle=False``) + JSON (:func:`save`, :func:`load`); a corpus without phone alignments gets no classifier and the
cues come from the FAPs (:func:`avmap.output.rhubarb.prototype_shapes`).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.special import softmax
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.neural_network import MLPClassifier

from avmap import settings
from avmap.frontend import windows
from avmap.model import files, network

#: The classifier's files in a model set.
FILE = "mouth_shapes.npz"
META = "mouth_shapes.json"


@dataclass(frozen=True)
class ShapeConfig:
    """The ``mouth_shapes`` section of config.yaml: the classifier's hidden ReLU units, L2
    penalty and seed."""

    hidden: int = 256
    alpha: float = 1.0
    seed: int = 0

    @classmethod
    def from_dict(cls, d: dict | None) -> "ShapeConfig":
        return settings.from_mapping(cls, d, "mouth_shapes")


class ShapeClassifier(BaseEstimator, ClassifierMixin):
    """Rhubarb shape of the centre frame of an audio window (N, W * Da) -> (N,) labels.

    ``layers_`` [(weights (Dx, H), bias (H,)), (weights (H, C), bias (C,))] act on the raw
    window (the PCA folded in); ``classes_`` (C,) the shapes seen in training;
    ``held_out_accuracy_`` the frame accuracy on the held-out utterances at the best epoch.
    """

    def __init__(self, hidden: int = 256, alpha: float = 1.0, pca_dims: int = 128,
                 max_epochs: int = 60, patience: int = 3, batch_size: int = 256,
                 max_rows: int = 100000, max_pca_rows: int = 40000, n_folds: int = 5,
                 random_state: int = 0):
        self.hidden = hidden
        self.alpha = alpha
        self.pca_dims = pca_dims
        self.max_epochs = max_epochs
        self.patience = patience
        self.batch_size = batch_size
        self.max_rows = max_rows
        self.max_pca_rows = max_pca_rows
        self.n_folds = n_folds
        self.random_state = random_state

    def fit(self, x: np.ndarray, y: np.ndarray, groups: np.ndarray) -> "ShapeClassifier":
        """x (N, Dx) audio windows, y (N,) shapes, groups (N,) the take of each row."""
        y = np.asarray(y).astype(str)
        fit_rows, held = network.held_out_rows(groups, self.n_folds, self.max_rows)
        pca, z = network.whitened_pca(x, fit_rows, self.pca_dims, self.max_pca_rows,
                                        self.random_state)
        z_fit, z_held = z(fit_rows), z(held)
        classes = np.unique(y)
        net = MLPClassifier(hidden_layer_sizes=(self.hidden,), alpha=self.alpha,
                            batch_size=min(self.batch_size, len(z_fit)),
                            random_state=self.random_state)
        best, stale, epoch = None, 0, 0
        while epoch < self.max_epochs and stale < self.patience:
            net.partial_fit(z_fit, y[fit_rows], classes=classes)
            epoch += 1
            p = np.clip(net.predict_proba(z_held), 1e-12, None)
            loss = -np.mean(np.log(p[np.arange(len(held)), np.searchsorted(classes,
                                                                           y[held])]))
            if best is None or loss < best[0]:
                acc = float(np.mean(classes[p.argmax(1)] == y[held]))
                best = (loss, acc, [c.copy() for c in net.coefs_],
                        [c.copy() for c in net.intercepts_])
                stale = 0
            else:
                stale += 1
        _, self.held_out_accuracy_, w, b = best
        self.n_epochs_ = epoch
        self.classes_ = classes
        self.layers_ = [network.fold_pca(pca, w[0], b[0]),
                        (w[1].astype(np.float64), b[1].astype(np.float64))]
        return self

    def predict_proba(self, x: np.ndarray) -> np.ndarray:
        """(N, C) shape probabilities, columns in ``classes_`` order (float32 compute; the
        float32 layers are made once)."""
        if getattr(self, "_layers32", (None,))[0] is not self.layers_:
            self._layers32 = (self.layers_, network.in_float32(self.layers_))
        logits = network.forward(self._layers32[1], x)
        if logits.shape[1] == 1:                   # scikit-learn's binary output unit
            logits = np.hstack([np.zeros_like(logits), logits])
        return softmax(logits, axis=1)

    def predict(self, x: np.ndarray) -> np.ndarray:
        """(N,) the most probable shape of each window."""
        return self.classes_[self.predict_proba(x).argmax(1)]


def save(directory, est: ShapeClassifier | None, takes: int) -> None:
    """Write ``directory``/mouth_shapes.json (whether a classifier was trained, on how many
    takes, its settings and held-out accuracy) and, with a classifier, mouth_shapes.npz
    (its layers and classes; an earlier one is removed when there is none)."""
    directory = Path(directory)
    meta = {"trained": est is not None, "takes": int(takes)}
    if est is None:
        (directory / FILE).unlink(missing_ok=True)
        meta["reason"] = "no training take has a phone alignment (the manifest's phones column)"
    else:
        (w0, b0), (w1, b1) = est.layers_
        np.savez(directory / FILE, w0=w0, b0=b0, w1=w1, b1=b1,
                 classes=np.asarray(est.classes_, dtype="<U1"))
        meta.update(classes=[str(c) for c in est.classes_], epochs=int(est.n_epochs_),
                    held_out_accuracy=round(float(est.held_out_accuracy_), 4),
                    params=est.get_params())
    (directory / META).write_text(json.dumps(meta, indent=1))


def load(directory) -> ShapeClassifier | None:
    """The classifier of the model set in ``directory`` (no pickles), None without one."""
    path = Path(directory) / FILE
    if not path.exists():
        return None
    est = ShapeClassifier()
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as exc:  # noqa: BLE001 - any unreadable file: named
        raise ValueError(f"{path}: not a readable .npz file ({type(exc).__name__}: {exc})") \
            from None
    w0, classes = arrays.get("w0"), arrays.get("classes")
    if w0 is None or w0.ndim != 2 or classes is None or classes.ndim != 1:
        raise ValueError(f"{path}: w0 (inputs, hidden) or classes missing or misshapen")
    hidden, n = w0.shape[1], len(classes)
    files.check_arrays(path, arrays, {"w0": w0.shape, "b0": (hidden,), "w1": (hidden, n),
                                      "b1": (n,)})
    est.layers_ = [(arrays["w0"], arrays["b0"]), (arrays["w1"], arrays["b1"])]
    est.classes_ = classes.astype(str)
    return est


def describe(directory) -> str:
    """One line on the classifier of ``directory`` (mouth_shapes.json)."""
    meta = json.loads((Path(directory) / META).read_text())
    if not meta["trained"]:
        return f"no classifier: {meta['reason']}"
    return (f"classifier of {len(meta['classes'])} shapes on {meta['takes']} takes, "
            f"{meta['epochs']} epochs, held-out frame accuracy {meta['held_out_accuracy']:.3f}")


def train(fs: windows.FrameSet, length: int, cfg: ShapeConfig):
    """The :class:`ShapeClassifier` of the takes of ``fs`` (training frames) that have mouth
    shapes, and their count; (None, 0) when none has."""
    data = training_windows(fs, length)
    if data is None:
        return None, 0
    x, y, groups = data
    est = ShapeClassifier(cfg.hidden, cfg.alpha, random_state=cfg.seed).fit(x, y, groups)
    return est, len(set(groups))


def training_windows(fs: windows.FrameSet, length: int):
    """(windows (N, length * Da), shapes (N,), take of each row (N,)) of every frame of the
    takes of ``fs`` that have mouth shapes, edges padded (:func:`windows.pad_edges`); an
    augmented copy's rows belong to its take (for the held-out folds)."""
    xs, ys, gs = [], [], []
    for source, audio, shapes in zip(fs.sources, fs.audio, fs.mouth_shapes):
        if shapes is None:
            continue
        xs.append(frame_windows(audio, length))
        ys.append(shapes)
        gs.append(np.full(len(audio), source, dtype=object))
    if not xs:
        return None
    return np.vstack(xs), np.concatenate(ys), np.concatenate(gs)


def frame_windows(audio: np.ndarray, length: int) -> np.ndarray:
    """The audio window (T, length * Da) centred on every frame of ``audio`` (T, Da), the
    first and last frame repeated beyond the edges."""
    half = length // 2
    n = len(audio)
    return windows.stack(windows.pad_edges(audio, half), np.arange(n) + half,
                         length).reshape(n, -1)
