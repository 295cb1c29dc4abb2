"""2D lip animation from FAP streams: filled lips and the mouth opening between them.

The outer contour runs through the eight outer-lip FDPs (8.1-8.8) of a neutral face (default:
the demo face, :data:`avmap.face.markers.NEUTRAL`), each moved by its group-8 FAPs
(:func:`avmap.frontend.fap.positions_from_faps`) and joined by a closed cubic spline, seen from
the front (x, y in mm). A point whose FAP is not in the stream (a reduced marker set) moves
with the mean of its two contour neighbours. The inner contour follows the outer one as
MPEG-4 players move the inner lip with the outer (:func:`inner_points`): each inner point is
its neutral position (on the closed mouth's line) moved as its outer point is, an upper point
never below its lower one. The lips are filled between the two contours, the opening dark,
on a faint outline of the chin; :func:`drawing_geometry` gives the browser's painter (the
report's player and the live page, ``player.js``) the same geometry. Output: animated GIF (Pillow), MP4 (H.264 video and, given the
audio, its sound in AAC: plays in a browser) or a frame strip PNG like the paper's Fig. 3.
MP4 uses the ffmpeg of the ``imageio-ffmpeg`` package (a static binary in its wheel; set
IMAGEIO_FFMPEG_EXE to use another).
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import imageio_ffmpeg
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from PIL import Image  # noqa: E402
from scipy.interpolate import CubicSpline  # noqa: E402
from scipy.io import wavfile  # noqa: E402

from avmap.face import markers  # noqa: E402
from avmap.frontend import fap, features  # noqa: E402
from avmap.output import fapfile  # noqa: E402

#: Outer-lip FDPs in contour order (around the mouth, from the subject's right corner).
_NEUTRAL_XY = {n: np.asarray(markers.NEUTRAL[n][:2]) for n in markers.OUTER_LIP}
_CENTRE = np.mean(list(_NEUTRAL_XY.values()), axis=0)
CONTOUR = tuple(sorted(markers.OUTER_LIP,
                       key=lambda n: np.arctan2(*(_NEUTRAL_XY[n] - _CENTRE)[::-1])))


def load_tracks(path, utterance: str | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """FAP tracks of a file: (times (T,) in s, {"fap51": (T,) FAPU, ...}).

    Reads avmap's CSV / Parquet outputs (columns time and fapNN; a pipeline frame or
    synthesis table needs ``utterance``, "utterance:method" for a synthesis table) or an
    MPEG-4 .fap file.
    """
    path = Path(path)
    if path.suffix.lower() == ".fap":
        f = fapfile.read(path)
        faps = {f"fap{n}": v for n, v in f["faps"].items() if 51 <= n <= 60}
        if not faps:
            raise ValueError(f"{path}: no outer-lip FAP (51-60) to draw; the file sets FAPs "
                             f"{[int(n) for n in sorted(f['faps'])] or 'none'}")
        return np.arange(len(f["frames"])) / f["fps"], faps
    if path.suffix.lower() not in (".csv", ".parquet"):
        raise ValueError(f"{path}: FAP tracks must be .csv, .parquet or .fap")
    table = pd.read_csv(path) if path.suffix.lower() == ".csv" else pd.read_parquet(path)
    return table_tracks(table, utterance, str(path))


def table_tracks(table: pd.DataFrame, utterance: str | None = None, source: str = "table"):
    """FAP tracks (times (T,) s, {column: (T,)}) of a frame, synthesis or output table."""
    if "utterance" in table.columns:
        if utterance is None:
            raise ValueError(f"{source} holds several utterances: name one (--utterance)")
        utt, _, method = utterance.partition(":")
        table = table[table["utterance"] == utt]
        if "method" in table.columns:
            if not method:
                names = ", ".join(sorted(table["method"].unique()))
                raise ValueError(f"{source} holds several methods: name one as "
                                 f"utterance:method ({names})")
            table = table[table["method"] == method]
        if table.empty:
            raise ValueError(f"{source}: no rows for {utterance!r}")
        table = table.sort_values("frame")
    cols = [c for c in table.columns if c.startswith("fap")]
    if not cols:
        raise ValueError(f"{source}: no FAP columns (fap51 ... fap60)")
    for c in cols + (["time"] if "time" in table.columns else []):
        values = pd.to_numeric(table[c], errors="coerce")
        bad = values.isna() & table[c].notna()
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0])
            raise ValueError(f"{source}: column {c}, data row {row + 1}: "
                             f"{table[c].iloc[row]!r} is not a number")
    if "time" in table.columns:
        times = pd.to_numeric(table["time"]).to_numpy(float)
    else:
        times = features.frame_times(len(table))
    return times, {c: pd.to_numeric(table[c]).to_numpy(float) for c in cols}


def control_map(columns) -> tuple[np.ndarray, np.ndarray]:
    """The contour's control points as a linear function of the FAPs ``columns`` (F names):
    points (8, 2) mm = base (8, 2) + A (8, 2, F) @ faps (F,), in :data:`CONTOUR` order.

    Each FAP moves its FDP along its axis (sign and FAPU of the demo face); a point whose FAP
    is not among ``columns`` moves with the mean of its two contour neighbours.
    """
    neutral = {n: np.asarray(p, float) for n, p in markers.NEUTRAL.items()}
    units = fap.fapu(neutral)
    defs = {f.column: f for f in fap.GROUP8}
    base = np.stack([_NEUTRAL_XY[n] for n in CONTOUR])
    a = np.zeros((len(CONTOUR), 2, len(columns)))
    for j, col in enumerate(columns):
        f = defs[col]
        if f.fdp in CONTOUR and f.axis in ("x", "y"):
            a[CONTOUR.index(f.fdp), "xy".index(f.axis), j] = f.sign * units[f.unit]
    moved = {defs[c].fdp for c in columns}
    k = len(CONTOUR)
    for i, name in enumerate(CONTOUR):
        if name not in moved:
            nb = [j for j in ((i - 1) % k, (i + 1) % k) if CONTOUR[j] in moved]
            a[i] = a[nb].mean(axis=0) if nb else 0.0
    return base, a


#: The inner contour at rest, in :data:`CONTOUR` order: the closed lips meet on the line
#: half-way between the outer mid points; the corners are 8 % inside the outer ones.
_MOUTH_LINE = (_NEUTRAL_XY["8.1"][1] + _NEUTRAL_XY["8.2"][1]) / 2
INNER_BASE = np.array([[_NEUTRAL_XY[n][0] * (0.92 if n in ("8.3", "8.4") else 1.0),
                        _MOUTH_LINE] for n in CONTOUR])
#: (upper, lower) inner points, as :data:`CONTOUR` indices, that meet when the lips close.
VERTICAL_PAIRS = tuple((CONTOUR.index(u), CONTOUR.index(d))
                       for u, d in (("8.1", "8.2"), ("8.5", "8.7"), ("8.6", "8.8")))


def drawing_geometry(columns) -> dict:
    """The drawing as data for the browser's painter: {"base" (8, 2), "map" (8, 2, F):
    :func:`control_map`, "inner_base" (8, 2): :data:`INNER_BASE`, "pairs":
    :data:`VERTICAL_PAIRS`}."""
    base, cmap = control_map(columns)
    return {"base": np.round(base, 4).tolist(), "map": np.round(cmap, 6).tolist(),
            "inner_base": np.round(INNER_BASE, 4).tolist(),
            "pairs": [list(p) for p in VERTICAL_PAIRS]}


def inner_points(outer: np.ndarray, base: np.ndarray) -> np.ndarray:
    """The inner contour's control points (T, 8, 2) mm of outer ones (T, 8, 2) whose rest
    shape is ``base`` (8, 2): :data:`INNER_BASE` moved as the outer points are, each upper
    point at least as high as its lower one (:data:`VERTICAL_PAIRS`; closed lips meet)."""
    inner = INNER_BASE[None] + (outer - base[None])
    for u, d in VERTICAL_PAIRS:
        meet = (inner[:, u, 1] + inner[:, d, 1]) / 2
        closed = inner[:, u, 1] < inner[:, d, 1]
        inner[closed, u, 1] = meet[closed]
        inner[closed, d, 1] = meet[closed]
    return inner


def control_points(faps: dict[str, np.ndarray]) -> np.ndarray:
    """The contour's control points (T, 8, 2) mm of FAP tracks {column: (T,)}."""
    cols = [c for c in faps if c in {f.column for f in fap.GROUP8}]
    base, a = control_map(cols)
    x = np.column_stack([np.asarray(faps[c], float) for c in cols])     # (T, F)
    return base[None] + np.einsum("pdf,tf->tpd", a, x)


