"""Exports for animation tools: Rhubarb Lip Sync mouth cues and ARKit-style blendshape curves.

Both are derived from synthesised group-8 FAP streams (FAPU, 100 fps) by documented rules
calibrated on the demo face (:mod:`avmap.demo.face`, :mod:`avmap.demo.articulation`); both are
language-independent: avmap listens to the audio, it does not recognise words.

**Rhubarb cues.** Each Rhubarb mouth shape has a prototype: the FAPs of the demo face at the
articulatory target of the phoneme class the shape stands for (A: bilabial closure /p b m/,
B: coronal consonants, C: mid vowels /E/, D: open vowels /a/, E: rounded mid vowels /O/,
F: rounded close vowels /u w/, G: labiodental /f v/). A speech frame takes the shape whose
prototype is nearest (Euclidean, in FAPU, over the FAPs the stream has); a frame the audio
says is silent (:func:`avmap.frontend.features.speech_frames`) is X (the idle mouth; A when X is not
among the extended shapes). H (tongue behind the teeth) needs the tongue, which outer-lip
FAPs do not show: never produced. Without G among the extended shapes, /f v/ frames take the
nearest basic shape (A: the raised lower lip).
Cues shorter than ``min_cue_s`` are merged into their longer neighbour.

**ARKit weights.** Each blendshape has an extreme: a displacement of the outer-lip FDPs of
the demo face (mm, amounts from the articulation model's targets, :data:`ARKIT_EXTREMES`),
turned into FAPs. A frame's weights are the non-negative least-squares combination of the
extremes that best reproduces its FAPs, clipped to 0..1. Blendshapes the outer-lip FAPs cannot
show (eyes, brows, cheeks, tongue, mouthRoll*, mouthShrug*, mouthLeft / Right, jaw sideways)
are 0.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.optimize import nnls

from avmap.demo import articulation, face
from avmap.frontend import fap

#: Rhubarb shape -> the articulatory class whose demo-face target is its prototype.
RHUBARB_CLASSES = {"A": "bilabial", "B": "coronal", "C": "mid", "D": "open", "E": "round_mid",
                   "F": "round_close", "G": "labiodental"}
#: Shortest cue (s) written; shorter ones merge into a neighbour (Rhubarb's own are >= 0.04 s).
MIN_CUE_S = 0.06

_LIPS = face.OUTER_LIP
_NEUTRAL = {n: np.asarray(face.NEUTRAL[n], float) for n in _LIPS}
_UNITS = fap.fapu(_NEUTRAL, mns_mm=float(face.NEUTRAL["9.15"][1] - face.NEUTRAL["2.2"][1]))
FAP_COLUMNS = tuple(f.column for f in fap.GROUP8)


def _faps_of(displacement: dict[str, tuple]) -> np.ndarray:
    """FAPs (10,) in the demo face's FAPU of outer-lip FDP displacements (name -> dx, dy mm)."""
    pos = {n: (_NEUTRAL[n] + np.r_[displacement.get(n, (0.0, 0.0)), 0.0])[None] for n in _LIPS}
    f = fap.faps_from_positions(pos, _NEUTRAL, _UNITS)
    return np.array([f[c][0] for c in FAP_COLUMNS])


def _class_prototype(cls: str) -> np.ndarray:
    """FAPs (10,) of the demo face at the target of articulatory class ``cls``."""
    target, _ = articulation.class_targets(cls, independent=True)
    moved = face.marker_positions(list(_LIPS), target[None])[0]
    return _faps_of({n: tuple(moved[i, :2] - _NEUTRAL[n][:2]) for i, n in enumerate(_LIPS)})


#: Prototype FAPs (10,) of every Rhubarb shape A-G.
RHUBARB_PROTOTYPES = {s: _class_prototype(c) for s, c in RHUBARB_CLASSES.items()}


def mouth_cues(faps: dict[str, np.ndarray], speech: np.ndarray, extended: str = "X",
               step_s: float = 0.01, min_cue_s: float = MIN_CUE_S) -> list[tuple]:
    """Rhubarb mouth cues [(start s, end s, shape)] of FAP streams sampled every ``step_s``.

    faps: column ("fap51" ...) -> (T,) FAPU; speech: (T,) bool, frames the audio says hold
    speech; extended: the extended shapes allowed, as Rhubarb's ``--extendedShapes`` ("GHX",
    "GX", "X", "" ...). Frame t covers [t step_s, (t + 1) step_s).
    """
    cols = [c for c in FAP_COLUMNS if c in faps]
    if not cols:
        raise ValueError("mouth cues need some of the FAPs 51-60")
    x = np.column_stack([np.asarray(faps[c], float) for c in cols])
    keep = [FAP_COLUMNS.index(c) for c in cols]
    shapes = [s for s in RHUBARB_PROTOTYPES if s != "G" or "G" in extended]
    proto = np.stack([RHUBARB_PROTOTYPES[s][keep] for s in shapes])
    nearest = np.array(shapes)[((x[:, None] - proto[None]) ** 2).sum(-1).argmin(1)]
    rest = "X" if "X" in extended else "A"
    labels = np.where(np.asarray(speech, bool), nearest, rest)
    cues = _runs(labels, step_s)
    return _merge_short(cues, min_cue_s)


