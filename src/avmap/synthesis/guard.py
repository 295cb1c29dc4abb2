"""How far an input voice is from the training voices: the audio models' log-likelihood.

A take's voice score is the mean, over its speech frames, of the best log-likelihood any
audio state of any subset gives the frame (standardised features, nats per frame). The model
set stores the scores of its training takes (``synthesis.json``, "voice"); an input that scores
below every training take is unlike all the training voices, and ``avmap synthesize`` /
``avmap stream`` say so. The same record gives, per evaluated split, the share of takes that
score below every training take: how often the guard fires on the held-out speakers.
"""
from __future__ import annotations

import numpy as np

from avmap.frontend import features
from avmap.model.bank import ModelBank
from avmap.synthesis import subsets


#: Frames scored at a time: the emissions of every state of every subset (T, S, Ka) would
#: take 1 GB per 10 minutes of audio at once.
BLOCK_FRAMES = 3000


def frame_best(bank: ModelBank, audio: np.ndarray) -> np.ndarray:
    """The best log-likelihood any audio state of any subset gives each frame (T,); audio
    (T, Da) standardised; :data:`BLOCK_FRAMES` at a time."""
    return np.concatenate([subsets.frame_emissions(bank, audio[a:a + BLOCK_FRAMES]).max(
        axis=(1, 2)) for a in range(0, len(audio), BLOCK_FRAMES)] or [np.zeros(0)])


def score(best: np.ndarray, energy: np.ndarray) -> float:
    """The voice score from :func:`frame_best` (T,) and the frames' energy feature (T,): the
    mean over the speech frames (:func:`avmap.frontend.features.speech_frames`; all frames
    when none is)."""
    speech = features.speech_frames(energy)
    return float(best[speech].mean() if speech.any() else best.mean())


def voice_score(bank: ModelBank, audio: np.ndarray) -> float:
    """The voice score of a take's standardised audio (T, Da)."""
    return score(frame_best(bank, audio), audio[:, 0])


def voice_range(bank: ModelBank, frames) -> dict:
    """The voice record of a model set from a :class:`avmap.frontend.windows.FrameSet` with
    the training takes and any evaluated ones: {"train_min", "train_p5", "train_median"} of
    the training takes' scores and "unlike" {split: share of its takes below train_min}."""
    scores: dict[str, list[float]] = {}
    for split, audio in zip(frames.splits, frames.audio):
        scores.setdefault(split, []).append(voice_score(bank, audio))
    train = np.array(scores.pop("train"))
    low = float(train.min())
    return {"train_min": low, "train_p5": float(np.percentile(train, 5)),
            "train_median": float(np.median(train)),
            "unlike": {s: float(np.mean(np.array(v) < low)) for s, v in scores.items()}}


def warning(score: float, record: dict | None) -> str | None:
    """One line when ``score`` is below every training take's (record: :func:`voice_range`),
    else None (also for model sets without a record)."""
    if not record or score >= record["train_min"]:
        return None
    return (f"this voice is unlike every training voice (audio log-likelihood {score:.1f} per "
            f"frame; the training takes score {record['train_min']:.1f} to "
            f"{record['train_median']:.1f} and above): expect weaker lip motion; training on "
            "more voices (frontend.augment) or on this speaker helps")
