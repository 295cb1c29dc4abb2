"""Motion-capture preprocessing: C3D reading, label mapping, masks, spike repair, gap filling,
rigid head-motion compensation and normalisation into the MPEG-4 neutral-face frame.

Arrays: ``points`` (F, M, 3) in mm, ``valid`` (F, M) bool, for F frames and M markers.
"""
from __future__ import annotations

import io
import logging
import warnings
from dataclasses import dataclass
from pathlib import Path

import c3d
import numpy as np
from scipy.interpolate import CubicSpline
from scipy.ndimage import median_filter

log = logging.getLogger(__name__)

_UNIT_SCALE = {"mm": 1.0, "cm": 10.0, "m": 1000.0}
_AXES = {"x": 0, "y": 1, "z": 2}


class MocapError(ValueError):
    """A motion-capture file that cannot be used; the message names the file and the problem."""


@dataclass
class Mocap:
    """Marker tracks of one file: labels (M,), rate in Hz, points (F, M, 3) mm, valid (F, M)."""

    path: str
    labels: list[str]
    rate: float
    points: np.ndarray
    valid: np.ndarray
    nan_samples: int = 0
    frames_announced: int = 0

    @property
    def frames_missing(self) -> int:
        """Frames the header announces that the file does not hold (a truncated file)."""
        return max(0, self.frames_announced - self.points.shape[0])


