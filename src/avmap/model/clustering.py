"""Two-layer clustering of training windows into subsets (visual classes x audio sub-classes).

1. Visual pass 1: k-means on single visual frames ("static visemes"); runs of frames that stay
   in one class for at least ``min_run_s`` give that class the windows centred in them.
2. Visual pass 2: the windows left over (transitions) are clustered as whole 13-frame visual
   windows into classes ``n_pass1 .. n_pass1 + n_pass2 - 1``.
3. Audio: inside each visual class, k-means of the (flattened) audio windows into sub-classes.
   Subset id = visual_class * n_audio + audio_class.

Small-data rule (every case is a row of the QC table): a visual class with fewer than
``min_windows`` windows is left out; a class gets at most ``len // min_windows`` audio
sub-classes (at least one), and a sub-class still smaller than ``min_windows`` is merged into
the nearest (by centroid) sub-class of its visual class that is large enough.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from joblib import delayed
from sklearn.cluster import KMeans

from avmap import parallel, settings
from avmap.frontend import features, mocap, windows


@dataclass
class ClusteringConfig:
    """Settings of the subset construction (the ``clustering`` section of config.yaml)."""

    n_pass1: int = 40
    n_pass2: int = 40
    n_audio: int = 6
    min_run_s: float = 0.05
    window: int = 13
    min_windows: int = 20
    seed: int = 0

    @classmethod
    def from_dict(cls, d: dict | None) -> "ClusteringConfig":
        return settings.from_mapping(cls, d, "clustering")

    @property
    def n_classes(self) -> int:
        """Number of visual classes of both passes."""
        return self.n_pass1 + self.n_pass2


def _kmeans(x: np.ndarray, k: int, seed: int) -> KMeans:
    return KMeans(n_clusters=min(k, len(x)), n_init=4, random_state=seed).fit(x)


def long_runs(labels: np.ndarray, min_run: int) -> np.ndarray:
    """Frames (bool, same shape as labels) inside runs of one label lasting >= min_run frames."""
    out = np.zeros(len(labels), bool)
    change = np.flatnonzero(np.diff(labels) != 0) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(labels)]])
    for s, e in zip(starts, ends):
        if e - s >= min_run:
            out[s:e] = True
    return out


def _flat_windows(frames: list[np.ndarray], table: pd.DataFrame, length: int) -> np.ndarray:
    """Flattened windows (N, length * D) of ``frames`` at the table's (u, frame) rows."""
    out = np.empty((len(table), length * frames[0].shape[1]))
    centres = table["frame"].to_numpy()
    for u, rows in table.groupby("u", sort=False).indices.items():
        out[rows] = windows.stack(frames[u], centres[rows], length).reshape(len(rows), -1)
    return out


def check_sizes(fs: windows.FrameSet, cfg: ClusteringConfig) -> None:
    """Refuse, before any work, class counts the training data cannot fill: a one-line
    error naming the setting and the largest value that can work. Every class needs
    ``min_windows`` windows to be kept, so passes 1 and 2 together can make at most
    windows // min_windows classes, and a visual class at most as many audio sub-classes."""
    n = sum(len(windows.valid_centres(ok, cfg.window)) for ok in fs.valid)
    if n == 0:
        longest = max((r for ok in fs.valid for _, r in mocap.runs(ok)), default=0)
        raise ValueError(f"clustering.window = {cfg.window}: no training take has that many "
                         f"consecutive valid frames (the longest run is {longest}); the "
                         f"largest odd window that fits is {max(longest - 1 + longest % 2, 0)}")
    most = n // cfg.min_windows
    if cfg.n_pass1 + cfg.n_pass2 > most:
        raise ValueError(f"clustering.n_pass1 + n_pass2 = {cfg.n_pass1 + cfg.n_pass2}: the "
                         f"training data give {n} windows, enough for at most {most} classes "
                         f"of clustering.min_windows = {cfg.min_windows} windows")
    if cfg.n_audio > most:
        raise ValueError(f"clustering.n_audio = {cfg.n_audio}: the training data give {n} "
                         f"windows, enough for at most {most} sub-classes of "
                         f"clustering.min_windows = {cfg.min_windows} windows")