def contour(faps: dict[str, np.ndarray], n_points: int = 60) -> np.ndarray:
    """Closed outer-lip curves (T, n_points + 1, 2), x and y in mm, from FAP tracks (T,):
    a periodic cubic spline through :func:`control_points`.

    A frame where a FAP is NaN (an invalid motion-capture frame) gets a NaN curve (not drawn).
    """
    return _splines(control_points(faps), n_points)


def mouth(faps: dict[str, np.ndarray], n_points: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """(outer curves, inner curves), each (T, n_points + 1, 2) mm, of FAP tracks (T,)."""
    cols = [c for c in faps if c in {f.column for f in fap.GROUP8}]
    outer = control_points(faps)
    return _splines(outer, n_points), _splines(inner_points(outer, control_map(cols)[0]),
                                               n_points)


def _splines(xy: np.ndarray, n_points: int) -> np.ndarray:
    """Periodic cubic splines (T, n_points + 1, 2) through control points (T, 8, 2); NaN
    for a frame with a NaN point."""
    k = len(CONTOUR)
    closed = np.concatenate([xy, xy[:, :1]], axis=1)
    s = np.linspace(0, 1, k + 1)
    fine = np.linspace(0, 1, n_points + 1)
    out = np.full((len(closed), n_points + 1, 2), np.nan)     # frames with a NaN FAP: blank
    for k in np.flatnonzero(np.isfinite(closed).all(axis=(1, 2))):
        out[k] = CubicSpline(s, closed[k], axis=0, bc_type="periodic")(fine)
    return out


#: Colours of the painted mouth: lips, opening, outline of the chin.
LIP_COLOUR, OPENING_COLOUR, FACE_COLOUR = "#c9757d", "#3b1416", "0.75"


def _face_outline(ax) -> None:
    """A faint arc of the lower face (chin and cheeks) around the mouth."""
    t = np.linspace(np.pi * 1.05, np.pi * 1.95, 80)
    ax.plot(36 * np.cos(t), -22 + 34 * np.sin(t), color=FACE_COLOUR, lw=1)


#: The neutral outer-lip curve (n_points + 1, 2) in mm.
NEUTRAL_CURVE = contour({"fap51": np.zeros(1)})[0]


def _axes(n_panels, wav, dpi: int = 70):
    rows = 2 if wav is not None else 1
    fig = plt.figure(figsize=(2.6 * n_panels, 2.4 + (0.9 if wav is not None else 0)), dpi=dpi)
    grid = fig.add_gridspec(rows, n_panels, height_ratios=[3, 1][:rows])
    faces = [fig.add_subplot(grid[0, j]) for j in range(n_panels)]
    for ax in faces:
        ax.set_aspect("equal")
        ax.set_xlim(-40, 40)
        ax.set_ylim(-58, -12)
        ax.set_xticks([])
        ax.set_yticks([])
    wave = fig.add_subplot(grid[1, :]) if wav is not None else None
    return fig, faces, wave


def waveform_envelope(x: np.ndarray, rate: float, start: float, end: float, bins: int = 1000):
    """The samples x (N,) at ``rate`` Hz between ``start`` and ``end`` s as a min / max
    envelope of ``bins`` columns: (times (B,), minima (B,), maxima (B,)). Drawn filled it looks
    as the dense line does, at a cost that does not grow with the sample rate (a 4 s take at
    44.1 kHz is 176 000 points)."""
    lo, hi = int(np.ceil(start * rate - 1e-9)), int(np.floor(end * rate + 1e-9)) + 1
    seg = np.asarray(x, float)[max(0, lo):max(0, min(len(x), hi))]
    if len(seg) == 0:
        return np.array([start, end]), np.zeros(2), np.zeros(2)
    edges = np.linspace(0, len(seg), min(bins, len(seg)) + 1).astype(int)
    return ((max(0, lo) + edges[:-1]) / rate, np.minimum.reduceat(seg, edges[:-1]),
            np.maximum.reduceat(seg, edges[:-1]))


def animate(tracks: list[tuple[str, np.ndarray, dict]], out, fps: int = 25, wav=None,
            start: float = 0.0, end: float | None = None) -> int:
    """Animate lip contours side by side: tracks [(label, times (T,), faps)], into ``out``
    (.gif, or .mp4). wav: optional (samples in [-1, 1], rate) drawn below with a cursor, and
    the MP4's sound track (the samples from ``start`` to ``end`` s, in sync with frame 0).
    Returns the number of frames written."""
    out = Path(out)
    kind = out.suffix.lower()
    if kind not in (".gif", ".mp4"):
        raise ValueError(f"{out}: animation must be .gif or .mp4")
    end = min(t[-1] for _, t, _ in tracks) if end is None else end
    curves = []
    for _, times, faps in tracks:
        grid, values = fapfile.resample(times, np.column_stack(list(faps.values())), fps,
                                        start, end)
        curves.append(mouth(dict(zip(faps, values.T))))
    labels = [label for label, _, _ in tracks]
    frames = frame_images(labels, curves, grid, wav, start, end,
                          70 if kind == ".gif" else 140)                     # MP4: sharp
    if kind == ".gif":
        _save_gif(frames, out, fps)
    else:
        _save_mp4(frames, out, fps, wav, start, end)
    return len(grid)


def frame_images(labels: list[str], curves: list[np.ndarray], grid: np.ndarray, wav,
                 start: float, end: float, dpi: int):
    """The animation's frames, RGBA images (H, W, 4) uint8, one per time of ``grid`` (T,) s:
    a face panel per label with its mouth (curves: (outer, inner), each (T, P, 2) mm, of
    :func:`mouth`) over the neutral shape, and the waveform ``wav`` (or None) from ``start`` to ``end`` s with a cursor.

    Blitting: the static figure is drawn once; each frame restores it and draws only the lip
    curves and the cursor (a full redraw per frame, tick labels and all, was ~90 % of the
    time)."""
    fig, faces, wave = _axes(len(labels), wav, dpi)
    moving = []
    for ax, label in zip(faces, labels):
        _face_outline(ax)
        ax.plot(*NEUTRAL_CURVE.T, color="0.85", lw=1)                # the neutral shape
        moving.append((ax.fill([], [], color=LIP_COLOUR, animated=True)[0],
                       ax.fill([], [], color=OPENING_COLOUR, animated=True)[0],
                       ax.plot([], [], lw=1.5, color="firebrick", animated=True)[0]))
        ax.set_title(label, fontsize=9)
    cursor = None
    if wave is not None:
        wave.fill_between(*waveform_envelope(*wav, start, end), lw=0.4, color="0.3")
        wave.set_xlim(start, end)
        wave.set_yticks([])
        wave.set_xlabel("time (s)", fontsize=8)
        cursor = wave.axvline(start, color="firebrick", animated=True)
    fig.tight_layout()
    canvas = fig.canvas
    canvas.draw()                                    # everything but the animated artists
    background = canvas.copy_from_bbox(fig.bbox)
    try:
        for k in range(len(grid)):
            canvas.restore_region(background)
            for (lips, opening, line), (outer, inner) in zip(moving, curves):
                for artist, xy in ((lips, outer[k]), (opening, inner[k])):
                    artist.set_xy(np.nan_to_num(xy) if np.isfinite(xy).all() else
                                  np.zeros((1, 2)))
                    artist.axes.draw_artist(artist)
                line.set_data(outer[k, :, 0], outer[k, :, 1])
                line.axes.draw_artist(line)
            if cursor is not None:
                cursor.set_xdata([grid[k]] * 2)
                wave.draw_artist(cursor)
            yield np.array(canvas.buffer_rgba())
    finally:
        plt.close(fig)


def _save_gif(frames, out: Path, fps: int) -> None:
    """Animated GIF (Pillow) of opaque RGBA frames, looping (as RGB, which Pillow maps to a
    palette better than RGBA)."""
    images = [Image.fromarray(np.ascontiguousarray(f[..., :3]), "RGB") for f in frames]
    images[0].save(out, save_all=True, append_images=images[1:], duration=int(1000 / fps),
                   loop=0)


def ffmpeg() -> str:
    """Path of the ffmpeg binary (imageio-ffmpeg's, or IMAGEIO_FFMPEG_EXE)."""
    return imageio_ffmpeg.get_ffmpeg_exe()


def _save_mp4(frames, out: Path, fps: int, wav, start: float, end: float) -> None:
    """H.264 (yuv420p, for browsers) video of RGBA frames (even width and height), muxed with
    the audio segment [start, end] s of ``wav`` in AAC when given (imageio-ffmpeg's writer,
    fed the frames through a pipe)."""
    frames = iter(frames)
    first = next(frames)
    with tempfile.TemporaryDirectory() as tmp:
        sound = {}
        if wav is not None:
            x, rate = wav
            seg = np.asarray(x)[int(round(start * rate)):int(round(end * rate))]
            audio = Path(tmp) / "audio.wav"
            wavfile.write(audio, int(rate), (np.clip(seg, -1, 1) * 32767).astype(np.int16))
            sound = dict(audio_path=str(audio), audio_codec="aac")
        writer = imageio_ffmpeg.write_frames(
            str(out), (first.shape[1], first.shape[0]), pix_fmt_in="rgba", fps=fps,
            codec="libx264", quality=None, macro_block_size=2, ffmpeg_log_level="error",
            output_params=["-preset", "medium", "-movflags", "+faststart"]
            + (["-b:a", "128k", "-shortest"] if sound else []), **sound)
        try:
            writer.send(None)                                    # start ffmpeg
            writer.send(first)
            for f in frames:
                writer.send(f)
        except (OSError, RuntimeError) as e:
            raise ValueError(f"{out}: ffmpeg could not write the MP4: {e}") from e
        finally:
            writer.close()


def strip(tracks: list[tuple[str, np.ndarray, dict]], out, times: np.ndarray) -> None:
    """Frame strip PNG like the paper's Fig. 3: one row per track, one column per time (s)."""
    fig, axes = plt.subplots(len(tracks), len(times), squeeze=False,
                             figsize=(1.3 * len(times), 0.8 * len(tracks) + 0.4), dpi=100)
    for i, (label, t, faps) in enumerate(tracks):
        outer, inner = mouth({c: np.interp(times, t, v) for c, v in faps.items()})
        for j, ax in enumerate(axes[i]):
            _face_outline(ax)
            ax.plot(*NEUTRAL_CURVE.T, color="0.85", lw=0.8)
            if np.isfinite(outer[j]).all():
                ax.fill(*outer[j].T, color=LIP_COLOUR)
                ax.fill(*inner[j].T, color=OPENING_COLOUR)
            ax.plot(*outer[j].T, color="firebrick", lw=1.2)
            ax.set_aspect("equal")
            ax.set_xlim(-38, 38)
            ax.set_ylim(-56, -14)
            ax.set_xticks([])
            ax.set_yticks([])
            if i == len(tracks) - 1:
                ax.set_xlabel(f"{times[j]:.2f} s", fontsize=7)
        axes[i, 0].set_ylabel(label.replace(" (", "\n("), fontsize=8, rotation=0, ha="right",
                              va="center")
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