def read_c3d(path: str | Path) -> Mocap:
    """Read a C3D file with the ``c3d`` package.

    A sample is missing when its residual is negative (its xyz is then stale or zero, so the
    coordinates are never used to decide) or when a coordinate is not finite (counted in
    ``nan_samples``). Coordinates are converted to mm from POINT:UNITS.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise MocapError(f"{path}: C3D file not found") from None
    except OSError as exc:
        raise MocapError(f"{path}: cannot read the file ({exc.strerror})") from None
    _check_signature(path, data)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            reader = c3d.Reader(io.BytesIO(data))
            if reader.point_used == 0:
                raise MocapError(f"{path}: C3D file holds no marker data (POINT:USED is 0; "
                                 "an analog- or force-plate-only capture?)")
            labels = [str(s).strip() for s in reader.point_labels]
            rate = float(reader.point_rate)
            expected = announced_frames(reader, path)
            frames = [p[:, :4].copy() for _, p, _ in reader.read_frames(copy=False)]
            units = reader.get("POINT:UNITS")
            unit = units.string_value.strip().lower() if units is not None else "mm"
    except MocapError:
        raise
    except Exception as exc:  # the c3d package raises assorted errors on bad bytes
        raise MocapError(f"{path}: not a readable C3D file ({type(exc).__name__}: {exc})") from None
    if not frames or not labels:
        raise MocapError(f"{path}: C3D file holds no marker frames")
    frames = frames[:expected]
    if len(frames) < expected:
        log.warning("%s: truncated C3D file: it announces %d frames, the file holds %d; "
                    "using those", path, expected, len(frames))
    if rate <= 0:
        raise MocapError(f"{path}: C3D point rate {rate} is not positive")
    raw = np.stack(frames)
    points = raw[:, :, :3].astype(np.float64) * _UNIT_SCALE.get(unit, 1.0)
    finite = np.isfinite(points).all(axis=2)
    valid = (raw[:, :, 3] >= 0) & finite
    nan_samples = int((~finite & (raw[:, :, 3] >= 0)).sum())
    points[~valid] = np.nan
    return Mocap(str(path), labels, rate, points, valid, nan_samples, expected)


def _check_signature(path: Path, data: bytes) -> None:
    """Refuse, in words, bytes that cannot be a C3D file (empty, short, or no 0x50 signature)."""
    if not data:
        raise MocapError(f"{path}: the file is empty (0 bytes), not a C3D file")
    if len(data) < 512:
        raise MocapError(f"{path}: only {len(data)} bytes, shorter than the 512-byte C3D header")
    if data[1] != 0x50:
        kind = "a text file" if all(32 <= b < 127 or b in (9, 10, 13) for b in data[:512]) \
            else "binary data"
        raise MocapError(f"{path}: not a C3D file: it is {kind} without the C3D signature "
                         f"(byte 2 is 0x{data[1]:02x}, a C3D header has 0x50)")


def announced_frames(reader: c3d.Reader, path: str | Path = "") -> int:
    """Number of point frames a C3D file announces.

    The parameter section wins over the 16-bit header field when they disagree, as ezc3d
    reads it: TRIAL:ACTUAL_START/END_FIELD (32-bit, for files of more than 65535 frames), else
    POINT:LONG_FRAMES, else POINT:FRAMES, else the header's first and last frame.
    """
    header = int(reader.header.last_frame) - int(reader.header.first_frame) + 1
    n = header
    end = reader.get("TRIAL:ACTUAL_END_FIELD")
    if end is not None:
        words = end.uint16_array
        n = int(words[0]) + int(words[1]) * 65536 - int(reader.first_frame) + 1
    else:
        for key in ("POINT:LONG_FRAMES", "POINT:FRAMES"):
            param = reader.get(key)
            if param is not None:
                n = int(param.float_value) if param.bytes_per_element == 4 \
                    else int(param.uint16_value)
                break
    if n != header:
        log.info("%s: C3D header announces %d frames, its parameters %d: using the parameters",
                 path, header, n)
    return n


def _bare(label: str) -> str:
    """A label without a subject prefix ("Subject:8.1" -> "8.1") or padding."""
    return label.split(":")[-1].strip()


def map_labels(mocap: Mocap, mapping: dict[str, str], required) -> dict[str, int]:
    """Match file labels to FDP names.

    mapping: FDP name -> label in the file (FDPs not listed are looked up under their own
    name). required: FDP names that must be present. Returns FDP name -> column index for
    every FDP found. Raises MocapError listing the missing markers and the file's labels.
    """
    index = {_bare(lab): i for i, lab in enumerate(mocap.labels)}
    wanted = set(mapping) | set(required)
    found = {fdp: index[_bare(mapping.get(fdp, fdp))] for fdp in wanted
             if _bare(mapping.get(fdp, fdp)) in index}
    missing = [f"{fdp} (label {mapping.get(fdp, fdp)!r})" for fdp in required if fdp not in found]
    if missing:
        raise MocapError(f"{mocap.path}: required markers missing: {', '.join(missing)}; "
                         f"the file has {len(mocap.labels)} labels: {', '.join(mocap.labels)}")
    return found


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, length) of every run of True in a 1-D bool array."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    starts = np.flatnonzero(d == 1)
    return list(zip(starts.tolist(), (np.flatnonzero(d == -1) - starts).tolist()))


def detect_spikes(points: np.ndarray, valid: np.ndarray, rate: float,
                  threshold_mm: float) -> np.ndarray:
    """Samples that jump away from their neighbours: bool (F, M).

    A sample is a spike when it lies more than ``threshold_mm`` from the running median of its
    marker over about 60 ms (at least 5 frames), which ignores spikes of up to 2 frames.
    """
    size = max(5, int(round(0.06 * rate)) | 1)
    filled = np.where(valid[..., None], points, np.nan)
    # Running median that ignores missing samples: fill them by nearest valid first.
    med = np.empty_like(filled)
    for m in range(points.shape[1]):
        ok = valid[:, m]
        if ok.sum() < size:
            med[:, m] = filled[:, m]
            continue
        idx = np.flatnonzero(ok)
        nearest = idx[np.clip(np.searchsorted(idx, np.arange(len(ok))), 0, len(idx) - 1)]
        med[:, m] = median_filter(filled[nearest, m], size=(size, 1), mode="nearest")
    dev = np.linalg.norm(filled - med, axis=2)
    return valid & (dev > threshold_mm)


def fill_gaps(points: np.ndarray, valid: np.ndarray, max_gap: int):
    """Fill runs of missing samples of up to ``max_gap`` frames by a cubic spline in time.

    Longer runs, and runs touching the start or end of the file, stay missing (they are never
    invented). Returns (points, valid, stats) with stats = {gaps_filled, longest_gap_frames,
    long_gaps, frames_left_missing}.
    """
    points, valid = points.copy(), valid.copy()
    n = points.shape[0]
    filled = longest = long_gaps = 0
    t = np.arange(n)
    for m in range(points.shape[1]):
        gaps = runs(~valid[:, m])
        if not gaps:
            continue
        ok = np.flatnonzero(valid[:, m])
        if len(ok) < 4:
            continue
        spline = CubicSpline(ok, points[ok, m], axis=0)
        for s, length in gaps:
            longest = max(longest, length)
            if length > max_gap or s == 0 or s + length == n:
                long_gaps += 1
                continue
            points[s:s + length, m] = spline(t[s:s + length])
            valid[s:s + length, m] = True
            filled += 1
    stats = {"gaps_filled": filled, "longest_gap_frames": longest, "long_gaps": long_gaps,
             "frames_left_missing": int((~valid).any(axis=1).sum())}
    return points, valid, stats


def kabsch(src: np.ndarray, dst: np.ndarray, weights: np.ndarray):
    """Batched rigid fits: rotations R (F, 3, 3) and translations t (F, 3), dst ~ src @ R.T + t.

    src, dst: (F, K, 3); weights: (F, K), zero for points left out of a frame's fit.
    """
    w = weights / np.maximum(weights.sum(axis=1, keepdims=True), 1e-12)
    use = (w > 0)[..., None]
    src, dst = np.where(use, src, 0.0), np.where(use, dst, 0.0)
    cs = np.einsum("fk,fkc->fc", w, src)
    cd = np.einsum("fk,fkc->fc", w, dst)
    a = (src - cs[:, None]) * w[..., None]
    b = dst - cd[:, None]
    h = np.einsum("fki,fkj->fij", a, b)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.einsum("fij,fjk->fik", u, vt)))
    fix = np.ones((len(d), 3))
    fix[:, 2] = d
    r = np.einsum("fji,fj,fkj->fik", vt, fix, u)
    return r, cd - np.einsum("fij,fj->fi", r, cs)


def compensate_head(points: np.ndarray, valid: np.ndarray, head: list[int],
                    reference_frames: slice | np.ndarray):
    """Remove rigid head motion by fitting the head markers of each frame to their reference.

    head: column indices of the head markers; reference: median positions over
    ``reference_frames`` (a slice or frame indices). Frames with fewer than 3 valid head markers become invalid.
    Returns (points, valid, residual_rms (F,) in mm, NaN where not fitted).
    """
    ref = np.nanmedian(np.where(valid[reference_frames][:, head][..., None],
                                points[reference_frames][:, head], np.nan), axis=0)
    if not np.isfinite(ref).all():
        raise ValueError("a head marker has no valid sample in the neutral frames")
    src = points[:, head]
    w = valid[:, head].astype(float)
    fitted = w.sum(axis=1) >= 3
    dst = np.broadcast_to(ref, src.shape)
    r, t = kabsch(src, dst, w)
    out = np.einsum("fij,fmj->fmi", r, points) + t[:, None, :]
    resid = np.linalg.norm(np.einsum("fij,fmj->fmi", r, src) + t[:, None] - dst, axis=2)
    rms = np.sqrt((np.where(w > 0, resid, 0) ** 2).sum(axis=1) / np.maximum(w.sum(axis=1), 1))
    valid = valid & fitted[:, None]
    rms[~fitted] = np.nan
    return out, valid, rms


def face_frame(neutral: dict[str, np.ndarray], up_axis: str = "z") -> np.ndarray:
    """Rotation (3, 3) from lab to the MPEG-4 face frame, face = R @ lab.

    y is the lab's vertical (``up_axis``, "x", "y" or "z", optionally "-z"), x points from the
    right lip corner 8.4 to the left one 8.3 in the horizontal plane, z = x cross y (toward the
    viewer).
    """
    sign = -1.0 if up_axis.startswith("-") else 1.0
    y = np.zeros(3)
    y[_AXES[up_axis.lstrip("-")]] = sign
    x = neutral["8.3"] - neutral["8.4"]
    x = x - x.dot(y) * y
    norm = np.linalg.norm(x)
    if norm < 1e-6:
        raise ValueError("lip corners 8.3 and 8.4 coincide in the horizontal plane")
    x /= norm
    return np.stack([x, y, np.cross(x, y)])


def neutral_positions(points: np.ndarray, valid: np.ndarray,
                      frames: slice | np.ndarray) -> np.ndarray:
    """Neutral face: median position of each marker over ``frames`` (a slice or frame
    indices): (M, 3), NaN if never valid."""
    sel = np.where(valid[frames][..., None], points[frames], np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmedian(sel, axis=0)
