"""MPEG-4 facial animation parameters of group 8 (outer lip) and their units (FAPU).

Positions are in millimetres in the MPEG-4 neutral-face frame: x to the subject's left, y up,
z toward the viewer. A FAP value is a displacement from the neutral face in FAPU, where a FAPU
is a neutral-face distance divided by 1024.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

log = logging.getLogger(__name__)

_AXIS = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class FapDef:
    """One FAP: number, MPEG-4 name, FDP it moves, axis, sign of + direction, unit."""

    number: int
    name: str
    fdp: str
    axis: str
    sign: int
    unit: str

    @property
    def column(self) -> str:
        """Column name in frame tables, e.g. "fap51"."""
        return f"fap{self.number}"


GROUP8 = (
    FapDef(51, "lower_t_midlip_o", "8.1", "y", -1, "MNS"),
    FapDef(52, "raise_b_midlip_o", "8.2", "y", +1, "MNS"),
    FapDef(53, "stretch_l_cornerlip_o", "8.3", "x", +1, "MW"),
    FapDef(54, "stretch_r_cornerlip_o", "8.4", "x", -1, "MW"),
    FapDef(55, "lower_t_lip_lm_o", "8.5", "y", -1, "MNS"),
    FapDef(56, "lower_t_lip_rm_o", "8.6", "y", -1, "MNS"),
    FapDef(57, "raise_b_lip_lm_o", "8.7", "y", +1, "MNS"),
    FapDef(58, "raise_b_lip_rm_o", "8.8", "y", +1, "MNS"),
    FapDef(59, "raise_l_cornerlip_o", "8.3", "y", +1, "MNS"),
    FapDef(60, "raise_r_cornerlip_o", "8.4", "y", +1, "MNS"),
)

#: Mouth-nose separation over mouth width of an average adult face, used for MNS when neither
#: the markers 9.15 / 2.2 nor a configured ``mns_mm`` give it.
DEFAULT_MNS_TO_MW = 0.36


def available_faps(fdps) -> list[FapDef]:
    """The group-8 FAPs that a marker set (iterable of FDP names) allows."""
    have = set(fdps)
    return [f for f in GROUP8 if f.fdp in have]


def fapu(neutral: dict[str, np.ndarray], mns_mm: float | None = None) -> dict[str, float]:
    """FAPU in mm from neutral FDP positions (name -> xyz in mm, MPEG-4 frame).

    MW0 = 8.3.x - 8.4.x. MNS0 = 9.15.y - 2.2.y when both markers exist; otherwise the
    configured ``mns_mm``; otherwise ``DEFAULT_MNS_TO_MW * MW0`` (logged). Returns
    {"MW": MW0/1024, "MNS": MNS0/1024, "mns_source": ...}.
    """
    if "8.3" in neutral and "8.4" in neutral:
        mw = float(neutral["8.3"][0] - neutral["8.4"][0])
    else:
        raise ValueError("FAPU need the lip corners 8.3 and 8.4 for the mouth width")
    if mw <= 0:
        raise ValueError(f"mouth width 8.3.x - 8.4.x = {mw:.2f} mm is not positive: "
                         "left and right corners are swapped or the face frame is wrong")
    if "9.15" in neutral and "2.2" in neutral:
        mns, source = float(neutral["9.15"][1] - neutral["2.2"][1]), "markers 9.15, 2.2"
    elif mns_mm is not None:
        mns, source = float(mns_mm), "configured mns_mm"
    else:
        mns, source = DEFAULT_MNS_TO_MW * mw, f"{DEFAULT_MNS_TO_MW} x mouth width"
        log.warning("no 9.15 / 2.2 markers and no mns_mm configured: MNS0 = %s", source)
    if mns <= 0:
        raise ValueError(f"mouth-nose separation {mns:.2f} mm is not positive")
    return {"MW": mw / 1024.0, "MNS": mns / 1024.0, "mns_source": source}


def faps_from_positions(positions: dict[str, np.ndarray], neutral: dict[str, np.ndarray],
                        units: dict[str, float]) -> dict[str, np.ndarray]:
    """FAP tracks from FDP tracks.

    positions: FDP name -> array (T, 3) in mm, MPEG-4 frame; neutral: FDP name -> (3,);
    units: output of :func:`fapu`. Returns column name ("fap51") -> array (T,) in FAPU, for
    every FAP the markers allow.
    """
    out = {}
    for f in available_faps(positions):
        ax = _AXIS[f.axis]
        disp = positions[f.fdp][:, ax] - neutral[f.fdp][ax]
        out[f.column] = f.sign * disp / units[f.unit]
    return out


def positions_from_faps(faps: dict[str, np.ndarray], neutral: dict[str, np.ndarray],
                        units: dict[str, float]) -> dict[str, np.ndarray]:
    """Inverse of :func:`faps_from_positions` for drawing: FDP name -> (T, 3) in mm.

    Coordinates that no given FAP moves stay at their neutral value.
    """
    n = len(next(iter(faps.values())))
    out = {name: np.repeat(np.asarray(p, float)[None, :], n, axis=0)
           for name, p in neutral.items()}
    for f in GROUP8:
        if f.column in faps and f.fdp in out:
            out[f.fdp][:, _AXIS[f.axis]] += f.sign * np.asarray(faps[f.column]) * units[f.unit]
    return out
