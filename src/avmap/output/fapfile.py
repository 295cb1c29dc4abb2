"""MPEG-4 FAP files (``.fap``, the text format of the MPEG-4 face animation reference software).

Layout (version 2.1)::

    # comment lines start with '#'
    2.1 <sequence name> <frame rate (fps, integer)> <number of frames>
    <68 mask bits, 0 or 1, one per FAP 1..68>          \\ repeated for
    <frame number> <values of the FAPs whose bit is 1>  / every frame

Values are integers in FAP units (FAPU), in increasing FAP order. FAPs 1 (viseme) and 2
(expression) take several values each (4 and 6) when their bit is set; avmap writes only
low-level FAPs, and its reader accepts both.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

VERSION = "2.1"
N_FAPS = 68
#: Values a set mask bit stands for: FAP 1 = viseme_select1, viseme_select2, viseme_blend,
#: viseme_def; FAP 2 = expression_select1, intensity1, select2, intensity2, init_face, def.
VALUES_PER_FAP = {1: 4, 2: 6}


class FapFileError(ValueError):
    """A FAP file that does not follow the format; the message names the file and line."""


def resample(times: np.ndarray, values: np.ndarray, fps: float, start: float = 0.0,
             end: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Values (T, D) at ``times`` (s) linearly interpolated to the frames start + k / fps up
    to ``end`` (default the last time), ends included: (frame times (n,), values (n, D))."""
    end = times[-1] if end is None else end
    grid = start + np.arange(int(np.floor((end - start) * fps + 1e-9)) + 1) / fps
    return grid, np.column_stack([np.interp(grid, times, values[:, j])
                                  for j in range(values.shape[1])])


#: Players read the frame rate as a 16-bit integer; avmap writes 1..1000 fps.
MAX_FPS = 1000
#: NaN runs up to this many frames are filled by linear interpolation before writing
#: (players take an unset mask bit as the neutral value 0, not as "hold").
MAX_FILL_FRAMES = 10


def fill_short_gaps(values: np.ndarray, longest: int = MAX_FILL_FRAMES):
    """Values (T,) with NaN runs of at most ``longest`` frames between valid frames filled
    linearly; returns (filled (T,), frames filled). Longer runs and the ends stay NaN."""
    v = np.asarray(values, dtype=float).copy()
    nan = np.isnan(v)
    if not nan.any() or nan.all():
        return v, 0
    idx = np.arange(len(v))
    filled = 0
    starts = np.flatnonzero(nan & ~np.concatenate([[False], nan[:-1]]))
    for a in starts:
        b = a
        while b < len(v) and nan[b]:
            b += 1
        if a > 0 and b < len(v) and b - a <= longest:
            v[a:b] = np.interp(idx[a:b], [a - 1, b], [v[a - 1], v[b]])
            filled += b - a
    return v, filled


def write(path, faps: dict[int, np.ndarray], fps: int, name: str | None = None) -> int:
    """Write FAP tracks {FAP number (3..68): values (T,) in FAPU at ``fps``} as a .fap file.

    Values are rounded to whole FAPU (1 FAPU is 1/1024 of a face distance, ~0.03 mm of lip
    motion). NaN runs of up to :data:`MAX_FILL_FRAMES` frames are interpolated (a player reads
    an unset mask bit as the neutral value 0); a longer NaN run leaves the mask bit unset.
    Refuses fps outside 1..:data:`MAX_FPS` and zero frames. Returns the frames filled.
    """
    path = Path(path)
    if not faps:
        raise ValueError(f"{path}: no FAP track to write")
    bad = [n for n in faps if not 3 <= n <= N_FAPS]
    if bad:
        raise ValueError(f"{path}: FAP numbers {bad} are not low-level FAPs 3..68")
    if int(fps) != fps or not 1 <= fps <= MAX_FPS:
        raise ValueError(f"{path}: the frame rate must be a whole number 1..{MAX_FPS}, "
                         f"not {fps}")
    numbers = sorted(faps)
    tracks = [fill_short_gaps(faps[n]) for n in numbers]
    table = np.column_stack([t for t, _ in tracks]) if tracks else np.zeros((0, 0))
    if len(table) == 0:
        raise ValueError(f"{path}: no frame to write (players fail on a zero-frame file)")
    name = re.sub(r"\s+", "_", name or path.stem)
    lines = [f"# MPEG-4 FAP file written by avmap: FAPs {numbers[0]}-{numbers[-1]} in FAPU",
             f"{VERSION} {name} {int(fps)} {len(table)}"]
    for k, row in enumerate(table):
        have = ~np.isnan(row)
        mask = np.zeros(N_FAPS, int)
        mask[np.array(numbers)[have] - 1] = 1
        lines.append(" ".join(map(str, mask)))
        lines.append(" ".join([str(k)] + [str(int(v)) for v in np.rint(row[have])]))
    path.write_text("\n".join(lines) + "\n")
    return sum(n for _, n in tracks)


