"""Phone alignments and the mouth shape each phone shows (Rhubarb Lip Sync's rules).

A corpus may give each take a phone alignment (the manifest's optional ``phones`` column): a
tab-separated file with one phone per line, ``start<TAB>end<TAB>phone``, times in s on the
WAV's clock, phones in ARPAbet (the CMU dictionary's set, as the Montreal Forced Aligner and
PocketSphinx write them; stress digits are ignored) and silences as ``sil``, ``sp``, ``spn``
or an empty label. The demo corpus writes one from espeak-ng's phoneme events
(:data:`ESPEAK_TO_ARPABET`).

Each phone becomes a Rhubarb mouth shape by the rules of Rhubarb Lip Sync's
``animationRules.cpp`` (``getShapeSets``), with one shape where Rhubarb allows a set (the first
of its set, which for every consonant set but /p b m/, /f v/ and /w/ is B; for /l/ of 20 cs or
longer H) and its timing of diphthongs (60 % first shape, 40 % second) and duration-dependent
vowels (/ah/ under 20 cs C else D, /ay/ under 20 cs C-B else D-B, /aw/ under 30 cs C-E else
D-E, /er/ under 7 cs like schwa). Shapes: A closed lips (P B M), B slightly open (most
consonants, /iy ih/), C open (/eh ae/), D wide open (/aa/), E rounded (/ao er/), F puckered
(/uw uh w/), G upper teeth on the lower lip (F V), H tongue raised (L), X idle (silence).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

#: Rhubarb's mouth shapes: the basic six, then the extended G, H and X.
SHAPES = ("A", "B", "C", "D", "E", "F", "G", "H", "X")
#: The ARPAbet phones a phone file may hold (stress digits removed) and the silence labels.
ARPABET = ("AA", "AE", "AH", "AO", "AW", "AY", "B", "CH", "D", "DH", "EH", "ER", "EY", "F",
           "G", "HH", "IH", "IY", "JH", "K", "L", "M", "N", "NG", "OW", "OY", "P", "R", "S",
           "SH", "T", "TH", "UH", "UW", "V", "W", "Y", "Z", "ZH")
SILENCES = ("", "SIL", "SP", "SPN")

#: espeak-ng's English phoneme names (stress marks removed) -> ARPAbet; "@" (schwa) is "AX"
#: (unstressed), espeak's pauses are silence. A name not listed takes its first one or two
#: characters' entry (:func:`arpabet_of_espeak`).
ESPEAK_TO_ARPABET = {
    "a": "AE", "a#": "AX", "aa": "AA", "A:": "AA", "A@": "AA", "0": "AA", "A": "AA", "V": "AH",
    "@": "AX", "@L": "L", "@5": "L", "I2": "IH", "3": "ER", "3:": "ER", "E": "EH", "e": "EH",
    "e@": "EH", "eI": "EY", "aI": "AY", "aI@": "AY", "aU": "AW", "aU@": "AW", "{": "AE",
    "I": "IH", "I#": "IH", "IR": "IH", "i": "IY", "i:": "IY", "i@": "IY", "I@": "IY",
    "O": "AO", "O:": "AO", "O@": "AO", "o@": "AO", "o": "AO", "oU": "OW", "OI": "OY",
    "U": "UH", "U@": "UH", "u": "UW", "u:": "UW", "b": "B", "tS": "CH", "d": "D", "d#": "D",
    "D": "DH", "f": "F", "g": "G", "h": "HH", "dZ": "JH", "k": "K", "x": "K", "l": "L",
    "l-": "L", "m": "M", "n": "N", "n-": "N", "N": "NG", "p": "P", "r": "R", "r-": "R",
    "s": "S", "S": "SH", "t": "T", "t#": "T", "?": "T", "T": "TH", "v": "V", "w": "W",
    "j": "Y", "z": "Z", "Z": "ZH",
    **dict.fromkeys(["_", "_:", "_!", "_|", "||", "|", ";"], "sil"),
}

_SINGLE = {"AO": "E", "AA": "D", "IY": "B", "UW": "F", "EH": "C", "IH": "B", "UH": "F",
           "AE": "C", "AX": "B", "P": "A", "B": "A", "M": "A", "F": "G", "V": "G", "W": "F"}
_DIPHTHONGS = {"EY": ("C", "B"), "OW": ("E", "F"), "OY": ("E", "B")}
_DIPHTHONG_SHARE = 0.6


class PhoneFileError(ValueError):
    """A phone alignment that cannot be used; the message names the file and line."""


def arpabet_of_espeak(name: str) -> str:
    """The ARPAbet phone (or "sil") of an espeak-ng phoneme name; "T" for an unknown one
    (a coronal consonant, shape B like most)."""
    for key in (name, name[:2], name[:1]):
        if key in ESPEAK_TO_ARPABET:
            return ESPEAK_TO_ARPABET[key]
    return "T"


def read_phones(path) -> list[tuple[float, float, str]]:
    """The phones [(start s, end s, ARPAbet phone or "sil")] of a phone file, in time order.

    Refused, naming the file and line: a line without three tab-separated fields, times that
    are no numbers, an end before its start, a phone outside :data:`ARPABET` /
    :data:`SILENCES`, phones that overlap.
    """
    path = Path(path)
    out = []
    for i, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        parts = line.split("\t")
        if len(parts) != 3:
            raise PhoneFileError(f"{path}, line {i}: {line!r} is not start<TAB>end<TAB>phone")
        try:
            start, end = float(parts[0]), float(parts[1])
        except ValueError:
            raise PhoneFileError(f"{path}, line {i}: times {parts[0]!r}, {parts[1]!r} are "
                                 "not numbers (s)") from None
        if not (np.isfinite(start) and np.isfinite(end)) or end < start:
            raise PhoneFileError(f"{path}, line {i}: the phone ends ({end}) before it starts "
                                 f"({start})")
        phone = parts[2].strip().upper().rstrip("012")
        if phone in SILENCES:
            phone = "sil"
        elif phone not in ARPABET and phone != "AX":
            raise PhoneFileError(f"{path}, line {i}: {parts[2]!r} is not an ARPAbet phone "
                                 f"({' '.join(ARPABET)}) nor a silence ({', '.join(SILENCES[1:])})")
        if out and start < out[-1][1] - 1e-6:
            raise PhoneFileError(f"{path}, line {i}: starts at {start} s, before the previous "
                                 f"phone ends ({out[-1][1]} s)")
        out.append((start, end, phone))
    return out


def write_phones(path, phones: list[tuple[float, float, str]]) -> None:
    """Write [(start s, end s, phone)] as a phone file (:func:`read_phones`), times in ms
    precision."""
    Path(path).write_text("".join(f"{a:.3f}\t{b:.3f}\t{p}\n" for a, b, p in phones))


def phone_shapes(phone: str, duration: float) -> list[tuple[str, float]]:
    """The mouth shapes of one phone of ``duration`` s: [(shape, share of the phone)]."""
    if phone == "sil":
        return [("X", 1.0)]
    first, second = _DIPHTHONG_SHARE, 1 - _DIPHTHONG_SHARE
    if phone in _SINGLE:
        return [(_SINGLE[phone], 1.0)]
    if phone in _DIPHTHONGS:
        a, b = _DIPHTHONGS[phone]
        return [(a, first), (b, second)]
    if phone == "AH":
        return [("C" if duration < 0.20 else "D", 1.0)]
    if phone == "AY":
        return [("C" if duration < 0.20 else "D", first), ("B", second)]
    if phone == "AW":
        return [("C" if duration < 0.30 else "D", first), ("E", second)]
    if phone == "ER":
        return [("B" if duration < 0.07 else "E", 1.0)]
    if phone == "L":
        return [("H" if duration >= 0.20 else "B", 1.0)]
    return [("B", 1.0)]          # the other consonants: B is the first shape of their sets


def frame_shapes(phones: list[tuple[float, float, str]], times: np.ndarray) -> np.ndarray:
    """The Rhubarb shape (one of :data:`SHAPES`) at each time of ``times`` (T,) s: that of
    the phone covering it (:func:`phone_shapes`), X outside every phone."""
    times = np.asarray(times, float)
    out = np.full(len(times), "X", dtype="<U1")
    for start, end, phone in phones:
        at = start
        for shape, share in phone_shapes(phone, end - start):
            stop = at + share * (end - start)
            out[(times >= at) & (times < stop)] = shape
            at = stop
    return out
