"""What makes the demo corpus behave like real speech: six seeded mechanisms, each switchable.

Measured on real lip recordings (see :mod:`avmap.evaluation.corpus_stats`), takes of one sentence differ
far more than a time warp, the lips are several partly independent articulators, gestures
lead the sound by 50-120 ms, postures drift and takes end away from where they started, and
lips move in silences. Each mechanism below models one of these; ``realism: clean`` turns all
of them off (the earlier, much too regular corpus).

- ``styles``: five speaking styles (gain on the articulation, speaking rate, pitch, espeak-ng
  voice variant); repetitions 1-4 of a sentence in four training styles, the validation
  repetition in a fifth style never trained on (``subdued``, articulating at ~0.65 of the
  training styles' mean gain), test sentences in the training styles.
- ``take_variation``: a gain per take (log-normal, 22 % SD), a gain per gesture (under- and
  overshoot, 20 % SD), timing jitter per gesture (35 ms SD), speaking rate varying word by
  word (12 % SD, espeak-ng SSML prosody), pauses at some word boundaries, silences of varying
  length before and after the speech.
- ``independent_articulators``: the upper lip with its own targets (see
  :mod:`avmap.face.articulation`), a gain per articulator and gesture (25 % SD) and per corner and
  take, and a small physiological tremor (6-12 Hz) of each articulator.
- ``anticipation``: gestures lead their sound by a lead per phoneme class (50 ms for opening
  up to 110 ms for rounding and closure) scaled per take; off: 40 +- 8 ms for every gesture.
- ``posture``: a slow drift of every articulator's rest posture (0.05-0.4 Hz), a posture at
  the end of the take that differs from the start, and speech starting inside the first
  0.25 s in a fifth of the takes.
- ``loose_coupling``: lips that move without sound: breaths before speech and in pauses,
  lip presses (swallows) and small asymmetric smiles in silences.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from avmap.face.articulation import class_lead, PARAMS, phoneme_class, Segment, SIDES

LEVELS = ("realistic", "clean")


@dataclass(frozen=True)
class Style:
    """A speaking style: gain on the articulatory targets, speaking-rate factor, espeak-ng
    pitch and pitch range (0-100) and voice variant (appended to the voice as ``+variant``)."""

    name: str
    gain: float
    rate: float
    pitch: int
    pitch_range: int
    variant: str


STYLES = {
    "neutral": Style("neutral", 1.0, 1.0, 50, 50, ""),
    "emphatic": Style("emphatic", 1.25, 0.92, 58, 80, "m1"),
    "fast": Style("fast", 0.9, 1.18, 50, 45, "m2"),
    "slow": Style("slow", 1.1, 0.85, 46, 55, "m3"),
    "subdued": Style("subdued", 0.6, 0.95, 40, 25, "m4"),
}
TRAIN_STYLES = ("neutral", "emphatic", "fast", "slow")
HELD_OUT_STYLE = "subdued"

# Sizes of the mechanisms (documented in the module docstring).
TAKE_GAIN_SD = 0.12            # log-normal SD of the gain of a take
GESTURE_GAIN_SD = 0.20         # log-normal SD of one gesture's gain (all articulators)
ARTICULATOR_GAIN_SD = 0.2     # log-normal SD of one gesture's gain per articulator
SIDE_GAIN_SD = 0.15            # log-normal SD of the left / right corner gain of a take
GESTURE_SPEED = 1.5            # factor on the dominance rates: lips faster than the jaw
GESTURE_JITTER_S = 0.03       # SD of a gesture's timing jitter
WORD_RATE_SD = 0.06            # SD of the word-to-word speaking-rate factor
PAUSE_P, PAUSE_S = 0.05, (0.06, 0.2)  # chance of a pause at a word boundary, its length
LEAD_SCALE = (0.5, 0.8)        # per-take factor on the anticipation leads
EARLY_SPEECH_P, EARLY_SPEECH_S = 0.2, (0.06, 0.22)
LEAD_IN_S, LEAD_OUT_S = (0.42, 0.52), (0.4, 0.7)
#: mm per articulator (PARAMS order): drift amplitude, end-posture SD, tremor amplitude.
DRIFT_MM = np.array([1.0, 0.8, 1.0, 1.4, 1.4, 0.5, 0.5, 0.6])
END_POSTURE_MM = np.array([4.0, 1.3, 4.0, 1.8, 1.8, 1.2, 1.2, 1.8])
TREMOR_MM = np.array([0.2, 0.16, 0.24, 0.16, 0.16, 0.12, 0.12, 0.12])
GESTURE_RATE_HZ = 1.0          # non-speech gestures per second of silence
REST_OPEN_MM = (0.0, 6.0)     # lower-lip drop of a take's rest posture (lips apart at rest)
SETTLING_P, SETTLING_GAIN = 0.6, 1.8             # takes whose lips still move in the first 0.25 s
LATERAL_SHIFT_MM = 1.5         # sideways shift of the whole mouth (both corners one way)


class Realism(NamedTuple):
    """Which mechanisms are on (the realism keys of the demo corpus settings)."""

    styles: bool
    take_variation: bool
    independent_articulators: bool
    anticipation: bool
    posture: bool
    loose_coupling: bool

    @classmethod
    def from_settings(cls, level: str, switches: dict) -> "Realism":
        """``level`` "clean" turns every mechanism off; "realistic" takes ``switches``
        ({mechanism: bool}, a missing one is on)."""
        if level not in LEVELS:
            raise ValueError(f"realism {level!r} is not one of {LEVELS}")
        return cls(**{k: level == "realistic" and bool(switches.get(k, True))
                      for k in MECHANISMS})


MECHANISMS = Realism._fields


def assign_styles(plan_reps: list[tuple[int, int, str]], rng: np.random.Generator,
                  on: bool) -> list[str]:
    """Style of every take of a plan [(sentence, repetition, split)]: training repetitions of a
    sentence in a seeded order of the training styles, validation in the held-out style, test,
    new-speaker and adaptation takes in a random training style. All "neutral" when styles are off."""
    if not on:
        return ["neutral"] * len(plan_reps)
    order: dict[int, list[str]] = {}
    out = []
    for sentence, rep, split in plan_reps:
        if split == "validation":
            out.append(HELD_OUT_STYLE)
        elif split in ("test", "new_speaker", "adaptation"):
            out.append(TRAIN_STYLES[int(rng.integers(len(TRAIN_STYLES)))])
        else:
            if sentence not in order:
                order[sentence] = list(rng.permutation(TRAIN_STYLES))
            out.append(order[sentence][(rep - 1) % len(TRAIN_STYLES)])
    return out


def speech_markup(text: str, rng: np.random.Generator) -> str:
    """SSML for espeak-ng: each word at its own rate (percent of the take's), pauses at some
    word boundaries."""
    words = text.split()
    factor = np.clip(1.0 + WORD_RATE_SD * _smooth_normal(len(words), rng), 0.7, 1.35)
    parts = []
    for i, (w, f) in enumerate(zip(words, factor)):
        if i and rng.random() < PAUSE_P:
            parts.append(f"<break time='{int(rng.uniform(*PAUSE_S) * 1000)}ms'/>")
        parts.append(f"<prosody rate='{int(round(f * 100))}%'>{w}</prosody>")
    return "<speak>" + " ".join(parts) + "</speak>"


def _smooth_normal(n: int, rng: np.random.Generator) -> np.ndarray:
    """n standard-normal values correlated with their neighbours (moving average of 2)."""
    z = rng.normal(size=n + 1)
    return (z[1:] + z[:-1]) / np.sqrt(2.0)


def silences(r: Realism, rng: np.random.Generator, lead_in: float, lead_out: float,
             rate: float = 1.0):
    """(leading, trailing) silence in s of one take: fixed when take variation is off, else
    drawn and scaled by 1 / ``rate`` (the take's speaking-rate factor: slow speech pauses
    longer); some takes start to speak inside the first 0.25 s when posture is on."""
    if r.take_variation:
        lead_in, lead_out = rng.uniform(*LEAD_IN_S) / rate, rng.uniform(*LEAD_OUT_S) / rate
    if r.posture and rng.random() < EARLY_SPEECH_P:
        lead_in = rng.uniform(*EARLY_SPEECH_S)
    return float(lead_in), float(lead_out)


def gesture_timing_and_gains(segments: list[Segment], r: Realism, style: Style,
                             rng: np.random.Generator):
    """Lead (s) and target gains (len(PARAMS),) of every segment of a take.

    Returns (leads (S,), gains (S, len(PARAMS))) for :func:`avmap.face.articulation.lip_parameters`.
    """
    n = len(segments)
    classes = [phoneme_class(s.name) for s in segments]
    if r.anticipation:
        leads = np.array([class_lead(c) for c in classes]) * rng.uniform(*LEAD_SCALE)
    else:
        lead = float(np.clip(rng.normal(0.04, 0.008), 0.02, 0.06))
        leads = np.array([0.0 if s.silence else lead for s in segments])
    gains = np.full((n, len(PARAMS)), style.gain)
    if r.take_variation:
        leads = leads + rng.normal(0.0, GESTURE_JITTER_S, n)
        gains *= np.exp(rng.normal(0.0, TAKE_GAIN_SD))
        gains *= np.exp(rng.normal(0.0, GESTURE_GAIN_SD, (n, 1)))
    if r.independent_articulators:
        gains *= np.exp(rng.normal(0.0, ARTICULATOR_GAIN_SD, gains.shape))
        side = np.exp(rng.normal(0.0, SIDE_GAIN_SD))
        for left, right in SIDES.items():
            gains[:, PARAMS.index(left)] *= side
            gains[:, PARAMS.index(right)] /= side
    return np.maximum(leads, -0.02), gains


class Motion:
    """Articulator motion outside the phoneme targets, a smooth function of time: drift, the
    end posture, tremor and non-speech gestures. ``motion(times)`` -> (T, len(PARAMS)) mm."""

    def __init__(self, r: Realism, segments: list[Segment], style: Style,
                 rng: np.random.Generator):
        p = len(PARAMS)
        g = style.gain if r.styles else 1.0
        self.waves = []           # (amplitude (P,), frequency Hz (P,), phase (P,))
        self.ramp = None          # (end offset (P,), start s, end s)
        self.bumps = []           # (amplitude (P,), centre s, half width s)
        speech = [s for s in segments if not s.silence]
        t0 = speech[0].start if speech else 0.0
        t1 = speech[-1].end if speech else segments[-1].end
        if r.posture:
            for _ in range(3):
                self.waves.append((g * DRIFT_MM * rng.uniform(0.3, 1.0, p) / np.sqrt(3),
                                   rng.uniform(0.05, 0.4, p), rng.uniform(0, 2 * np.pi, p)))
            self.ramp = (g * rng.normal(0.0, 1.0, p) * END_POSTURE_MM, t0, t1 + 0.2)
        if r.independent_articulators:
            shift = np.zeros(p)
            shift[[PARAMS.index(k) for k in SIDES]] = 1.0
            shift[[PARAMS.index(k) for k in SIDES.values()]] = -1.0
            shift[[PARAMS.index("corner_l"), PARAMS.index("corner_r")]] = 0.0
            for _ in range(3):
                self.waves.append((g * LATERAL_SHIFT_MM * rng.uniform(0.3, 1.0) / np.sqrt(3) * shift,
                                   np.full(p, rng.uniform(0.1, 1.0)), np.full(p, rng.uniform(0, 2 * np.pi))))
            for _ in range(6):
                self.waves.append((TREMOR_MM * rng.uniform(0.5, 1.0, p) / np.sqrt(6),
                                   rng.uniform(8.0, 12.0, p), rng.uniform(0, 2 * np.pi, p)))
        if r.loose_coupling:
            self._gestures(segments, t0, rng)
            self.bumps = [(g * a, c, h) for a, c, h in self.bumps]

    def _gestures(self, segments, speech_start, rng):
        """Breath before speech, and breaths, presses and smiles in silences."""
        idx = {k: PARAMS.index(k) for k in PARAMS}

        def bump(kind):
            a = np.zeros(len(PARAMS))
            if kind == "breath":
                a[[idx["jaw"], idx["lower"], idx["upper"]]] = rng.uniform(0.5, 1.0) * np.array(
                    [3.5, 4.5, 1.0])
            elif kind == "press":
                a[[idx["lower"], idx["upper"], idx["protrusion"]]] = rng.uniform(0.5, 1.0) * \
                    np.array([-1.5, -0.6, 1.0])
            else:   # an asymmetric smile
                left = rng.uniform(0.3, 1.0)
                right = left * rng.uniform(0.2, 1.2)
                a[[idx["spread_l"], idx["corner_l"]]] = left * np.array([1.8, 1.2])
                a[[idx["spread_r"], idx["corner_r"]]] = right * np.array([1.8, 1.2])
            return a

        if rng.random() < SETTLING_P:   # the lips still settling at the start of the take
            kind = rng.choice(["breath", "press", "smile"])
            self.bumps.append((SETTLING_GAIN * bump(kind), rng.uniform(0.05, 0.2),
                               rng.uniform(0.1, 0.25)))
        if rng.random() < 0.25:   # a breath ending about when speech starts
            half = rng.uniform(0.15, 0.3)
            self.bumps.append((bump("breath"), speech_start - half * rng.uniform(0.6, 1.2),
                               half))
        for s in segments:
            if not s.silence or s.end - s.start < 0.25:
                continue
            for _ in range(rng.poisson(GESTURE_RATE_HZ * (s.end - s.start))):
                kind = rng.choice(["breath", "press", "smile"], p=[0.4, 0.3, 0.3])
                half = rng.uniform(0.15, 0.5)
                self.bumps.append((bump(kind), rng.uniform(s.start, s.end), half))

    def __call__(self, times: np.ndarray) -> np.ndarray:
        t = np.asarray(times, float)[:, None]
        out = np.zeros((len(t), len(PARAMS)))
        for amp, freq, phase in self.waves:
            # waves start at zero so that the take starts at its rest posture
            out += amp * (np.sin(2 * np.pi * freq * t + phase) - np.sin(phase))
        if self.ramp is not None:
            offset, a, b = self.ramp
            x = np.clip((t - a) / max(b - a, 1e-3), 0.0, 1.0)
            out += offset * (3 * x ** 2 - 2 * x ** 3)
        for amp, centre, half in self.bumps:
            x = np.clip((t - centre) / half, -1.0, 1.0)
            out += amp * 0.5 * (1 + np.cos(np.pi * x))
        return out


def rest_posture(r: Realism, rng: np.random.Generator) -> np.ndarray:
    """The articulators' target in the silences of a take (len(PARAMS),) mm: lips closed and
    relaxed (0) without the posture mechanism, else lips apart by a drawn amount at rest."""
    rest = np.zeros(len(PARAMS))
    if r.posture:
        drop = rng.uniform(*REST_OPEN_MM)
        rest[PARAMS.index("lower")] = drop
        rest[PARAMS.index("jaw")] = 0.8 * drop
    return rest
