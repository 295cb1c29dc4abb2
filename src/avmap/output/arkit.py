"""ARKit blendshape weights from group-8 FAPs, and Live Link Face's CSV take.

**Calibration** (:func:`calibrate`, written to a model set's ``arkit.json``): per training
speaker, the rest pose (each FAP's mean over its takes' leading pauses, up to 150 ms before
the first speech frame, :func:`leading_pause`, speech by
:func:`avmap.frontend.features.speech_frames`) and three ranges of its speech, each the 99.9th
percentile over speech frames of a displacement d = FAP - rest (FAPU): V, the lower lip's drop
(-d52); W, the corners' horizontal movement (|d53|, |d54|); C, their vertical one (|d59|,
|d60|). The pooled calibration maps synthesised FAPs, which live in the training speakers'
space: the mean rest over all speakers' leading pauses (what the models give in a pause) and
the median of the speakers' ranges.

An input's own leading pause, when it has one, gives its rest pose
(:func:`take_calibration`): the demo's speakers, like real ones, rest in a posture that
varies from take to take (FAP 52 over -60 .. 180 FAPU in pauses), and the models' output in a
pause follows the training takes'.

**Mapping** (:func:`arkit_weights`), with m(x) = max(x, 0), all weights clipped to [0, 1]
(reached only beyond the speakers' 99.9th percentile):

=====================  ====================================================================
JawOpen                m(-d52) / V: the lower lip's drop (jaw and lip move together at the
                       outer lip; group 8 cannot tell them apart)
MouthClose             min(m(d51) / V, JawOpen): the upper lip lowered to meet a lowered
                       lower lip, lips closed with the jaw open; never above JawOpen
MouthRollUpper         m(m(d51) - m(-d52)) / V: the upper lip lowered beyond the lower lip
MouthRollLower         m(d52) / V: the lower lip raised above rest (to the upper teeth)
MouthPressLeft/Right   m(d55 + d57) / V, m(d56 + d58) / V: the lips' side points closer than
                       at rest (FAP 55/56 + = upper lip down, 57/58 + = lower lip up)
MouthUpperUpLeft/Right m(-d55) / V, m(-d56) / V
MouthLowerDownL/R      m(m(-d57) - m(-d52)) / V, m(m(-d58) - m(-d52)) / V: the lower lip's
                       side dropping more than its middle
MouthPucker            r (1 - JawOpen), r = (m(-d53) + m(-d54)) / 2 / W: corners drawn in,
                       lips closed
MouthFunnel            r JawOpen: corners drawn in, lips open
MouthStretchLeft/Right m(d53) / W, m(d54) / W
MouthSmileLeft/Right   m(d59) / C, m(d60) / C
MouthFrownLeft/Right   m(-d59) / C, m(-d60) / C
MouthLeft/Right        m(s) / W, m(-s) / W, s = (d53 - d54) / 2: both corners to one side
=====================  ====================================================================

Left / Right are the subject's sides (FAP 53, 55, 57, 59 are the left ones). Shapes the
outer-lip FAPs cannot show (eyes, brows, cheeks, nose, tongue, JawForward and JawLeft /
Right: group 8 has no depth and no jaw marker; MouthShrug*, MouthDimple*) are 0.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from avmap.frontend import features, windows
from avmap.model import files

#: The calibration's file in a model set.
FILE = "arkit.json"
#: Percentile of a speaker's speech displacements that a range is.
RANGE_PERCENTILE = 99.9
#: The shapes :func:`arkit_weights` computes.
SHAPES = ("JawOpen", "MouthClose", "MouthRollUpper", "MouthRollLower", "MouthPressLeft",
          "MouthPressRight", "MouthUpperUpLeft", "MouthUpperUpRight", "MouthLowerDownLeft",
          "MouthLowerDownRight", "MouthPucker", "MouthFunnel", "MouthStretchLeft",
          "MouthStretchRight", "MouthSmileLeft", "MouthSmileRight", "MouthFrownLeft",
          "MouthFrownRight", "MouthLeft", "MouthRight")
FAP_COLUMNS = tuple(f"fap{n}" for n in range(51, 61))

#: The columns of a Live Link Face CSV take, in the app's order (52 blendshapes, then head and
#: eye rotations: BlendshapeCount 61).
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


#: Frames (10 ms) between the end of a take's leading pause and its first speech frame that
#: the rest pose leaves out (the lips move ahead of the sound).
REST_MARGIN_FRAMES = 15


def leading_pause(speech: np.ndarray) -> np.ndarray:
    """(T,) bool: the frames of a take before its first speech frame, less
    :data:`REST_MARGIN_FRAMES` (none without speech: all frames)."""
    first = int(np.argmax(speech)) if speech.any() else len(speech) + REST_MARGIN_FRAMES
    return np.arange(len(speech)) < first - REST_MARGIN_FRAMES


def speaker_calibration(faps: np.ndarray, columns: list[str], speech: np.ndarray,
                        rest: np.ndarray) -> dict:
    """{"rest": {column: FAPU}, "range": {"V", "W", "C"}, "rest_frames": n} of one speaker's
    valid frames faps (T, F), with ``speech`` (T,) bool its speech frames and ``rest`` (T,)
    bool those of its takes' leading pauses (module docstring); a range whose FAPs are
    missing is 1."""
    rest_rows = faps[rest] if rest.any() else faps[~speech] if (~speech).any() else faps
    pose = dict(zip(columns, rest_rows.mean(0).tolist()))
    moving = faps[speech] if speech.any() else faps
    d = {c: moving[:, k] - pose[c] for k, c in enumerate(columns)}
    pct = lambda parts: (float(max(np.percentile(np.concatenate(parts), RANGE_PERCENTILE),
                                   1e-6)) if parts else 1.0)
    have = lambda *cs: [d[c] for c in cs if c in d]
    return {"rest": pose, "rest_frames": int(len(rest_rows)),
            "range": {"V": pct([np.maximum(-x, 0) for x in have("fap52")]),
                      "W": pct([np.abs(x) for x in have("fap53", "fap54")]),
                      "C": pct([np.abs(x) for x in have("fap59", "fap60")])}}


def calibrate(fs: windows.FrameSet) -> dict:
    """The ARKit calibration of the training frames ``fs`` (augmented copies, which repeat
    their take's lips, left out): {"speakers": {name: :func:`speaker_calibration`},
    "pooled": their rest frames' mean rest and their median ranges}."""
    per = {}
    for utt, source, spk, vis, aud, valid in zip(fs.utterances, fs.sources, fs.speakers,
                                                 fs.visual, fs.audio, fs.valid):
        if source != utt:
            continue
        speech = features.speech_frames(aud[:, 0])
        raw = (vis * fs.visual_std + fs.visual_mean)[valid]
        per.setdefault(spk, []).append((raw, speech[valid], leading_pause(speech)[valid]))
    if not per:
        raise ValueError("no training frames to calibrate the ARKit mapping on")
    speakers = {s: speaker_calibration(np.vstack([t[0] for t in takes]), fs.visual_columns,
                                       np.concatenate([t[1] for t in takes]),
                                       np.concatenate([t[2] for t in takes]))
                for s, takes in sorted(per.items())}
    cals = list(speakers.values())
    weights = np.array([c["rest_frames"] for c in cals], float)
    pooled = {"rest": {col: float(np.average([c["rest"][col] for c in cals], weights=weights))
                       for col in fs.visual_columns},
              "range": {k: float(np.median([c["range"][k] for c in cals]))
                        for k in ("V", "W", "C")}}
    return {"speakers": speakers, "pooled": pooled}


def take_calibration(faps: dict[str, np.ndarray], speech: np.ndarray,
                     calibration: dict) -> dict:
    """``calibration`` with the rest pose of one input: the mean of its FAP streams (column ->
    (T,)) over its leading pause (:func:`leading_pause` of ``speech`` (T,) bool), as a
    capture is calibrated on the neutral face at its start; the calibration's own rest when
    the input starts with speech."""
    pause = leading_pause(np.asarray(speech, bool))
    if not pause.any():
        return calibration
    rest = {c: float(np.mean(np.asarray(v, float)[pause])) for c, v in faps.items()}
    return {"rest": {**calibration["rest"], **rest}, "range": calibration["range"]}


def save(directory, calibration: dict) -> Path:
    """Write ``directory``/arkit.json."""
    path = Path(directory) / FILE
    path.write_text(json.dumps(calibration, indent=1))
    return path


def load(directory) -> dict | None:
    """The pooled calibration of the model set in ``directory``, None without arkit.json."""
    path = Path(directory) / FILE
    if not path.exists():
        return None
    pooled = json.loads(path.read_text()).get("pooled")
    if not isinstance(pooled, dict) or not all(isinstance(pooled.get(k), dict)
                                               for k in ("rest", "range")):
        raise ValueError(f"{path}: no pooled calibration with rest and range")
    files.check_values(path, "pooled rest", pooled["rest"])
    files.check_values(path, "pooled range", pooled["range"], ("V", "W", "C"), positive=True)
    return pooled


def arkit_weights(faps: dict[str, np.ndarray], calibration: dict) -> dict[str, np.ndarray]:
    """ARKit weights in [0, 1]: name -> (T,) for :data:`SHAPES` (module docstring), from FAP
    streams ``faps`` (column -> (T,) FAPU) and a calibration {"rest", "range"}. A shape whose
    FAPs the stream lacks is 0."""
    table = weight_table(faps, calibration)
    return {k: table[:, i] for i, k in enumerate(SHAPES)}


#: The rectified displacements the mapping reads: (name, {FAP: coefficient}); their values
#: are m(sum of coefficient x d), one matrix product and one maximum for all frames.
_TERMS = (("up51", {51: 1}), ("down52", {52: -1}), ("up52", {52: 1}),
          ("pressL", {55: 1, 57: 1}), ("pressR", {56: 1, 58: 1}), ("down55", {55: -1}),
          ("down56", {56: -1}), ("down57", {57: -1}), ("down58", {58: -1}),
          ("up53", {53: 1}), ("up54", {54: 1}), ("down53", {53: -1}), ("down54", {54: -1}),
          ("up59", {59: 1}), ("up60", {60: 1}), ("down59", {59: -1}), ("down60", {60: -1}),
          ("left", {53: 0.5, 54: -0.5}), ("right", {53: -0.5, 54: 0.5}))
_TERM_MATRIX = np.zeros((len(FAP_COLUMNS), len(_TERMS)))
for _j, (_, _coef) in enumerate(_TERMS):
    for _fap, _a in _coef.items():
        _TERM_MATRIX[_fap - 51, _j] = _a
_T = {name: j for j, (name, _) in enumerate(_TERMS)}


def weight_table(faps: dict[str, np.ndarray], calibration: dict) -> np.ndarray:
    """:func:`arkit_weights` as one array (T, len(SHAPES)), columns in :data:`SHAPES` order."""
    n = len(next(iter(faps.values())))
    x = np.zeros((n, len(FAP_COLUMNS)))
    for k, c in enumerate(FAP_COLUMNS):
        if c in faps:
            x[:, k] = faps[c]
    return weight_matrix(x, rest_vector(calibration, [c in faps for c in FAP_COLUMNS]),
                         calibration["range"])


def rest_vector(calibration: dict, present=None) -> np.ndarray:
    """The calibration's rest pose (10,) in :data:`FAP_COLUMNS` order; 0 where ``present``
    (10,) bool says the stream lacks the FAP (its displacement is then 0)."""
    rest = np.array([calibration["rest"].get(c, 0.0) for c in FAP_COLUMNS])
    return rest if present is None else np.where(present, rest, 0.0)


def weight_matrix(x: np.ndarray, rest: np.ndarray, ranges: dict) -> np.ndarray:
    """The weights (T, len(SHAPES)) of FAPs x (T, 10) in :data:`FAP_COLUMNS` order with rest
    pose ``rest`` (10,) and ``ranges`` {"V", "W", "C"}: the mapping of the module docstring
    as one matrix product, one maximum and a few column operations."""
    m = np.maximum(np.nan_to_num(x - rest) @ _TERM_MATRIX, 0.0)            # (T, terms)
    v, w, c = ranges["V"], ranges["W"], ranges["C"]
    down52 = m[:, _T["down52"]]
    jaw = np.minimum(down52 / v, 1.0)
    inward = (m[:, _T["down53"]] + m[:, _T["down54"]]) / (2 * w)
    out = np.empty((len(x), len(SHAPES)))
    out[:, 0] = jaw                                                        # JawOpen
    out[:, 1] = np.minimum(m[:, _T["up51"]] / v, jaw)                      # MouthClose
    out[:, 2] = np.maximum(m[:, _T["up51"]] - down52, 0) / v               # MouthRollUpper
    out[:, 3:10] = m[:, _V_TERMS] / v
    out[:, 8:10] = np.maximum(out[:, 8:10] - (down52 / v)[:, None], 0)    # LowerDown L/R
    out[:, 10] = inward * (1 - jaw)                                        # MouthPucker
    out[:, 11] = inward * jaw                                              # MouthFunnel
    out[:, 12:14] = m[:, _W_TERMS[:2]] / w                                 # Stretch L/R
    out[:, 14:18] = m[:, _C_TERMS] / c                                     # Smile, Frown
    out[:, 18:20] = m[:, _W_TERMS[2:]] / w                                 # MouthLeft/Right
    return np.clip(out, 0.0, 1.0, out=out)


_V_TERMS = [_T[k] for k in ("up52", "pressL", "pressR", "down55", "down56", "down57",
                            "down58")]
_W_TERMS = [_T[k] for k in ("up53", "up54", "left", "right")]
_C_TERMS = [_T[k] for k in ("up59", "up60", "down59", "down60")]


def live_link_timecode(frame: int, fps: int) -> str:
    """Timecode HH:MM:SS:FF.mmm of a frame counted from 0 at ``fps``, as Live Link Face writes
    it (FF the frame within the second, .mmm its sub-frame part: 0 here)."""
    seconds, ff = divmod(int(frame), int(fps))
    hh, rest = divmod(seconds, 3600)
    mm, ss = divmod(rest, 60)
    return f"{hh:02d}:{mm:02d}:{ss:02d}:{ff:02d}.000"


def write_live_link_csv(path, weights, fps: int) -> int:
    """Write blendshape weights (name -> (T,), sampled at ``fps``; or consecutive blocks of
    them, an iterable of such dicts) as a Live Link Face CSV take: Timecode, BlendshapeCount
    (61), the 61 columns with 10 decimals as the app writes them; missing ones 0. Returns T."""
    blocks = [weights] if isinstance(weights, dict) else weights
    zeros, n = f"{0:.10f}", 0
    with open(path, "w") as out:                  # a line at a time: long takes stay small
        out.write(",".join(("Timecode", "BlendshapeCount") + LIVE_LINK_COLUMNS) + "\n")
        for block in blocks:
            for t in range(len(next(iter(block.values())))):
                values = [f"{block[c][t]:.10f}" if c in block else zeros
                          for c in LIVE_LINK_COLUMNS]
                out.write(",".join([live_link_timecode(n, fps), str(len(LIVE_LINK_COLUMNS))]
                                   + values) + "\n")
                n += 1
    return n
