"""The streaming front end's compiled mel cepstrum (:mod:`avmap.frontend.features`)."""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def mel_cepstrum(spec, nfft, lo, weights, cepstra, out):
    """One frame's MFCCs as python_speech_features' mfcc (appendEnergy) makes them, from the
    frame's spectrum spec (nfft // 2 + 1,) complex: the power spectrum |spec| ** 2 / nfft
    through the mel filter bank (filter j weights the bins lo[j], lo[j] + 1, ... by
    weights[j] (F, B), zero-padded: each filter's band, not all bins), the logs of the F
    energies (floored at the float eps, as the offline front end floors them: a DC-blocked
    silence is not exactly 0) times cepstra (F, C), and c0 replaced by the log of the frame's
    energy; into out (C,)."""
    eps = np.finfo(np.float64).eps
    nb = spec.shape[0]
    power = np.empty(nb)
    energy = 0.0
    for b in range(nb):                   # |z| ** 2 as re ** 2 + im ** 2 (numpy: hypot, squared)
        power[b] = (spec[b].real ** 2 + spec[b].imag ** 2) / nfft
        energy += power[b]
    f, c = cepstra.shape
    out[:] = 0.0
    for j in range(f):
        e = 0.0
        for k in range(min(weights.shape[1], nb - lo[j])):
            e += power[lo[j] + k] * weights[j, k]
        e = np.log(max(e, eps))
        for i in range(c):
            out[i] += e * cepstra[j, i]
    out[0] = np.log(max(energy, eps))