def _runs(labels: np.ndarray, step_s: float) -> list[list]:
    """[start, end, label] of each run of equal labels, times in s."""
    edges = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    starts = np.r_[0, edges]
    ends = np.r_[edges, len(labels)]
    return [[a * step_s, b * step_s, str(labels[a])] for a, b in zip(starts, ends)]


def _merge_short(cues: list[list], min_s: float) -> list[tuple]:
    """Merge every cue shorter than ``min_s`` into its longer neighbour, shortest first;
    neighbours that end up with one shape join."""
    cues = [list(c) for c in cues]
    while len(cues) > 1:
        lengths = [c[1] - c[0] for c in cues]
        i = int(np.argmin(lengths))
        if lengths[i] >= min_s - 1e-9:
            break
        left = lengths[i - 1] if i > 0 else -1.0
        right = lengths[i + 1] if i + 1 < len(cues) else -1.0
        j = i - 1 if left >= right else i + 1
        cues[j][0], cues[j][1] = min(cues[j][0], cues[i][0]), max(cues[j][1], cues[i][1])
        del cues[i]
        joined = [cues[0]]
        for c in cues[1:]:
            if c[2] == joined[-1][2]:
                joined[-1][1] = c[1]
            else:
                joined.append(c)
        cues = joined
    return [(round(a, 2), round(b, 2), s) for a, b, s in cues]


def write_rhubarb(path, cues: list[tuple], duration: float, sound_file: str = "",
                  extended: str = "X") -> None:
    """Write cues in Rhubarb's TSV (``path`` .tsv / .txt) or JSON (.json) layout.

    TSV: one "start<TAB>shape" line per cue, then the end of the recording with a closed
    mouth (X, or A without X), as Rhubarb writes it. JSON: {"metadata": {"soundFile",
    "duration"}, "mouthCues": [{"start", "end", "value"}]}. Times in s, 2 decimals.
    """
    path = Path(path)
    end = np.floor(duration * 100) / 100
    if path.suffix.lower() == ".json":
        rows = ",\n".join(f'    {{ "start": {a:.2f}, "end": {b:.2f}, "value": "{s}" }}'
                          for a, b, s in cues)
        path.write_text('{\n  "metadata": {\n    "soundFile": ' + json.dumps(sound_file)
                        + f',\n    "duration": {end:.2f}\n  }},\n  "mouthCues": [\n{rows}\n'
                        "  ]\n}\n")
        return
    lines = [f"{a:.2f}\t{s}" for a, _, s in cues]
    lines.append(f"{end:.2f}\t{'X' if 'X' in extended else 'A'}")
    path.write_text("\n".join(lines) + "\n")


def read_rhubarb_tsv(path) -> list[tuple[float, str]]:
    """(time s, shape) lines of a Rhubarb TSV file."""
    out = []
    for line in Path(path).read_text().splitlines():
        t, s = line.split("\t")
        out.append((float(t), s))
    return out


# ---------------------------------------------------------------- ARKit

#: Displacement amounts (mm) from the demo articulation model's class targets.
_OPEN, _SPREAD, _ROUND, _CORNER = 12.0, 4.0, 6.0, 2.5
_RAISE, _PRESS = 2.2, 1.0

#: Each blendshape's extreme (weight 1): outer-lip FDP -> (dx, dy) mm on the demo face (x to
#: the subject's left, y up). Left / Right are the subject's sides.
ARKIT_EXTREMES = {
    "JawOpen": {"8.2": (0, -_OPEN), "8.7": (0, -_OPEN * 6 / 7), "8.8": (0, -_OPEN * 6 / 7),
                "8.3": (0, -_OPEN / 2), "8.4": (0, -_OPEN / 2)},
    "MouthClose": {"8.1": (0, -_PRESS), "8.2": (0, _PRESS)},
    "MouthFunnel": {"8.3": (-_ROUND / 2, 0), "8.4": (_ROUND / 2, 0), "8.1": (0, _RAISE),
                    "8.2": (0, -_RAISE)},
    "MouthPucker": {"8.3": (-_ROUND, 0), "8.4": (_ROUND, 0)},
    "MouthSmileLeft": {"8.3": (_SPREAD / 2, _CORNER)},
    "MouthSmileRight": {"8.4": (-_SPREAD / 2, _CORNER)},
    "MouthStretchLeft": {"8.3": (_SPREAD, -_PRESS)},
    "MouthStretchRight": {"8.4": (-_SPREAD, -_PRESS)},
    "MouthUpperUpLeft": {"8.5": (0, _RAISE)},
    "MouthUpperUpRight": {"8.6": (0, _RAISE)},
    "MouthLowerDownLeft": {"8.7": (0, -_RAISE)},
    "MouthLowerDownRight": {"8.8": (0, -_RAISE)},
    "MouthPressLeft": {"8.5": (0, -_PRESS), "8.7": (0, _PRESS)},
    "MouthPressRight": {"8.6": (0, -_PRESS), "8.8": (0, _PRESS)},
}

