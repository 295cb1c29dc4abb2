"""Rhubarb Lip Sync mouth cues: from per-frame shapes to cues, and Rhubarb's four file formats.

**Shapes per frame** come from the model set's shape classifier
(:mod:`avmap.model.mouth_shapes`, trained on phone alignments) or, for a model set without one,
from the FAPs (:func:`prototype_shapes`: the nearest of the demo face's class targets).

**Cues** (:func:`cues_from_frames`) follow the steps of Rhubarb's ``mouthAnimation.cpp`` on the
frames' shape runs, in centiseconds: runs shorter than :data:`MIN_SHAPE_CS` (Rhubarb's
``minShapeDuration``, 7 cs) merge into their longer neighbour; an idle X between two shapes is a
pause (``pauseAnimation.cpp``): under 12 cs it holds the previous shape, up to 35 cs it relaxes
it (:data:`RELAXED`, not to the next shape), longer ones stay X; tweens are inserted between
the pairs of ``tweening.cpp`` (:data:`TWEENS`, 4-8 cs); last, shapes outside the requested
extended set become their basic shape (G -> A, H -> C, X -> A, ``targetShapeSet.cpp``). The
cues cover the whole recording: the last ends at its duration, truncated to cs as Rhubarb's.

**Files** (:func:`write_cues`) are written as Rhubarb 1.14's exporters write them: TSV (start,
shape; then the end with a closed mouth), JSON and XML (soundFile: the absolute path of the
input, duration, cues with start / end) and Moho's DAT (``MohoSwitch1``; frame numbers
``1 + int(fps x start)`` at ``--datFrameRate``, optional Preston Blair names).
"""
from __future__ import annotations

import heapq
import json
import os
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np

from avmap.face import articulation, markers
from avmap.frontend import fap, windows
from avmap.frontend.phones import SHAPES
from avmap.model import mouth_shapes

#: The formats of Rhubarb's ``-f`` / ``--exportFormat``.
FORMATS = ("tsv", "json", "xml", "dat")
#: Rhubarb's basic shapes (always allowed) and each extended shape's basic stand-in.
BASIC = ("A", "B", "C", "D", "E", "F")
BASIC_OF = {"G": "A", "H": "C", "X": "A"}
#: Rhubarb's ``relax``: the shape a mouth relaxes to in a short pause.
RELAXED = {"A": "A", "B": "B", "C": "B", "D": "C", "E": "C", "F": "B", "G": "X", "H": "B",
           "X": "X"}
#: Rhubarb's ``getTween``: (from, to) -> (in-between shape, timing).
TWEENS = {("D", "A"): ("C", "early"), ("D", "B"): ("C", "centred"),
          ("D", "G"): ("C", "early"), ("D", "X"): ("C", "late"),
          ("C", "F"): ("E", "centred"), ("F", "C"): ("E", "centred"),
          ("D", "F"): ("E", "centred"), ("H", "F"): ("E", "late"), ("F", "H"): ("E", "early")}
#: Shortest shape (cs) of Rhubarb's timing optimisation, shortest and longest tween (cs) and
#: the pause lengths (cs) below which the previous shape is held / relaxed.
MIN_SHAPE_CS = 7
TWEEN_CS = (4, 8)
HOLD_PAUSE_CS, RELAX_PAUSE_CS = 12, 35
#: Moho DAT names of the Preston Blair set (``--datUsePrestonBlair``).
PRESTON_BLAIR = {"A": "MBP", "B": "etc", "C": "E", "D": "AI", "E": "O", "F": "U", "G": "FV",
                 "H": "L", "X": "rest"}
#: The version of Rhubarb Lip Sync whose command line and formats avmap's follow.
RHUBARB_VERSION = "1.14.0"

Cue = tuple[int, int, str]          # (start cs, end cs, shape)
_QUOTES = {'"': "&quot;", "'": "&apos;"}      # escaped in XML text as Boost's writer does


def extended_shapes(text: str) -> str:
    """The extended shapes of an ``--extendedShapes`` value, as Rhubarb reads it: letters in
    any case and order, basic shapes (A-F) allowed and ignored; e.g. "xagh" -> "GHX". A letter
    that is no shape is an error naming it."""
    letters = set(text.upper())
    bad = sorted(letters - set(SHAPES))
    if bad:
        raise ValueError(f"--extendedShapes {text!r}: {', '.join(bad)} is not a shape "
                         "(A-F are always used; the extended ones are G, H, X)")
    return "".join(s for s in SHAPES[6:] if s in letters)


def target_set(extended: str) -> set[str]:
    """The shapes allowed by ``--extendedShapes`` (e.g. "GHX", :func:`extended_shapes`): the
    basic six plus those."""
    return set(BASIC) | set(extended_shapes(extended))


