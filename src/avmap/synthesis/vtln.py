"""Vocal-tract length normalisation of a new voice, from its audio alone.

The filter bank is warped (:func:`avmap.frontend.features.warped_filterbanks`) by the factor,
on a grid, under which the model set's audio models find the input most likely (the voice
score of :mod:`avmap.synthesis.guard`): a voice whose formants are higher than the training
voices' (a shorter vocal tract) gets a warp above 1 and is heard as they would say it. No lip
data and no transcript are needed; the visual and coupling parts of the models are untouched.
"""
from __future__ import annotations

import numpy as np

from avmap.frontend import encoders, features, recognition
from avmap.synthesis import guard

#: The warps searched: 0.86 to 1.16 in steps of 0.03.
WARPS = tuple(np.round(np.arange(0.86, 1.1601, 0.03), 2).tolist())


def standardised_features(ms, x: np.ndarray, rate: int, warp: float = 1.0,
                          shapes: np.ndarray | None = None) -> np.ndarray:
    """The audio features (T, Da) of samples ``x`` at ``rate`` Hz as the model set ``ms``
    (:class:`avmap.app.modelset.ModelSet`) was trained on them: its deltas, per-utterance
    front end (:attr:`ModelSet.audio`), normalisation and phone features (``shapes``: those
    of ``x`` if the caller has them),
    per-speaker normalisation by the input's own statistics when it was trained with it,
    z-scored by its training statistics (and an adapted set's audio transform); the filter
    bank warped by ``warp``."""
    feats = features.utterance_features(x, rate, ms.deltas, ms.norm.get("cmvn", "none"), warp,
                                        ms.phone_features, shapes, ms.audio,
                                        ms.norm.get("encoder"))
    return standardised(ms, feats)


def standardised(ms, feats: np.ndarray) -> np.ndarray:
    """Audio features (T, Da) of one input as the model set ``ms`` reads them: per-speaker
    normalised by the input's own statistics when it was trained so, then z-scored (and an
    adapted set's audio transform)."""
    if ms.norm.get("speaker_norm", "none") != "none":      # the input voice's own statistics
        feats = features.speaker_normalise(feats, features.speaker_statistics(feats))
    return ms.standardiser.audio(feats)


def phone_shapes(ms, x: np.ndarray, rate: int) -> np.ndarray | None:
    """The phone-shape columns (T, 9) PocketSphinx hears in samples ``x`` at ``rate`` Hz when
    the model set ``ms`` was trained with phone features, else None. They do not depend on
    the warp: decode once, pass them to :func:`standardised_features` for every warp."""
    if ms.phone_features == "none":
        return None
    return recognition.phone_features(x, rate, features.frame_times(
        features.frame_count(len(x), rate)))


def choose_warp(ms, x: np.ndarray, rate: int, grid=WARPS,
                shapes: np.ndarray | None = None) -> tuple[float, dict]:
    """The warp of ``grid`` with the highest voice score of ``x`` under the model set's audio
    models, and every warp's score {warp: score} (a model set of an encoder front end: warp 1
    alone); ``shapes``: :func:`phone_shapes` of ``x``
    if the caller has them."""
    if not encoders.get(ms.audio).mfcc:     # the warp is the MFCC filter bank's
        grid = (1.0,)
    if shapes is None:
        shapes = phone_shapes(ms, x, rate)
    scores = {w: guard.voice_score(ms.bank, standardised_features(ms, x, rate, w, shapes))
              for w in grid}
    return max(scores, key=scores.get), scores
