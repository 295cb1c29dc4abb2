"""Tapped-delay windows over frame tables: 13 frames (6 back, current, 6 ahead) by default."""
from __future__ import annotations

import numpy as np


def valid_centres(valid: np.ndarray, length: int = 13) -> np.ndarray:
    """Centre frames whose whole window of ``length`` frames lies inside and is valid.

    valid: (T,) bool of one utterance. Returns int indices (N,).
    """
    half = length // 2
    valid = np.asarray(valid, bool)
    if len(valid) < length:
        return np.zeros(0, int)
    bad = np.concatenate([[0], np.cumsum(~valid)])
    centres = np.arange(half, len(valid) - half)
    ok = bad[centres + half + 1] - bad[centres - half] == 0
    return centres[ok]


def stack(x: np.ndarray, centres: np.ndarray, length: int = 13) -> np.ndarray:
    """Windows of ``x`` (T, D) around ``centres`` (N,): shape (N, length, D)."""
    half = length // 2
    offsets = np.arange(-half, half + 1)
    return x[np.asarray(centres)[:, None] + offsets[None, :]]