def visual_classes(fs: windows.FrameSet, cfg: ClusteringConfig) -> tuple[pd.DataFrame, dict]:
    """Visual passes 1 and 2 over every valid training window.

    Returns (table with utterance, frame (window centre), pass (1 or 2), visual_class;
    qc counts).
    """
    check_sizes(fs, cfg)
    min_run = max(1, int(round(cfg.min_run_s / features.STEP_S)))
    km1 = _kmeans(np.concatenate([v[ok] for v, ok in zip(fs.visual, fs.valid)]),
                  cfg.n_pass1, cfg.seed)
    parts = []
    for i, (vis, ok) in enumerate(zip(fs.visual, fs.valid)):
        centres = windows.valid_centres(ok, cfg.window)
        lab = np.full(len(vis), -1)
        lab[ok] = km1.predict(vis[ok])
        stable = np.zeros(len(vis), bool)
        for s, n in mocap.runs(ok):
            stable[s:s + n] = long_runs(lab[s:s + n], min_run)
        parts.append(pd.DataFrame({"u": i, "frame": centres,
                                   "pass": np.where(stable[centres], 1, 2),
                                   "visual_class": np.where(stable[centres], lab[centres], -1)}))
    table = pd.concat(parts, ignore_index=True)
    second = (table["pass"] == 2).to_numpy()
    if second.any():
        sub = table[second]
        km2 = _kmeans(_flat_windows(fs.visual, sub, cfg.window), cfg.n_pass2, cfg.seed)
        table.loc[second, "visual_class"] = cfg.n_pass1 + km2.labels_
    qc = {"windows": len(table), "pass1_windows": int((~second).sum()),
          "pass2_windows": int(second.sum())}
    table.insert(0, "utterance", np.asarray(fs.utterances)[table.pop("u").to_numpy()])
    return table, qc


def audio_subclasses(fs: windows.FrameSet, visual: pd.DataFrame,
                     cfg: ClusteringConfig, jobs: int = 1) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Audio sub-clusters inside each visual class, with the small-data rule; the classes'
    k-means run in ``jobs`` processes (the same result).

    Returns (assignments: ``visual`` plus audio_class and subset, without the windows left
    out; qc: one row per visual class and sub-class with windows and status
    "kept", "merged into subset N" or "class left out (N windows < min_windows)").
    """
    index = fs.index()
    table = visual.copy()
    table["u"] = table["utterance"].map(index)
    table["audio_class"] = -1
    qc = []
    groups = list(table.groupby("visual_class"))
    for cls, grp in groups:
        if len(grp) < cfg.min_windows:
            qc.append((cls, -1, len(grp), f"class left out ({len(grp)} windows < min_windows)"))
    kept = [(cls, grp) for cls, grp in groups if len(grp) >= cfg.min_windows]
    ks = [max(1, min(cfg.n_audio, len(grp) // cfg.min_windows)) for _, grp in kept]
    fits = parallel.ordered((delayed(_kmeans)(_flat_windows(fs.audio, grp, cfg.window), k,
                                              cfg.seed + int(cls))
                             for (cls, grp), k in zip(kept, ks)), jobs)
    for (cls, grp), k, km in zip(kept, ks, fits):
        lab = km.labels_.copy()
        counts = np.bincount(lab, minlength=k)
        big = [j for j in range(k) if counts[j] >= cfg.min_windows]
        for j in range(k):
            if counts[j] >= cfg.min_windows:
                qc.append((cls, j, int(counts[j]), "kept"))
            elif counts[j] > 0:
                d = np.linalg.norm(km.cluster_centers_[big] - km.cluster_centers_[j], axis=1)
                into = big[int(np.argmin(d))]
                lab[lab == j] = into
                qc.append((cls, j, int(counts[j]),
                           f"merged into subset {int(cls) * cfg.n_audio + into}"))
        table.loc[grp.index, "audio_class"] = lab
    table = table[table["audio_class"] >= 0].drop(columns="u")
    table["subset"] = table["visual_class"] * cfg.n_audio + table["audio_class"]
    qc = pd.DataFrame(qc, columns=["visual_class", "audio_class", "windows", "status"]
                      ).sort_values("visual_class", kind="stable").reset_index(drop=True)
    qc["subset"] = np.where(qc["audio_class"] >= 0,
                            qc["visual_class"] * cfg.n_audio + qc["audio_class"], -1)
    return table.reset_index(drop=True), qc
