"""Signal-level voice transforms: what moves a demo speaker's audio beyond one synthesiser,
and what augments a corpus's training audio (:func:`random_voice`, :func:`augment`).

Each acts on float samples (N,) at ``rate`` Hz and is deterministic given its generator:

- :func:`warp_vocal_tract`: vocal-tract length warping by resampling: every frequency (formants
  and pitch) x ``factor``, every duration / ``factor``; the caller scales phoneme times alike.
- :func:`tilt`: a spectral tilt of ``db_per_octave`` about 1 kHz (zero phase), as voices differ
  in the slope of their glottal source and microphones in their response.
- :func:`reverberate`: a room: the direct sound plus an exponentially decaying diffuse tail
  whose energy falls by 60 dB in ``rt60_s`` (a synthetic room impulse response).
- :func:`add_noise`: pink (1/f) background noise at ``snr_db`` below the speech's power.
"""
from __future__ import annotations

from fractions import Fraction

import numpy as np
from scipy.signal import fftconvolve, resample_poly

#: The tilt's pivot (Hz) and the frequency below which it stays flat.
TILT_PIVOT_HZ, TILT_FLOOR_HZ = 1000.0, 100.0
#: The room's tail starts this long (s) after the direct sound; its energy relative to it.
REVERB_DELAY_S, REVERB_ENERGY = 0.005, 0.6


def warp_vocal_tract(x: np.ndarray, rate_in: int, rate_out: int, factor: float) -> np.ndarray:
    """``x`` at ``rate_in`` Hz played ``factor`` times faster and written at ``rate_out`` Hz:
    frequencies x factor (a vocal tract shorter by 1 / factor for factor > 1), duration /
    factor. factor is rounded to 1/200."""
    ratio = Fraction(int(rate_out), int(rate_in)) / Fraction(round(factor * 200), 200)
    return resample_poly(np.asarray(x, float), ratio.numerator, ratio.denominator)


def tilt(x: np.ndarray, rate: int, db_per_octave: float) -> np.ndarray:
    """``x`` with its spectrum tilted by ``db_per_octave`` (positive: brighter) about
    TILT_PIVOT_HZ, flat below TILT_FLOOR_HZ; the signal's RMS is kept."""
    if db_per_octave == 0:
        return np.asarray(x, float)
    spec = np.fft.rfft(x)
    f = np.maximum(np.fft.rfftfreq(len(x), 1.0 / rate), TILT_FLOOR_HZ)
    y = np.fft.irfft(spec * 10 ** (db_per_octave / 20 * np.log2(f / TILT_PIVOT_HZ)), len(x))
    return y * np.sqrt(np.mean(np.square(x)) / max(np.mean(np.square(y)), 1e-30))


def room_response(rate: int, rt60_s: float, rng: np.random.Generator) -> np.ndarray:
    """A synthetic room impulse response (L,): 1 (the direct sound) then, from REVERB_DELAY_S,
    Gaussian noise decaying by 60 dB in ``rt60_s`` with REVERB_ENERGY of the direct energy."""
    n = int(rt60_s * rate)
    delay = int(REVERB_DELAY_S * rate)
    t = np.arange(n) / rate
    tail = rng.normal(size=n) * np.exp(-6.9078 * t / rt60_s)
    tail *= np.sqrt(REVERB_ENERGY / max(np.sum(tail ** 2), 1e-30))
    return np.concatenate([[1.0], np.zeros(delay), tail])


def reverberate(x: np.ndarray, rate: int, rt60_s: float, rng: np.random.Generator) -> np.ndarray:
    """``x`` in a room of reverberation time ``rt60_s`` (0: dry), same length and RMS."""
    if rt60_s <= 0:
        return np.asarray(x, float)
    y = fftconvolve(x, room_response(rate, rt60_s, rng))[:len(x)]
    return y * np.sqrt(np.mean(np.square(x)) / max(np.mean(np.square(y)), 1e-30))


def pink_noise(n: int, rate: int, rng: np.random.Generator) -> np.ndarray:
    """Unit-RMS pink noise (power 1/f above 20 Hz), shape (n,)."""
    spec = np.fft.rfft(rng.normal(size=n))
    f = np.maximum(np.fft.rfftfreq(n, 1.0 / rate), 20.0)
    y = np.fft.irfft(spec / np.sqrt(f), n)
    return y / max(np.sqrt(np.mean(y ** 2)), 1e-30)


def speech_power(x: np.ndarray, rate: int) -> float:
    """Mean power of the active speech in ``x``: the 10 ms blocks within 30 dB of the
    loudest (ITU-T P.56 in spirit)."""
    step = max(1, int(0.01 * rate))
    blocks = np.asarray(x, float)[:len(x) // step * step].reshape(-1, step)
    power = np.mean(blocks ** 2, axis=1)
    return float(power[power >= power.max() * 1e-3].mean()) if power.max() > 0 else 0.0


def add_noise(x: np.ndarray, rate: int, snr_db: float, rng: np.random.Generator) -> np.ndarray:
    """``x`` plus pink noise ``snr_db`` below the active speech power (inf: none)."""
    if not np.isfinite(snr_db):
        return np.asarray(x, float)
    level = np.sqrt(speech_power(x, rate) / 10 ** (snr_db / 10))
    return x + level * pink_noise(len(x), rate, rng)


#: The ranges a training take's augmented copies draw from (:func:`random_voice`): vocal-tract
#: warp of the filter bank, spectral tilt (dB per octave), reverberation time (s; dry in
#: AUGMENT_DRY of the copies) and SNR of pink noise (dB).
AUGMENT_WARP, AUGMENT_TILT_DB, AUGMENT_RT60_S, AUGMENT_SNR_DB = (0.86, 1.16), (-4.0, 4.0), \
    (0.1, 0.6), (10.0, 40.0)
AUGMENT_DRY = 0.4


def random_voice(rng: np.random.Generator) -> dict:
    """One augmented copy's voice: {"warp", "tilt_db", "rt60_s", "snr_db"} drawn from the
    AUGMENT_* ranges (uniform)."""
    return {"warp": float(rng.uniform(*AUGMENT_WARP)),
            "tilt_db": float(rng.uniform(*AUGMENT_TILT_DB)),
            "rt60_s": 0.0 if rng.random() < AUGMENT_DRY else float(rng.uniform(*AUGMENT_RT60_S)),
            "snr_db": float(rng.uniform(*AUGMENT_SNR_DB))}


def augment(x: np.ndarray, rate: int, v: dict, rng: np.random.Generator) -> np.ndarray:
    """The samples ``x`` (float, (N,)) with the duration-preserving parts of the voice ``v``
    (:func:`random_voice`): tilt, room, noise; its ``warp`` belongs to the features
    (:func:`avmap.frontend.features.mfcc39`), which keeps the frames aligned with the lips."""
    y = reverberate(tilt(x, rate, v["tilt_db"]), rate, v["rt60_s"], rng)
    return add_noise(y, rate, v["snr_db"], rng)