#: The columns of a Live Link Face CSV take, in the app's order (52 blendshapes, then head and
#: eye rotations: BlendShapeCount 61).
LIVE_LINK_COLUMNS = (
    "EyeBlinkLeft", "EyeLookDownLeft", "EyeLookInLeft", "EyeLookOutLeft", "EyeLookUpLeft",
    "EyeSquintLeft", "EyeWideLeft", "EyeBlinkRight", "EyeLookDownRight", "EyeLookInRight",
    "EyeLookOutRight", "EyeLookUpRight", "EyeSquintRight", "EyeWideRight", "JawForward",
    "JawRight", "JawLeft", "JawOpen", "MouthClose", "MouthFunnel", "MouthPucker", "MouthRight",
    "MouthLeft", "MouthSmileLeft", "MouthSmileRight", "MouthFrownLeft", "MouthFrownRight",
    "MouthDimpleLeft", "MouthDimpleRight", "MouthStretchLeft", "MouthStretchRight",
    "MouthRollLower", "MouthRollUpper", "MouthShrugLower", "MouthShrugUpper", "MouthPressLeft",
    "MouthPressRight", "MouthLowerDownLeft", "MouthLowerDownRight", "MouthUpperUpLeft",
    "MouthUpperUpRight", "BrowDownLeft", "BrowDownRight", "BrowInnerUp", "BrowOuterUpLeft",
    "BrowOuterUpRight", "CheekPuff", "CheekSquintLeft", "CheekSquintRight", "NoseSneerLeft",
    "NoseSneerRight", "TongueOut", "HeadYaw", "HeadPitch", "HeadRoll", "LeftEyeYaw",
    "LeftEyePitch", "LeftEyeRoll", "RightEyeYaw", "RightEyePitch", "RightEyeRoll")

#: Extreme FAPs (n_shapes, 10) in the demo face's FAPU, rows in ARKIT_EXTREMES order.
ARKIT_BASIS = np.stack([_faps_of(d) for d in ARKIT_EXTREMES.values()])


def arkit_weights(faps: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """ARKit blendshape weights in 0..1 per frame: name -> (T,), for :data:`ARKIT_EXTREMES`.

    faps: column -> (T,) FAPU. Per frame, non-negative least squares of the frame's FAPs on
    the extremes' FAPs (over the FAPs the stream has), clipped to 1.
    """
    cols = [c for c in FAP_COLUMNS if c in faps]
    if not cols:
        raise ValueError("blendshape weights need some of the FAPs 51-60")
    keep = [FAP_COLUMNS.index(c) for c in cols]
    basis = ARKIT_BASIS[:, keep].T                                       # (F, n_shapes)
    x = np.nan_to_num(np.column_stack([np.asarray(faps[c], float) for c in cols]))
    w = np.array([nnls(basis, row)[0] for row in x]).reshape(len(x), len(ARKIT_EXTREMES))
    return {name: np.clip(w[:, i], 0.0, 1.0) for i, name in enumerate(ARKIT_EXTREMES)}


def live_link_timecode(frame: int, fps: int) -> str:
    """Timecode HH:MM:SS:FF.mmm of a frame counted from 0 at ``fps``, as Live Link Face writes
    it (FF the frame within the second, .mmm its sub-frame part: 0 here)."""
    seconds, ff = divmod(int(frame), int(fps))
    hh, rest = divmod(seconds, 3600)
    mm, ss = divmod(rest, 60)
    return f"{hh:02d}:{mm:02d}:{ss:02d}:{ff:02d}.000"


def write_live_link_csv(path, weights: dict[str, np.ndarray], fps: int) -> int:
    """Write blendshape weights (name -> (T,), sampled at ``fps``) as a Live Link Face CSV
    take: Timecode, BlendShapeCount (61), the 61 columns; missing ones 0. Returns T."""
    n = len(next(iter(weights.values())))
    lines = [",".join(("Timecode", "BlendShapeCount") + LIVE_LINK_COLUMNS)]
    for t in range(n):
        values = [f"{weights[c][t]:.6f}" if c in weights else "0" for c in LIVE_LINK_COLUMNS]
        lines.append(",".join([live_link_timecode(t, fps), str(len(LIVE_LINK_COLUMNS))]
                              + values))
    Path(path).write_text("\n".join(lines) + "\n")
    return n
