"""A coarticulated articulatory model of the lips driven by phoneme timings.

Eight articulators, all in millimetres:

- ``jaw``: jaw drop measured at the chin;
- ``upper``: raise of the upper lip (negative = lowered toward the lower lip);
- ``lower``: drop of the lower lip (negative = raised, pressed against the upper lip);
- ``spread_l`` / ``spread_r``: outward displacement of the left / right lip corner (negative =
  narrower by rounding);
- ``corner_l`` / ``corner_r``: vertical raise of the left / right lip corner;
- ``protrusion``: forward movement of the lips (toward the viewer).

Each phoneme class has a target per articulator and a dominance function (Cohen & Massaro,
1993) ``D(t) = alpha * exp(-theta * |tau| ** c)``, with its own ``theta`` before the segment's
centre (anticipation) and after it (carry-over). A track is the dominance-weighted mean of the
targets. Every segment's articulatory centre leads its acoustic centre by a lead of its own, so
lips move before the sound, as real lips do (in the clean corpus silences have no lead).

The class table is written in five parameters (aperture = vertical opening of the lips, jaw,
spread, protrusion, corner). With ``independent=False`` they map onto the articulators as one
degree of freedom per parameter (upper and lower lip share the opening 3:7, both corners move
alike): the clean demo corpus. With ``independent=True`` the upper lip has its own targets
(lowered for closure, raised for labiodentals, rounding and the flared postalveolars) and only
a small share of the opening, as lip-tracking data show.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PARAMS = ("jaw", "upper", "lower", "spread_l", "spread_r", "corner_l", "corner_r",
          "protrusion")
SIDES = {"spread_l": "spread_r", "corner_l": "corner_r"}

#: Phoneme classes: (target, dominance alpha) per (aperture, jaw, spread, protrusion, corner),
#: theta before and after the centre (1/s), and how far (s) the gesture leads its sound in the
#: realistic corpus (closure and rounding lead more than opening; the lips also head for rest
#: before the sound ends).
_CLASSES = {
    "neutral": ((0.0, 0.0, 0.0, 0.0, 0.0), (2.0, 2.0, 2.0, 2.0, 2.0), 25.0, 25.0, 0.10),
    "bilabial": ((-1.0, 2.0, 0.0, 0.5, 0.0), (8.0, 1.0, 0.4, 0.6, 0.4), 30.0, 30.0, 0.10),
    "labiodental": ((1.5, 3.0, 0.0, -0.5, 0.3), (4.0, 1.0, 0.4, 0.6, 0.4), 25.0, 25.0, 0.09),
    "open": ((14.0, 12.0, 1.0, 0.0, 0.6), (1.0, 1.0, 0.6, 0.4, 0.5), 14.0, 16.0, 0.05),
    "mid": ((8.5, 7.0, 1.5, 0.0, 0.6), (0.9, 0.9, 0.6, 0.4, 0.5), 14.0, 16.0, 0.055),
    "schwa": ((5.5, 4.5, 0.0, 0.0, 0.0), (0.5, 0.5, 0.3, 0.3, 0.3), 16.0, 18.0, 0.05),
    "spread": ((4.0, 3.0, 4.0, -0.5, 2.5), (0.9, 0.8, 1.0, 0.7, 0.9), 14.0, 16.0, 0.10),
    "round_close": ((3.0, 3.0, -6.0, 5.0, -0.5), (1.0, 0.8, 1.5, 1.5, 0.6), 10.0, 14.0, 0.14),
    "round_mid": ((9.0, 8.0, -4.0, 3.5, 0.0), (1.0, 0.9, 1.2, 1.2, 0.6), 11.0, 14.0, 0.13),
    "postalveolar": ((4.0, 3.0, -2.0, 3.5, 0.0), (0.7, 0.6, 0.8, 1.0, 0.5), 16.0, 18.0, 0.09),
    "coronal": ((3.0, 3.0, 0.5, 0.0, 0.0), (0.25, 0.4, 0.15, 0.15, 0.15), 20.0, 20.0, 0.06),
    "dorsal": ((5.0, 4.0, 0.0, 0.0, 0.0), (0.2, 0.3, 0.1, 0.1, 0.1), 20.0, 20.0, 0.06),
}

#: The upper lip's own target (mm of raise) per class, with independent articulators: lowered
#: for closure and stretched over the teeth for open vowels, raised for labiodentals, spread
#: vowels, rounding and the flared postalveolars.
_UPPER_OWN = {"bilabial": -1.0, "labiodental": 1.5, "open": -0.8, "mid": -0.3, "spread": 1.0,
              "round_close": 1.8, "round_mid": 1.0, "postalveolar": 2.2, "coronal": 0.3}
#: The lower lip's own target (mm of drop) per class: raised to the upper teeth for /f v/.
_LOWER_OWN = {"labiodental": -2.3}
#: Share of the lip opening taken by the upper / lower lip.
_OPENING_SHARE = {False: (0.3, 0.7), True: (0.0, 0.85)}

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

#: The phoneme classes, in table order.
CLASSES = tuple(_CLASSES)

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


def class_aperture(cls: str) -> float:
    """The vertical lip opening (mm) of a class's target, before its share-out to the lips."""
    return _CLASSES[cls][0][0]