def to_target(shape: str, allowed: set[str]) -> str:
    """``shape``, or its basic stand-in when ``allowed`` lacks it."""
    return shape if shape in allowed else BASIC_OF[shape]


def cues_from_frames(labels, duration_s: float, extended: str = "GHX",
                     step_s: float = 0.01) -> list[Cue]:
    """Rhubarb cues [(start cs, end cs, shape)] of per-frame shapes ``labels`` (T,) sampled
    every ``step_s`` (frame t covers [t, t + 1) steps), for a recording of ``duration_s``."""
    end = int(np.floor(duration_s * 100 + 1e-6))
    labels = np.asarray(labels).astype(str)
    if end <= 0 or not len(labels):
        return [(0, 0, to_target("X", target_set(extended)))]
    cs = np.minimum((np.arange(len(labels)) * step_s * 100).round().astype(int), end)
    runs = [[int(cs[a]), int(cs[b]) if b < len(cs) else end, str(labels[a])]
            for a, b in zip(*_run_bounds(labels))]
    runs = [r for r in runs if r[1] > r[0]]
    if runs:
        runs[-1][1] = end
    else:
        runs = [[0, end, "X"]]
    runs = _merge_short(runs, MIN_SHAPE_CS)
    runs = _pauses(runs)
    runs = _tweens(runs)
    allowed = target_set(extended)
    return _join([(a, b, to_target(s, allowed)) for a, b, s in runs])


def _run_bounds(labels: np.ndarray):
    """(starts, ends) frame indices of the runs of equal labels."""
    edges = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    return np.r_[0, edges], np.r_[edges, len(labels)]


def _join(cues) -> list:
    """Neighbouring cues of one shape joined."""
    out = []
    for a, b, s in cues:
        if out and out[-1][2] == s:
            out[-1] = (out[-1][0], b, s)
        else:
            out.append((a, b, s))
    return [tuple(c) for c in out]


def _merge_short(runs: list[list], min_cs: int) -> list[list]:
    """Merge every run shorter than ``min_cs`` into its longer neighbour (the earlier one on a
    tie), shortest first (the earliest of equals), joining runs of one shape that meet: a heap
    of the runs by (length, start) over a linked list, O(R log R) in R runs."""
    runs = [list(r) for r in _join(runs)]
    n = len(runs)
    prev, nxt = list(range(-1, n - 1)), list(range(1, n + 1))
    nxt[-1:] = [-1]
    alive, count = [True] * n, n
    heap = [(b - a, a, i) for i, (a, b, _) in enumerate(runs)]
    heapq.heapify(heap)

    def length(i):
        return runs[i][1] - runs[i][0] if i >= 0 else -1

    def absorb(j, i):                            # run i, a neighbour of j, into j
        nonlocal count
        runs[j][0], runs[j][1] = min(runs[j][0], runs[i][0]), max(runs[j][1], runs[i][1])
        if prev[i] >= 0:
            nxt[prev[i]] = nxt[i]
        if nxt[i] >= 0:
            prev[nxt[i]] = prev[i]
        alive[i], count = False, count - 1

    while count > 1 and heap:
        size, start, i = heapq.heappop(heap)
        if not alive[i] or (size, start) != (length(i), runs[i][0]):
            continue                             # an entry of a run since merged or grown
        if size >= min_cs:
            break
        left, right = prev[i], nxt[i]
        j = left if length(left) >= length(right) else right
        absorb(j, i)
        k = nxt[j] if j == left else prev[j]     # the run now meeting j where i was
        if k >= 0 and runs[k][2] == runs[j][2]:
            absorb(j, k)
        heapq.heappush(heap, (length(j), runs[j][0], j))
    return [r for r, keep in zip(runs, alive) if keep]


def _pauses(runs: list[list]) -> list[tuple]:
    """Rhubarb's pause shapes for every X between two other shapes."""
    out = [tuple(r) for r in runs]
    for i in range(1, len(runs) - 1):
        a, b, s = runs[i]
        if s != "X":
            continue
        prev, nxt = runs[i - 1][2], runs[i + 1][2]
        if b - a < HOLD_PAUSE_CS:
            out[i] = (a, b, prev)
        elif b - a <= RELAX_PAUSE_CS:
            shape, relaxed = prev, RELAXED[prev]
            while relaxed == nxt and relaxed != shape:
                shape, relaxed = relaxed, RELAXED[relaxed]
            out[i] = (a, b, relaxed if relaxed != nxt else "X")
    return _join(out)


