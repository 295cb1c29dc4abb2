"""FAP streams written as tables (CSV, Parquet) or MPEG-4 ``.fap`` files, a block at a time.

A table has one row per frame: ``frame`` (0, 1, ...), ``time`` (s, rounded to the
microsecond) and one column per FAP in FAPU; CSV values are written with 3 decimals. The
frames are the synthesis's own (100 fps, stamped :func:`avmap.frontend.features.frame_times`)
or, at another frame rate, the FAPs linearly interpolated to the frames k / fps
(:func:`avmap.output.fapfile.resample`). :class:`Resampler` interpolates block by block and
:func:`write_tracks` writes as the blocks come, so a long input's tables are written in the
memory of a block (a ``.fap`` file, whose short gaps are filled along whole tracks, holds its
frames at its own rate, 25 fps by default).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from avmap.frontend import features
from avmap.output import fapfile

#: The frame rate of a ``.fap`` file when none is asked for (players' default).
FAP_FPS = 25


class Resampler:
    """:func:`avmap.output.fapfile.resample` of frames given as consecutive blocks: the
    values at the frames ``start`` + k / ``fps`` up to ``end`` (s), the same numbers,
    interpolated from each block and the last frame of the one before."""

    def __init__(self, fps: float, end: float, start: float = 0.0):
        self.fps, self.start = fps, start
        self.count = int(math.floor((end - start) * fps + 1e-9)) + 1
        self._next, self._carry = 0, None          # next frame out; (time, row) before

    def push(self, times: np.ndarray, values: np.ndarray,
             last: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The frames (times (n,), values (n, D)) the block ``times`` (m,), ``values`` (m, D)
        completes: those up to its last time, or all that remain when it is the ``last``."""
        if self._carry is not None:
            times = np.concatenate([[self._carry[0]], times])
            values = np.vstack([self._carry[1][None], values])
        grid = self.start + np.arange(self._next, self.count) / self.fps
        if not last:
            grid = grid[grid <= times[-1]]
        self._next += len(grid)
        self._carry = times[-1], values[-1]
        return grid, np.column_stack([np.interp(grid, times, values[:, j])
                                      for j in range(values.shape[1])]) \
            if len(grid) else np.zeros((0, values.shape[1]))


def resampled(blocks, total: int, fps: float):
    """Consecutive FAP blocks (n, D) of ``total`` frames at 100 fps interpolated to ``fps``
    (:class:`Resampler`) as they come: consecutive (times (m,), values (m, D)) blocks."""
    resampler, done = Resampler(fps, features.frame_times(total)[-1]), 0
    for t, block in stamped(blocks, total):
        done += len(block)
        yield resampler.push(t, block, last=done == total)


def stamped(blocks, total: int):
    """(times (n,), block (n, D)) of consecutive blocks of ``total`` frames at 100 fps,
    stamped :func:`avmap.frontend.features.frame_times`; fewer frames than ``total`` are an
    error."""
    times, done = features.frame_times(total), 0
    for block in blocks:
        yield times[done:done + len(block)], block
        done += len(block)
    if done != total:
        raise ValueError(f"{done} frames given of {total}")


def write_tracks(path, columns: list[str], blocks, total: int,
                 fps: float | None = None) -> tuple[int, int]:
    """Write FAP streams given as consecutive blocks (n, len(columns)) in FAPU of ``total``
    frames at 100 fps as CSV, Parquet or ``.fap`` (by the suffix of ``path``), at ``fps``
    (None: as they are; a ``.fap`` file: :data:`FAP_FPS`). Returns (frames written, values
    a ``.fap`` file filled in short gaps: :func:`avmap.output.fapfile.write`)."""
    path = Path(path)
    kind = path.suffix.lower()
    if kind == ".fap":
        fps = fps or FAP_FPS
    frames = resampled(blocks, total, fps) if fps else stamped(blocks, total)
    if kind == ".fap":
        try:
            values = np.vstack([block for _, block in frames])
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None
        return len(values), fapfile.write(path, {int(n[3:]): values[:, j]
                                                 for j, n in enumerate(columns)}, int(fps))
    out, written = _TableFile(path, columns), 0
    try:
        for t, block in frames:
            out.write(written, t, block)
            written += len(block)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    finally:
        out.close()
    return written, 0


class _TableFile:
    """A CSV or Parquet table of frame, time and FAP columns, written a block of rows at a
    time (opened at the first)."""

    def __init__(self, path: Path, columns: list[str]):
        self.path, self.columns, self._out = path, columns, None

    def write(self, first: int, times: np.ndarray, values: np.ndarray) -> None:
        if not len(values):
            return
        table = pd.DataFrame(values, columns=self.columns)
        table.insert(0, "time", np.round(times, 6))
        table.insert(0, "frame", np.arange(first, first + len(table)))
        if self.path.suffix.lower() == ".csv":
            header = self._out is None
            if header:
                self._out = open(self.path, "w", newline="")
            table.to_csv(self._out, index=False, float_format="%.3f", header=header)
            return
        import pyarrow as pa
        import pyarrow.parquet as pq

        rows = pa.Table.from_pandas(table, preserve_index=False)
        if self._out is None:
            self._out = pq.ParquetWriter(self.path, rows.schema)
        self._out.write_table(rows)

    def close(self) -> None:
        if self._out is not None:
            self._out.close()