def class_lead(cls: str) -> float:
    """How far (s) a gesture of class ``cls`` leads its sound in the realistic corpus."""
    return _CLASSES[cls][4]


def class_targets(cls: str, independent: bool) -> tuple[np.ndarray, np.ndarray]:
    """(target (8,) mm, dominance alpha (8,)) of a phoneme class over :data:`PARAMS`."""
    (ap, jaw, spread, prot, corner), (a_ap, a_jaw, a_sp, a_pr, a_co), *_ = _CLASSES[cls]
    up_share, low_share = _OPENING_SHARE[independent]
    upper = up_share * ap + (_UPPER_OWN.get(cls, 0.0) if independent else 0.0)
    lower = low_share * ap + (_LOWER_OWN.get(cls, 0.0) if independent else 0.0)
    target = np.array([jaw, upper, lower, spread, spread, corner, corner, prot])
    alpha = np.array([a_jaw, a_ap, a_ap, a_sp, a_sp, a_co, a_co, a_pr])
    return target, alpha


@dataclass
class Segment:
    """One phoneme (or silence) segment: name, acoustic start and end in seconds."""

    name: str
    start: float
    end: float

    @property
    def silence(self) -> bool:
        return phoneme_class(self.name) == "neutral"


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


def lip_parameters(segments: list[Segment], times: np.ndarray, leads, gains=None,
                   independent: bool = False, rest=None, speed: float = 1.0,
                   offsets: dict | None = None) -> np.ndarray:
    """Articulator tracks at ``times`` (s), shape (len(times), len(PARAMS)), in mm.

    leads: how far (s) the articulatory centre (and extent) of each segment precedes its
    acoustic one, per segment (len(segments),).
    gains: gain on the targets of each phoneme, shape (len(PARAMS),) for all segments or
    (len(segments), len(PARAMS)) per segment (silences keep the neutral target 0).
    independent: the upper lip's own targets (see the module docstring).
    rest: the target of silences (len(PARAMS),) mm, the rest posture of the take (default 0:
    the neutral face, lips closed and relaxed).
    speed: factor on every dominance rate theta (faster, sharper transitions above 1).
    offsets: class -> (len(PARAMS),) mm added to that class's target (a speaker's own way of
    shaping it, :mod:`avmap.demo.speakers`); none by default.
    """
    times = np.asarray(times, dtype=float)
    rest = np.zeros(len(PARAMS)) if rest is None else np.asarray(rest, float)
    leads = np.broadcast_to(np.asarray(leads, float), (len(segments),))
    gains = np.broadcast_to(np.ones(len(PARAMS)) if gains is None else np.asarray(gains, float),
                            (len(segments), len(PARAMS)))
    num = np.zeros((len(times), len(PARAMS)))
    den = np.zeros((len(times), len(PARAMS)))
    for seg, lead, gain in zip(segments, leads, gains):
        cls = phoneme_class(seg.name)
        target, alpha = class_targets(cls, independent)
        if offsets is not None and not seg.silence:
            target = target + offsets[cls]
        _, _, th_before, th_after, _ = _CLASSES[cls]
        centre = 0.5 * (seg.start + seg.end) - lead
        half = 0.5 * (seg.end - seg.start)
        tau = times - centre
        # Silence dominates its whole extent; a phoneme dominates around its centre.
        dist = np.maximum(np.abs(tau) - (half if seg.silence else 0.0), 0.0)
        theta = speed * np.where(tau < 0, th_before, th_after)
        d = np.exp(-theta * dist ** DOMINANCE_EXPONENT)[:, None] * alpha[None, :]
        num += d * (rest if seg.silence else target * gain)[None, :]
        den += d
    return num / np.maximum(den, 1e-300)