def read(path) -> dict:
    """Read a .fap file: {"name", "fps", "frames" (n,), "faps": {number: (n,) float, NaN where
    the frame's mask bit is unset}}, plus "viseme" / "expression" (n, 4) / (n, 6) if present."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise FapFileError(f"{path}: not a text FAP file (binary data)") from None
    lines = [(i + 1, ln.split()) for i, ln in enumerate(text.splitlines())]
    lines = [(i, tok) for i, tok in lines if tok and not tok[0].startswith("#")]
    if not lines:
        raise FapFileError(f"{path}: empty FAP file")
    i, head = lines[0]
    if len(head) != 4:
        raise FapFileError(f"{path}:{i}: header must be 'version name fps frames', got {head}")
    version, name, fps, count = head
    if version != VERSION:
        raise FapFileError(f"{path}:{i}: FAP file version {version}, expected {VERSION}")
    try:
        fps, count = float(fps), int(count)
    except ValueError:
        raise FapFileError(f"{path}:{i}: frame rate and frame count must be numbers") from None
    if not (np.isfinite(fps) and fps > 0):
        raise FapFileError(f"{path}:{i}: frame rate {fps:g} is not a positive number")
    if count < 1:
        raise FapFileError(f"{path}:{i}: the header announces {count} frames")
    body = lines[1:]
    if len(body) != 2 * count:
        raise FapFileError(f"{path}: header announces {count} frames but the file holds "
                           f"{len(body) / 2:g} (mask, values) line pairs")
    faps = np.full((count, N_FAPS), np.nan)
    high = {1: np.full((count, 4), np.nan), 2: np.full((count, 6), np.nan)}
    frames = np.zeros(count, int)
    for k in range(count):
        (im, mask), (iv, vals) = body[2 * k], body[2 * k + 1]
        if len(mask) != N_FAPS or set(mask) - {"0", "1"}:
            raise FapFileError(f"{path}:{im}: a mask line holds {N_FAPS} bits 0/1")
        on = [j + 1 for j, bit in enumerate(mask) if bit == "1"]
        need = 1 + sum(VALUES_PER_FAP.get(n, 1) for n in on)
        if len(vals) != need:
            raise FapFileError(f"{path}:{iv}: {need - 1} values expected after the frame "
                               f"number for the {len(on)} FAPs of the mask, got {len(vals) - 1}")
        try:
            numbers = [int(v) for v in vals]
        except ValueError:
            raise FapFileError(f"{path}:{iv}: FAP values must be integers") from None
        frames[k], pos = numbers[0], 1
        for n in on:
            width = VALUES_PER_FAP.get(n, 1)
            if n in high:
                high[n][k] = numbers[pos:pos + width]
            else:
                faps[k, n - 1] = numbers[pos]
            pos += width
    used = ~np.isnan(faps).all(axis=0)
    out = {"name": name, "fps": fps, "frames": frames,
           "faps": {j + 1: faps[:, j] for j in np.flatnonzero(used)}}
    for n, key in ((1, "viseme"), (2, "expression")):
        if not np.isnan(high[n]).all():
            out[key] = high[n]
    return out
