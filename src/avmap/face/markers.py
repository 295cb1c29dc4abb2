"""A synthetic face: 50 markers at MPEG-4 FDPs and how the lip parameters move them.

Neutral positions are in mm in the MPEG-4 neutral-face frame (x to the subject's left, y up,
z toward the viewer, origin near the nose). Each marker moves linearly with the articulatory
articulators of :mod:`avmap.face.articulation` (jaw, upper and lower lip, each corner's spread
and raise, protrusion).
"""
from __future__ import annotations

import numpy as np

from avmap.face.articulation import PARAMS

#: FDP name -> neutral xyz (mm).
NEUTRAL = {
    # head (5): hairline, hair borders, skull top, left ear hair
    "11.1": (0.0, 95.0, 60.0), "11.2": (-55.0, 80.0, 20.0), "11.3": (55.0, 80.0, 20.0),
    "11.4": (0.0, 120.0, 0.0), "11.5": (70.0, 30.0, -30.0),
    "10.9": (72.0, 0.0, -20.0),
    # eyebrows, eye corners
    "4.1": (15.0, 50.0, 75.0), "4.2": (-15.0, 50.0, 75.0), "4.3": (30.0, 55.0, 70.0),
    "4.4": (-30.0, 55.0, 70.0), "4.5": (45.0, 50.0, 55.0), "4.6": (-45.0, 50.0, 55.0),
    "3.7": (45.0, 34.0, 55.0), "3.8": (-45.0, 34.0, 55.0), "3.11": (20.0, 34.0, 60.0),
    "3.12": (-20.0, 34.0, 60.0),
    # nose
    "9.1": (8.0, -8.0, 90.0), "9.2": (-8.0, -8.0, 90.0), "9.3": (0.0, 0.0, 105.0),
    "9.4": (15.0, -8.0, 82.0), "9.5": (-15.0, -8.0, 82.0), "9.15": (0.0, -12.0, 92.0),
    # cheeks
    "5.1": (50.0, -20.0, 45.0), "5.2": (-50.0, -20.0, 45.0), "5.3": (40.0, 0.0, 60.0),
    "5.4": (-40.0, 0.0, 60.0),
    # outer lip
    "8.1": (0.0, -28.0, 92.0), "8.2": (0.0, -40.0, 90.0), "8.3": (25.0, -34.0, 80.0),
    "8.4": (-25.0, -34.0, 80.0), "8.5": (12.0, -29.0, 89.0), "8.6": (-12.0, -29.0, 89.0),
    "8.7": (12.0, -39.5, 87.0), "8.8": (-12.0, -39.5, 87.0), "8.9": (-5.0, -27.5, 91.5),
    "8.10": (5.0, -27.5, 91.5),
    # inner lip, chin, jaw
    "2.2": (0.0, -33.0, 89.0), "2.3": (0.0, -35.0, 88.5), "2.4": (22.0, -34.0, 80.0),
    "2.5": (-22.0, -34.0, 80.0), "2.6": (11.0, -33.3, 87.0), "2.7": (-11.0, -33.3, 87.0),
    "2.8": (11.0, -34.8, 86.5), "2.9": (-11.0, -34.8, 86.5), "2.1": (0.0, -75.0, 75.0),
    "2.10": (0.0, -60.0, 85.0), "2.11": (20.0, -62.0, 78.0), "2.12": (-20.0, -62.0, 78.0),
    "2.13": (55.0, -50.0, 30.0), "2.14": (-55.0, -50.0, 30.0),
}

OUTER_LIP = ("8.1", "8.2", "8.3", "8.4", "8.5", "8.6", "8.7", "8.8")

# Displacement (mm per mm of articulator) of each moving marker: articulator -> (dx, dy, dz).
# Left markers (x > 0) follow the left corner's articulators, right ones the right corner's.
_UPPER = {"upper": (0, 1.0, 0), "protrusion": (0, 0, 1.0)}
_LOWER = {"lower": (0, -1.0, 0), "protrusion": (0, 0, 0.8), "jaw": (0, 0, -0.05)}


def _side(sign: float, upper: bool, outer: bool = True) -> dict:
    """Basis of a lip marker between the midline and a corner (sign +1 left, -1 right)."""
    base = dict(_UPPER if upper else _LOWER)
    if upper:
        base["upper"] = (0, 0.9 * (1 if outer else 1.1), 0)
    else:
        base["lower"] = (0, -6 / 7 * (1 if outer else 1.1), 0)
    base["spread_l" if sign > 0 else "spread_r"] = (0.5 * sign, 0, 0)
    return base


