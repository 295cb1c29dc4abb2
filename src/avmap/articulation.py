"""A coarticulated articulatory model of the lips driven by phoneme timings.

Five articulatory parameters, all in millimetres:

- ``aperture``: outer-lip vertical opening beyond the relaxed closed lips (negative = pressed);
- ``jaw``: jaw drop measured at the chin;
- ``spread``: horizontal displacement of each lip corner (positive wider, negative narrower by
  rounding);
- ``protrusion``: forward movement of the lips (toward the viewer);
- ``corner``: vertical raise of the lip corners.

Each phoneme has a target per parameter and a dominance function (Cohen & Massaro, 1993)
``D(t) = alpha * exp(-theta * |tau| ** c)``, with a smaller ``theta`` before the segment's centre
(anticipation) than after (carry-over). The parameter track is the dominance-weighted mean of
the targets. The articulatory centres lead the acoustic centres by ``lead_s``, so lips move
before the sound, as real lips do.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PARAMS = ("aperture", "jaw", "spread", "protrusion", "corner")

#: Phoneme classes: (target per PARAMS, dominance alpha per PARAMS, theta_before, theta_after).
_CLASSES = {
    "neutral": ((0.0, 0.0, 0.0, 0.0, 0.0), (2.0, 2.0, 2.0, 2.0, 2.0), 25.0, 25.0),
    "bilabial": ((-1.0, 2.0, 0.0, 0.5, 0.0), (8.0, 1.0, 0.4, 0.6, 0.4), 30.0, 30.0),
    "labiodental": ((1.5, 3.0, 0.0, -0.5, 0.3), (4.0, 1.0, 0.4, 0.6, 0.4), 25.0, 25.0),
    "open": ((14.0, 12.0, 1.0, 0.0, 0.6), (1.0, 1.0, 0.6, 0.4, 0.5), 14.0, 16.0),
    "mid": ((8.5, 7.0, 1.5, 0.0, 0.6), (0.9, 0.9, 0.6, 0.4, 0.5), 14.0, 16.0),
    "schwa": ((5.5, 4.5, 0.0, 0.0, 0.0), (0.5, 0.5, 0.3, 0.3, 0.3), 16.0, 18.0),
    "spread": ((4.0, 3.0, 4.0, -0.5, 2.5), (0.9, 0.8, 1.0, 0.7, 0.9), 14.0, 16.0),
    "round_close": ((3.0, 3.0, -6.0, 5.0, -0.5), (1.0, 0.8, 1.5, 1.5, 0.6), 10.0, 14.0),
    "round_mid": ((9.0, 8.0, -4.0, 3.5, 0.0), (1.0, 0.9, 1.2, 1.2, 0.6), 11.0, 14.0),
    "postalveolar": ((4.0, 3.0, -2.0, 3.5, 0.0), (0.7, 0.6, 0.8, 1.0, 0.5), 16.0, 18.0),
    "coronal": ((3.0, 3.0, 0.5, 0.0, 0.0), (0.25, 0.4, 0.15, 0.15, 0.15), 20.0, 20.0),
    "dorsal": ((5.0, 4.0, 0.0, 0.0, 0.0), (0.2, 0.3, 0.1, 0.1, 0.1), 20.0, 20.0),
}

_PHONEME_CLASS = {
    **dict.fromkeys(["p", "b", "m"], "bilabial"),
    **dict.fromkeys(["f", "v"], "labiodental"),
    **dict.fromkeys(["a", "A:", "aa", "a#", "A", "{", "aI", "aU", "V", "A@", "aI@", "aU@"],
                    "open"),
    **dict.fromkeys(["E", "e", "e@", "3:", "3", "eI"], "mid"),
    **dict.fromkeys(["@", "@L", "@5", "I2"], "schwa"),
    **dict.fromkeys(["i:", "i", "I", "i@", "I@", "j"], "spread"),
    **dict.fromkeys(["u:", "U", "w", "U@", "u"], "round_close"),
    **dict.fromkeys(["O:", "O", "o", "oU", "0", "OI", "O@", "o@"], "round_mid"),
    **dict.fromkeys(["S", "Z", "tS", "dZ", "r"], "postalveolar"),
    **dict.fromkeys(["t", "d", "n", "s", "z", "l", "T", "D", "t#", "d#", "n-", "l-"], "coronal"),
    **dict.fromkeys(["k", "g", "N", "h", "x", "?"], "dorsal"),
    **dict.fromkeys(["_", "_:", "_!", "_|", "||", "|"], "neutral"),
}

#: Exponent c of the dominance functions.
DOMINANCE_EXPONENT = 1.0


def phoneme_class(name: str) -> str:
    """Articulatory class of an espeak phoneme name (stress marks removed)."""
    if name in _PHONEME_CLASS:
        return _PHONEME_CLASS[name]
    for n in (2, 1):
        if name[:n] in _PHONEME_CLASS:
            return _PHONEME_CLASS[name[:n]]
    return "coronal"


@dataclass
class Segment:
    """One phoneme (or silence) segment: name, acoustic start and end in seconds."""

    name: str
    start: float
    end: float


def segments_from_events(phonemes: list[tuple[str, float]], speech_end: float,
                         lead_in: float, total: float) -> list[Segment]:
    """Segments of one utterance, with neutral silence before ``lead_in`` and after the speech.

    phonemes: (name, start in s relative to the speech start); speech_end: duration of the
    speech in s; lead_in: leading silence in s; total: utterance duration in s.
    """
    segs = [Segment("_", 0.0, lead_in)]
    for i, (name, t0) in enumerate(phonemes):
        t1 = phonemes[i + 1][1] if i + 1 < len(phonemes) else speech_end
        if t1 > t0:
            segs.append(Segment(name, lead_in + t0, lead_in + t1))
    segs.append(Segment("_", lead_in + speech_end, total))
    return segs


def lip_parameters(segments: list[Segment], times: np.ndarray, lead_s: float = 0.04,
                   target_scale: np.ndarray | None = None) -> np.ndarray:
    """Articulatory parameter tracks at ``times`` (s), shape (len(times), len(PARAMS)), in mm.

    lead_s: how far (s) the articulatory centre of each segment precedes its acoustic centre.
    target_scale: per-parameter gain on the targets (shape (len(PARAMS),)), for the
    repetition-to-repetition variability of articulation.
    """
    times = np.asarray(times, dtype=float)
    scale = np.ones(len(PARAMS)) if target_scale is None else np.asarray(target_scale)
    num = np.zeros((len(times), len(PARAMS)))
    den = np.zeros((len(times), len(PARAMS)))
    for seg in segments:
        target, alpha, th_before, th_after = _CLASSES[phoneme_class(seg.name)]
        silence = phoneme_class(seg.name) == "neutral"
        centre = 0.5 * (seg.start + seg.end) - (0.0 if silence else lead_s)
        half = 0.5 * (seg.end - seg.start)
        tau = times - centre
        # Silence dominates its whole extent; a phoneme dominates around its centre.
        dist = np.maximum(np.abs(tau) - (half if silence else 0.0), 0.0)
        theta = np.where(tau < 0, th_before, th_after)
        d = np.exp(-theta * dist ** DOMINANCE_EXPONENT)[:, None] * np.asarray(alpha)[None, :]
        num += d * (np.asarray(target) * (1.0 if silence else scale))[None, :]
        den += d
    return num / np.maximum(den, 1e-300)