def _tweens(runs: list[tuple]) -> list[tuple]:
    """Rhubarb's in-between shapes inserted between the pairs of :data:`TWEENS`."""
    cues = [list(r) for r in runs]
    lo, hi = TWEEN_CS
    for i in range(len(runs) - 1):
        (a1, b1, s1), (a2, b2, s2) = runs[i], runs[i + 1]
        if (s1, s2) not in TWEENS:
            continue
        shape, timing = TWEENS[(s1, s2)]
        if timing == "early":
            length = min((b1 - a1) // 3, hi)
            start = b1 - length
        elif timing == "centred":
            length = min((b1 - a1) // 4, (b2 - a2) // 4, hi)
            start = b1 - length // 2
        else:
            length = min((b2 - a2) // 3, hi)
            start = a2
        if length < lo:
            continue
        cues.append([start, start + length, shape, "tween"])
    return _overlay(cues)


def _overlay(cues: list[list]) -> list[tuple]:
    """Runs with the tweens (4-element entries) laid over them, as a joined timeline."""
    end = max(c[1] for c in cues)
    timeline = np.empty(end, dtype="<U1")
    for c in cues:
        if len(c) == 3:
            timeline[c[0]:c[1]] = c[2]
    for c in cues:
        if len(c) == 4:
            timeline[c[0]:c[1]] = c[2]
    starts, ends = _run_bounds(timeline)
    return [(int(a), int(b), str(timeline[a])) for a, b in zip(starts, ends)]


def frames_of_cues(cues: list[Cue], n_frames: int, step_s: float = 0.01) -> np.ndarray:
    """The shape (n_frames,) of the cue covering each frame's start time; X past the end."""
    t = np.round(np.arange(n_frames) * step_s * 100).astype(int)
    out = np.full(n_frames, "X", dtype="<U1")
    for a, b, s in cues:
        out[(t >= a) & (t < b)] = s
    return out


def write_cues(path, cues: list[Cue], fmt: str, sound_file, extended: str = "GHX",
               dat_frame_rate: float = 24.0, dat_preston_blair: bool = False) -> str:
    """The cues in format ``fmt`` (:data:`FORMATS`), written to ``path`` (None: only
    returned). sound_file: the input recording as given (JSON and XML write its absolute
    path, as Rhubarb does)."""
    if fmt not in FORMATS:
        raise ValueError(f"export format {fmt!r}: not one of {', '.join(FORMATS)}")
    closed = to_target("X", target_set(extended))
    end = cues[-1][1] if cues else 0
    sec = lambda cs: f"{cs / 100:.2f}"
    absolute = os.path.abspath(str(sound_file))
    if fmt == "tsv":
        text = "".join(f"{sec(a)}\t{s}\n" for a, _, s in cues) + f"{sec(end)}\t{closed}\n"
    elif fmt == "json":
        rows = ",\n".join(f'    {{ "start": {sec(a)}, "end": {sec(b)}, "value": "{s}" }}'
                          for a, b, s in cues)
        text = ('{\n  "metadata": {\n    "soundFile": ' + json.dumps(absolute)
                + f',\n    "duration": {sec(end)}\n  }},\n  "mouthCues": [\n{rows}\n  ]\n}}\n')
    elif fmt == "xml":
        rows = "".join(f'    <mouthCue start="{sec(a)}" end="{sec(b)}">{s}</mouthCue>\n'
                       for a, b, s in cues)
        text = ('<?xml version="1.0" encoding="utf-8"?>\n<rhubarbResult>\n  <metadata>\n'
                f"    <soundFile>{escape(absolute, _QUOTES)}</soundFile>\n"
                f"    <duration>{sec(end)}</duration>\n  </metadata>\n  <mouthCues>\n{rows}"
                "  </mouthCues>\n</rhubarbResult>\n")
    else:
        text = _dat(cues, end, closed, dat_frame_rate, dat_preston_blair)
    if path is not None:
        Path(path).write_text(text)
    return text


def _dat(cues, end, closed, fps, preston_blair) -> str:
    """Moho switch data: frame numbers 1 + int(fps x start s), one line per new frame."""
    if not 24.0 <= fps <= 100.0:
        raise ValueError(f"--datFrameRate {fps}: Frame rate must be between 24 and 100 fps.")
    name = (lambda s: PRESTON_BLAIR[s]) if preston_blair else (lambda s: s)
    frame = lambda cs: 1 + int(fps * (cs / 100.0))
    lines, last = ["MohoSwitch1"], 0
    for a, _, s in cues:
        if frame(a) != last:
            lines.append(f"{frame(a)} {name(s)}")
            last = frame(a)
    final = frame(end) + (frame(end) == last)
    lines.append(f"{final} {name(closed)}")
    return "\n".join(lines) + "\n"


def read_cues(path) -> list[tuple[float, float, str]]:
    """[(start s, end s, shape)] of a Rhubarb JSON, XML or TSV file (TSV: each cue ends where
    the next starts; the last line is the end)."""
    path = Path(path)
    text = path.read_text()
    if text.lstrip().startswith("{"):
        return [(c["start"], c["end"], c["value"]) for c in json.loads(text)["mouthCues"]]
    if text.lstrip().startswith("<"):
        import xml.etree.ElementTree as ET

        return [(float(c.get("start")), float(c.get("end")), c.text)
                for c in ET.fromstring(text).iter("mouthCue")]
    rows = [line.split("\t") for line in text.splitlines() if line]
    return [(float(a[0]), float(b[0]), a[1]) for a, b in zip(rows, rows[1:])]


# ---------------------------------------------------------------- shapes per frame

#: Frames whose windows the shape classifier reads at a time (a window of 13 frames of 39
#: features each: 4 kB, 240 MB per 10 minutes of audio at once).
BLOCK_FRAMES = 3000


def classified_shapes(classifier, z: np.ndarray, window: int, progress=None) -> np.ndarray:
    """Per-frame shapes (T,) of standardised audio features z (T, Da) by a shape classifier
    (:class:`avmap.model.mouth_shapes.ShapeClassifier`) reading ``window``-frame windows
    (:func:`stream_shapes` of z; ``progress(share)`` after each block)."""
    done = (lambda n: progress(n / len(z))) if progress is not None else None
    return np.concatenate(list(stream_shapes(classifier, [z], len(z), window, done))
                          or [np.zeros(0, str)])


def stream_shapes(classifier, blocks, total: int, window: int, progress=None):
    """:func:`classified_shapes` of a stream of standardised audio features (consecutive
    blocks (n, Da), ``total`` frames), :data:`BLOCK_FRAMES` frames at a time: consecutive
    shape blocks (m,) (``progress(frames done)`` after each)."""
    half = window // 2
    for a, b, frames in windows.padded_spans(blocks, total, BLOCK_FRAMES, half):
        yield classifier.predict(mouth_shapes.frame_windows(frames, window)[half:-half or None])
        if progress is not None:
            progress(b)


#: Rhubarb shape -> the articulatory class of the demo face whose target is its prototype.
PROTOTYPE_CLASSES = {"A": "bilabial", "B": "coronal", "C": "mid", "D": "open",
                     "E": "round_mid", "F": "round_close", "G": "labiodental"}
_LIPS = markers.OUTER_LIP
_NEUTRAL = {n: np.asarray(markers.NEUTRAL[n], float) for n in _LIPS}
_UNITS = fap.fapu(_NEUTRAL, mns_mm=float(markers.NEUTRAL["9.15"][1] - markers.NEUTRAL["2.2"][1]))
FAP_COLUMNS = tuple(f.column for f in fap.GROUP8)


def _class_prototype(cls: str) -> np.ndarray:
    """FAPs (10,) of the demo face at the target of articulatory class ``cls``."""
    target, _ = articulation.class_targets(cls, independent=True)
    moved = markers.marker_positions(list(_LIPS), target[None])[0]
    pos = {n: moved[i][None] for i, n in enumerate(_LIPS)}
    f = fap.faps_from_positions(pos, _NEUTRAL, _UNITS)
    return np.array([f[c][0] for c in FAP_COLUMNS])


#: Prototype FAPs (10,) of the shapes A-G.
PROTOTYPES = {s: _class_prototype(c) for s, c in PROTOTYPE_CLASSES.items()}


def prototype_shapes(faps: dict[str, np.ndarray], speech: np.ndarray) -> np.ndarray:
    """Per-frame shapes (T,) of FAP streams without a shape classifier: each speech frame the
    shape whose prototype (:data:`PROTOTYPES`) is nearest (Euclidean, FAPU, over the FAPs the
    stream has), X where ``speech`` (T,) bool is False."""
    cols = [c for c in FAP_COLUMNS if c in faps]
    if not cols:
        raise ValueError("mouth shapes from FAPs need some of the FAPs 51-60")
    x = np.column_stack([np.asarray(faps[c], float) for c in cols])
    keep = [FAP_COLUMNS.index(c) for c in cols]
    names = list(PROTOTYPES)
    proto = np.stack([PROTOTYPES[s][keep] for s in names])
    nearest = np.array(names)[((x[:, None] - proto[None]) ** 2).sum(-1).argmin(1)]
    return np.where(np.asarray(speech, bool), nearest, "X")