def _corner(sign: float, scale: float = 1.0) -> dict:
    side = "l" if sign > 0 else "r"
    return {f"spread_{side}": (sign * scale, 0, -0.2), "lower": (0, -0.5, 0),
            f"corner_{side}": (0, scale, 0), "protrusion": (0, 0, 0.3)}


_BASIS = {
    "8.1": _UPPER, "8.2": _LOWER,
    "8.3": _corner(+1), "8.4": _corner(-1),
    "8.5": _side(+1, True), "8.6": _side(-1, True), "8.7": _side(+1, False),
    "8.8": _side(-1, False),
    "8.9": {"upper": (0, 5 / 6, 0), "protrusion": (0, 0, 0.9)},
    "8.10": {"upper": (0, 5 / 6, 0), "protrusion": (0, 0, 0.9)},
    "2.2": {"upper": (0, 7 / 6, 0), "protrusion": (0, 0, 0.7)},
    "2.3": {"lower": (0, -15 / 14, 0), "protrusion": (0, 0, 0.6)},
    "2.4": _corner(+1, 0.9), "2.5": _corner(-1, 0.9),
    "2.6": _side(+1, True, False), "2.7": _side(-1, True, False),
    "2.8": _side(+1, False, False), "2.9": _side(-1, False, False),
    "2.1": {"jaw": (0, -1.0, -0.15)}, "2.10": {"jaw": (0, -0.95, -0.1)},
    "2.11": {"jaw": (0, -0.9, -0.1), "spread_l": (0.1, 0, 0)},
    "2.12": {"jaw": (0, -0.9, -0.1), "spread_r": (-0.1, 0, 0)},
    "2.13": {"jaw": (0, -0.3, -0.2)}, "2.14": {"jaw": (0, -0.3, -0.2)},
    "5.1": {"spread_l": (0.3, 0, 0), "jaw": (0, -0.2, 0), "corner_l": (0, 0.3, 0)},
    "5.2": {"spread_r": (-0.3, 0, 0), "jaw": (0, -0.2, 0), "corner_r": (0, 0.3, 0)},
    "5.3": {"corner_l": (0, 0.15, 0)}, "5.4": {"corner_r": (0, 0.15, 0)},
}


def marker_names() -> list[str]:
    """The 50 FDP names of the full marker set, in file order."""
    return list(NEUTRAL)


def neutral_positions(names, neutral: dict | None = None) -> np.ndarray:
    """Neutral xyz (mm) of the named markers, shape (len(names), 3), of :data:`NEUTRAL` or of
    ``neutral`` (a face of :func:`scaled_neutral`)."""
    face = NEUTRAL if neutral is None else neutral
    return np.array([face[n] for n in names], dtype=float)


#: The mouth's markers (outer and inner lip), whose width a speaker's mouth width scales.
MOUTH = tuple(n for n in NEUTRAL if n.startswith("8.") or n in
              ("2.2", "2.3", "2.4", "2.5", "2.6", "2.7", "2.8", "2.9"))


def scaled_neutral(size: float = 1.0, mouth_width: float = 1.0) -> dict[str, tuple]:
    """A face of its own: every neutral position x ``size`` (about the origin near the nose),
    the mouth's markers' x also x ``mouth_width``. FDP name -> xyz (mm)."""
    out = {}
    for name, xyz in NEUTRAL.items():
        x, y, z = (size * np.asarray(xyz, float)).tolist()
        out[name] = (x * mouth_width if name in MOUTH else x, y, z)
    return out


def basis(names) -> np.ndarray:
    """Displacement basis, shape (len(names), len(PARAMS), 3): mm of marker per mm of param."""
    out = np.zeros((len(names), len(PARAMS), 3))
    for i, n in enumerate(names):
        for p, v in _BASIS.get(n, {}).items():
            out[i, PARAMS.index(p)] = v
    return out


def marker_positions(names, params: np.ndarray, neutral: dict | None = None) -> np.ndarray:
    """Face-frame marker tracks, shape (T, len(names), 3) in mm, from params (T, len(PARAMS)),
    on the face :data:`NEUTRAL` or ``neutral``."""
    return (neutral_positions(names, neutral)[None]
            + np.einsum("tp,mpc->tmc", params, basis(names)))
