"""Two-layer clustering of training windows into subsets (visual classes x audio sub-classes).

1. Visual pass 1: k-means on single visual frames ("static visemes"); runs of frames that stay
   in one class for at least ``min_run_frames`` give that class the windows centred in them.
2. Visual pass 2: the windows left over (transitions) are clustered as whole 13-frame visual
   windows into another set of classes.
3. Audio: inside each visual class, k-means of the audio windows into sub-classes.

Small-data rule (counted in the returned QC): a visual class with fewer than ``min_windows``
windows is left out; a class gets at most ``len // min_windows`` audio sub-classes (at least
one), and a sub-class still smaller than ``min_windows`` is merged into the nearest remaining
sub-class of its visual class.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from sklearn.cluster import KMeans

from avmap import mocap, windows


@dataclass
class SubsetConfig:
    """Settings of the subset construction (the ``clustering`` section of config.yaml)."""

    n_pass1: int = 40
    n_pass2: int = 40
    n_audio: int = 6
    min_run_frames: int = 5
    window: int = 13
    min_windows: int = 20
    seed: int = 0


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


def build_subsets(utterances: list[str], visual: list[np.ndarray], audio: list[np.ndarray],
                  valid: list[np.ndarray], cfg: SubsetConfig):
    """Assign every valid training window to a subset.

    visual[i] (T_i, Dv), audio[i] (T_i, Da): standardised frames of utterance i; valid[i]
    (T_i,). Returns (assignments DataFrame with utterance, frame (window centre), pass,
    visual_class, audio_class, subset; qc dict of counts).
    """
    cent = [windows.valid_centres(v, cfg.window) for v in valid]
    frames_all = np.concatenate([vis[v] for vis, v in zip(visual, valid)])
    km1 = _kmeans(frames_all, cfg.n_pass1, cfg.seed)
    rows = []
    for i, (vis, v, c) in enumerate(zip(visual, valid, cent)):
        lab = np.full(len(vis), -1)
        lab[v] = km1.predict(vis[v])
        stable = np.zeros(len(vis), bool)
        for s, n in mocap.runs(v):
            stable[s:s + n] = long_runs(lab[s:s + n], cfg.min_run_frames)
        for f in c:
            rows.append((i, f, 1 if stable[f] else 2, lab[f] if stable[f] else -1))
    table = pd.DataFrame(rows, columns=["u", "frame", "pass", "visual_class"])
    second = table["pass"] == 2
    if second.any():
        win = np.stack([windows.stack(visual[u], np.array([f]), cfg.window)[0].ravel()
                        for u, f in table.loc[second, ["u", "frame"]].to_numpy()])
        km2 = _kmeans(win, cfg.n_pass2, cfg.seed)
        table.loc[second, "visual_class"] = cfg.n_pass1 + km2.labels_
    qc = {"windows": len(table), "pass1_windows": int((~second).sum()),
          "pass2_windows": int(second.sum()), "classes_dropped": 0, "windows_dropped": 0,
          "subclasses_merged": 0}
    table["audio_class"] = -1
    for cls, idx in table.groupby("visual_class").groups.items():
        if len(idx) < cfg.min_windows:
            qc["classes_dropped"] += 1
            qc["windows_dropped"] += len(idx)
            continue
        aw = np.stack([windows.stack(audio[u], np.array([f]), cfg.window)[0].ravel()
                       for u, f in table.loc[idx, ["u", "frame"]].to_numpy()])
        k = max(1, min(cfg.n_audio, len(idx) // cfg.min_windows))
        km = _kmeans(aw, k, cfg.seed)
        lab = km.labels_.copy()
        counts = np.bincount(lab, minlength=k)
        small = [j for j in range(k) if 0 < counts[j] < cfg.min_windows]
        big = [j for j in range(k) if counts[j] >= cfg.min_windows]
        for j in small:
            d = np.linalg.norm(km.cluster_centers_[big] - km.cluster_centers_[j], axis=1)
            lab[lab == j] = big[int(np.argmin(d))]
            qc["subclasses_merged"] += 1
        table.loc[idx, "audio_class"] = lab
    table = table[table["audio_class"] >= 0].copy()
    table["subset"] = table["visual_class"] * cfg.n_audio + table["audio_class"]
    table.insert(0, "utterance", np.asarray(utterances)[table.pop("u").to_numpy()])
    qc["subsets"] = int(table["subset"].nunique())
    return table.reset_index(drop=True), qc
