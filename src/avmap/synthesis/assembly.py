"""Frame streams from inverted windows: every frame t is covered by the windows centred on
t - h .. t + h (h = W // 2); an assembly says which of them make frame t and how.

- ``middle``: the middle frame of the window centred on t (the paper; look-ahead h);
- ``overlap-add``: the mean of every window covering t (look-ahead 2 h);
- ``causal``: the mean of the windows covering t that are complete at t + h, those
  centred on t - h .. t (look-ahead h).

Offline synthesis assembles a whole utterance at once (:func:`assemble`); streaming synthesis
one frame at a time as its windows arrive (:func:`frame`); both use :func:`centres`.
"""
from __future__ import annotations

import numpy as np

ASSEMBLY = ("middle", "overlap-add", "causal")


def lookahead(method: str, half: int) -> int:
    """Frames after t that frame t's assembly waits for."""
    _check(method)
    return 2 * half if method == "overlap-add" else half


def centres(method: str, t: int, n: int, half: int) -> range:
    """Centres of the windows whose frames make frame t of an utterance of n frames."""
    _check(method)
    if method == "middle":
        return range(t, t + 1)
    hi = t if method == "causal" else min(t + half, n - 1)
    return range(max(0, t - half), hi + 1)


def frame(win: np.ndarray, method: str, t: int, n: int, half: int) -> np.ndarray:
    """Frame t (Dv,) of an utterance of n frames from the inverted windows centred on the
    frames c of :func:`centres`: window c (W, Dv) is win[c % len(win)] (a ring of the
    latest windows, or all of them)."""
    c = np.asarray(centres(method, t, n, half))
    return win[c % len(win), t - c + half].sum(axis=0) / len(c)


def covering(frames: np.ndarray, n: int, half: int, ahead: int | None = None,
             last_centre: int | None = None):
    """The windows covering each of ``frames`` (F,) in an utterance of n frames, one offset
    at a time: yields (j, ok (F,) bool, centres c = frames + j where ok, position half - j
    of those frames in their windows), for j = -half .. ``ahead`` (default half), windows
    centred inside the utterance and, when given, at most at ``last_centre``."""
    for j in range(-half, (half if ahead is None else ahead) + 1):
        c = frames + j
        ok = (c >= 0) & (c < n)
        if last_centre is not None:
            ok &= c <= last_centre
        yield j, ok, c[ok], half - j


def assemble(win: np.ndarray, method: str) -> np.ndarray:
    """Frames (T, Dv) from the windows (T, W, Dv) centred on every frame t = 0..T-1."""
    _check(method)
    t, w, _ = win.shape
    h = w // 2
    if method == "middle":
        return win[:, h]
    total = np.zeros((t, win.shape[2]))
    count = np.zeros((t, 1))
    for _, ok, c, pos in covering(np.arange(t), t, h, 0 if method == "causal" else h):
        total[ok] += win[c, pos]
        count[ok] += 1
    return total / count


def _check(method: str) -> None:
    if method not in ASSEMBLY:
        raise ValueError(f"unknown assembly {method!r}; one of {sorted(ASSEMBLY)}")
