"""A speaker-independent audio stream: the mouth shapes of the phones PocketSphinx hears.

PocketSphinx (``pocketsphinx`` on PyPI; its wheel ships a US-English acoustic model trained on
many human speakers and a phone language model) decodes each utterance in allphone mode: a
phone sequence with times, no words, no transcript. Each recognised phone becomes its Rhubarb
mouth shapes (:func:`avmap.frontend.phones.frame_shapes`, the rules the corpus's phone
alignments follow), one indicator per shape and frame, smoothed over +-2 frames (a Hann window
of 5 frames): the share of the last 50 ms around a frame spent in each shape. These
:data:`COLUMNS` join the 39 MFCCs (``frontend.phones: pocketsphinx``) in training and synthesis.

What it costs: English only (the model's phone set is ARPAbet; other languages come out as
the nearest English phones); 16 kHz audio (other rates are resampled; 8 kHz speech lacks the
band above 4 kHz the model expects); the whole utterance (the best phone path is known at its
end), so it is for offline synthesis: streaming refuses a model set trained with it; 0.05 x real time
on one core (``benchmarks/recognition.py``).
"""
from __future__ import annotations

import functools
import os

import numpy as np
from scipy.signal import resample_poly

from avmap.frontend import phones

#: The rate (Hz) of PocketSphinx's US-English acoustic model.
RATE = 16000
#: The phone-shape columns of a frame table, one per Rhubarb shape.
COLUMNS = tuple(f"ph_{s}" for s in phones.SHAPES)
#: Frames of the Hann window that smooths the shape indicators (centred: 2 frames each side).
SMOOTH = 5
#: The least std a phone-shape column is z-scored with: that of a shape heard in 1 % of the
#: training frames (sqrt(0.01 x 0.99) ~ 0.1), so that one never heard in training (std 0)
#: cannot make a huge feature of a new input that has it.
MIN_STD = 0.1
#: Frame step of the decoder (s).
STEP_S = 0.01
#: Decoder settings: language-model weight and beams as PocketSphinx's allphone example.
DECODER = {"lw": 2.0, "beam": 1e-10, "pbeam": 1e-10}


class RecognitionError(RuntimeError):
    """PocketSphinx is missing or failed; the message says which."""


@functools.lru_cache(maxsize=1)
def decoder():
    """One allphone decoder per process (loading the model takes ~0.5 s)."""
    try:
        import pocketsphinx
    except ImportError as e:     # pragma: no cover - a dependency of the package
        raise RecognitionError("frontend.phones: pocketsphinx needs the pocketsphinx "
                               "package (pip install pocketsphinx)") from e
    model = os.path.join(pocketsphinx.get_model_path(), "en-us")
    return pocketsphinx.Decoder(hmm=os.path.join(model, "en-us"),
                                allphone=os.path.join(model, "en-us-phone.lm.bin"),
                                samprate=RATE, loglevel="FATAL", **DECODER)


def pcm16(signal: np.ndarray, rate: int) -> bytes:
    """Float samples (N,) in [-1, 1] at ``rate`` Hz as 16-bit PCM at :data:`RATE`."""
    x = np.asarray(signal, np.float64)
    if rate != RATE:
        g = np.gcd(int(rate), RATE)
        x = resample_poly(x, RATE // g, int(rate) // g)
    return np.clip(np.round(x * 32767.0), -32768, 32767).astype("<i2").tobytes()


def recognise(signal: np.ndarray, rate: int) -> list[tuple[float, float, str]]:
    """The phones [(start s, end s, ARPAbet phone or "sil")] PocketSphinx hears in one
    utterance's samples (N,) at ``rate`` Hz, in time order (its fillers, e.g. +NSN+, are
    silence). The same samples are heard the same whatever was decoded before."""
    dec = decoder()
    dec.reinit_feat()      # the feature state (its live cepstral mean) of a fresh decoder
    dec.start_utt()
    dec.process_raw(pcm16(signal, rate), full_utt=True)
    dec.end_utt()
    out = []
    for seg in dec.seg():
        phone = seg.word.upper()
        if phone not in phones.ARPABET:
            phone = "sil"
        out.append((seg.start_frame * STEP_S, (seg.end_frame + 1) * STEP_S, phone))
    return out


def shape_frames(recognised: list[tuple[float, float, str]], times: np.ndarray) -> np.ndarray:
    """The smoothed shape indicators (T, len(COLUMNS)) at frame times ``times`` (T,) s of
    the phones ``recognised``: each row sums to 1."""
    shapes = phones.frame_shapes(recognised, times)
    onehot = (shapes[:, None] == np.array(phones.SHAPES)[None]).astype(np.float64)
    w = np.hanning(SMOOTH + 2)[1:-1]
    w /= w.sum()
    h = SMOOTH // 2
    padded = np.pad(onehot, ((h, h), (0, 0)), mode="edge")
    return np.stack([np.convolve(padded[:, k], w, mode="valid")
                     for k in range(onehot.shape[1])], axis=1)


def phone_features(signal: np.ndarray, rate: int, times: np.ndarray) -> np.ndarray:
    """:func:`shape_frames` of what PocketSphinx hears in ``signal`` at ``times`` (T,) s."""
    return shape_frames(recognise(signal, rate), times)
