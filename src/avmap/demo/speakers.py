"""Speakers of the demo corpus: each with a voice and a face of its own.

A :class:`Speaker` (one entry of ``corpus.demo.speakers``) sets its voice: the espeak-ng voice
(accent) and variant, pitch and speaking rate, then signal-level transforms beyond the
synthesiser (:mod:`avmap.frontend.voice`: vocal-tract length warp, spectral tilt, a room, noise at
an SNR). Its face is drawn from its seed (:class:`LipStyle`): lip dimensions (FAPU), a rest
posture, articulation gains, anticipation timing, left-right asymmetry, and its own way of
shaping the upper lip, the corners, spreading and rounding for each phoneme class, while the
opening (jaw and lower lip) follows the phonemes alike for everyone.

That split is what real lips show (:mod:`avmap.evaluation.corpus_stats`, cross-speaker
statistics): a regression trained on one speaker keeps ~2/3 of its correlation for the lower
lip's opening (FAP 52) on other speakers, ~0 for the upper lip (FAP 51) and 0.02-0.33 for the
corners. Speakers of role ``train`` give the training, validation and test takes; speakers of
role ``new`` the ``new_speaker`` and ``adaptation`` splits.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avmap import settings
from avmap.demo import tts
from avmap.face.articulation import class_aperture, class_targets, CLASSES, PARAMS

ROLES = ("train", "new")
#: espeak-ng variants whose audio is not reproducible (it changes from run to run with what
#: else the process loaded: measured on the bundled espeak-ng, f2, f3 and f5 of the female
#: variants; f1, f4 and m1-m7 give the same bytes every time).
IRREPRODUCIBLE_VARIANTS = ("f2", "f3", "f5")


@dataclass(frozen=True)
class Speaker:
    """One demo speaker (an entry of ``corpus.demo.speakers``).

    voice: espeak-ng voice (e.g. en-us, en-gb-x-rp, en-gb-scotland, en-029, en-us-nyc), or
    ``festival:<voice>``, a Festival voice built from a person's recordings
    (:class:`avmap.demo.tts.Festival`: e.g. ``festival:cmu_us_slt_arctic_hts``, a woman;
    ``festival:kal_diphone``, ``festival:ked_diphone``, men);
    variant: espeak-ng variant (f1-f5, m1-m7, ...; empty: the speaking style's; none for
    Festival); pitch: espeak-ng base pitch 0-100 (a Festival voice keeps its own); rate:
    factor on the speaking rate; vtl: vocal-tract length warp (every frequency x vtl); tilt_db: spectral tilt in dB per octave; rt60_s: the room's reverberation
    time (0: dry); snr_db: pink background noise below the speech (dB); size: the face's
    scale (lip dimensions, FAPU); seed: seeds the speaker's lip style (:class:`LipStyle`).
    """

    name: str
    role: str = "train"
    voice: str = "en-us"
    variant: str = ""
    pitch: int = 50
    rate: float = 1.0
    vtl: float = 1.0
    tilt_db: float = 0.0
    rt60_s: float = 0.0
    snr_db: float = 60.0
    size: float = 1.0
    seed: int = 0

    @classmethod
    def from_dict(cls, d: dict) -> "Speaker":
        """From a config entry; a clear error for an unknown key or role."""
        sp = settings.from_mapping(cls, d, "corpus.demo.speakers")
        if sp.variant in IRREPRODUCIBLE_VARIANTS:
            raise ValueError(f"corpus.demo.speakers: {sp.name}: espeak-ng variant "
                             f"{sp.variant!r} does not give the same audio twice; choose "
                             "another (e.g. f1, f4, m1-m7)")
        if sp.voice.startswith(tts.FESTIVAL) and sp.variant:
            raise ValueError(f"corpus.demo.speakers: {sp.name}: a Festival voice "
                             f"({sp.voice}) has no variant (got {sp.variant!r})")
        if sp.role not in ROLES:
            raise ValueError(f"corpus.demo.speakers: {sp.name}: role {sp.role!r} is not one "
                             f"of {ROLES}")
        return sp


#: The default speakers: three whose takes train (and test within speaker), two new ones.
DEFAULT_SPEAKERS = (
    dict(name="ava", role="train", voice="en-us", variant="f1", pitch=62, rate=1.0, vtl=1.08,
         tilt_db=0.0, rt60_s=0.0, snr_db=45.0, size=0.95, seed=1),
    dict(name="ben", role="train", voice="en-gb-x-rp", variant="m3", pitch=42, rate=0.95,
         vtl=0.95, tilt_db=-2.0, rt60_s=0.25, snr_db=35.0, size=1.05, seed=2),
    dict(name="cal", role="train", voice="en-us-nyc", variant="m1", pitch=48, rate=1.08,
         vtl=1.0, tilt_db=1.5, rt60_s=0.0, snr_db=40.0, size=1.0, seed=3),
    dict(name="dee", role="new", voice="en-gb-scotland", variant="f4", pitch=58, rate=0.92,
         vtl=1.14, tilt_db=-3.0, rt60_s=0.4, snr_db=25.0, size=0.9, seed=4),
    dict(name="eli", role="new", voice="en-029", variant="m7", pitch=40, rate=1.05, vtl=0.9,
         tilt_db=2.5, rt60_s=0.15, snr_db=20.0, size=1.1, seed=5),
)

# Sizes of a speaker's lip style (mm unless said; calibrated on the cross-speaker statistics).
GAIN_SD = 0.15            # log-normal SD of the gain of each articulator
UPPER_SHARE = (-0.15, 0.15)  # the upper lip's share of the opening (real r(51, 52): -0.01 to 0.25)
UPPER_OWN = (0.6, 1.0)     # how much of the shared upper-lip target a speaker replaces
OFFSET_SD_MM = {"upper": 2.0, "spread": 5.0, "corner": 3.0, "protrusion": 2.0}
#: What every speaker does alike: the lips meet for /p b m/, rounded vowels narrow and
#: protrude the mouth (no personal offset on these articulators of these classes).
SHARED = {"bilabial": ("upper",), "round_close": ("spread", "protrusion"),
          "round_mid": ("spread", "protrusion")}
REST_LOWER_MM = (0.0, 2.0)   # lower-lip drop at rest
REST_SD_MM = {"spread": 1.0, "corner": 0.8}
LEAD_FACTOR = (0.7, 1.3)   # on the anticipation leads
SIDE_SD = 0.2              # log-normal SD of the left / right gain ratio of corner and spread
MOUTH_WIDTH_SD = 0.06      # log-normal SD of the mouth width (beyond the face's size)


@dataclass(frozen=True)
class LipStyle:
    """A speaker's face and way of articulating, drawn by :func:`lip_style`.

    gains (len(PARAMS),): factor on each articulator's targets; offsets: class -> (len(PARAMS),)
    mm added to its targets (with the realism mechanism ``independent_articulators``); rest (len(PARAMS),) mm: added to the rest posture (with the
    realism mechanism ``posture``; else lips rest at the neutral face); lead: factor
    on the anticipation leads (with ``anticipation``); size, mouth_width: the face's geometry (:func:`face.scaled_neutral
    <avmap.face.markers.scaled_neutral>`).
    """

    gains: np.ndarray
    offsets: dict
    rest: np.ndarray
    lead: float
    size: float
    mouth_width: float


def lip_style(speaker: Speaker, corpus_seed: int) -> LipStyle:
    """The lip style of ``speaker`` in the corpus of ``corpus_seed`` (seeded by both)."""
    rng = np.random.default_rng([corpus_seed, 0x5BEA, speaker.seed])
    i = {p: PARAMS.index(p) for p in PARAMS}
    side = np.exp(rng.normal(0.0, SIDE_SD))
    gains = np.exp(rng.normal(0.0, GAIN_SD, 6))
    g = np.array([gains[0], gains[1], gains[2], gains[3] * side, gains[3] / side,
                  gains[4] * side, gains[4] / side, gains[5]])
    share = rng.uniform(*UPPER_SHARE)
    offsets = {}
    for cls in CLASSES:
        o = np.zeros(len(PARAMS))
        # the upper lip: mostly the speaker's own (the shared target largely replaced)
        shared = class_targets(cls, True)[0][i["upper"]]
        o[i["upper"]] = (share * class_aperture(cls) - rng.uniform(*UPPER_OWN) * shared
                         + rng.normal(0, OFFSET_SD_MM["upper"]))
        o[[i["spread_l"], i["spread_r"]]] = rng.normal(0, OFFSET_SD_MM["spread"])
        o[[i["corner_l"], i["corner_r"]]] = rng.normal(0, OFFSET_SD_MM["corner"])
        o[i["protrusion"]] = rng.normal(0, OFFSET_SD_MM["protrusion"])
        for p in SHARED.get(cls, ()):
            o[[k for k, name in enumerate(PARAMS) if name.startswith(p)]] = 0.0
        offsets[cls] = o
    rest = np.zeros(len(PARAMS))
    rest[i["lower"]] = rng.uniform(*REST_LOWER_MM)
    rest[[i["spread_l"], i["spread_r"]]] = rng.normal(0, REST_SD_MM["spread"])
    rest[[i["corner_l"], i["corner_r"]]] = rng.normal(0, REST_SD_MM["corner"])
    return LipStyle(g, offsets, rest, float(rng.uniform(*LEAD_FACTOR)), speaker.size,
                    float(np.exp(rng.normal(0.0, MOUTH_WIDTH_SD))))
