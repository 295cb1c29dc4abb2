"""Audio features: 12 MFCC + log energy, with deltas and delta-deltas, 39 dims every 10 ms.

Frame k covers samples [k * step, k * step + win) of the signal; its time stamp is the centre of
that window, ``k * STEP_S + WIN_S / 2`` seconds. Visual frames are resampled to the same times.
"""
from __future__ import annotations

import logging
import math
import warnings
from pathlib import Path

import numpy as np
from python_speech_features import delta
from python_speech_features import sigproc
from python_speech_features.base import get_filterbanks, lifter
from scipy.fftpack import dct
from scipy.io import wavfile
from scipy.signal import lfilter, resample_poly

from avmap.frontend import encoders, recognition, whisper

log = logging.getLogger(__name__)

WIN_S = 0.025
STEP_S = 0.01
N_CEPS = 13  # c0 is replaced by the log frame energy: 12 MFCC + 1 energy
DELTA_N = 2
N_FEATURES = 3 * N_CEPS
MIN_RATE = 8000
FEATURE_COLUMNS = encoders.MFCC_COLUMNS

#: How deltas are taken: "centred" (the usual regression over frames t-2..t+2, and t-4..t+4
#: for the delta-deltas: 4 frames of look-ahead) or "causal" (the same regressions delayed,
#: so the features of frame t need no audio after frame t).
DELTAS = ("centred", "causal")

#: Per-utterance feature normalisation: "none", "mean" (cepstral mean normalisation: each of
#: the 39 columns minus its mean over the utterance) or "meanvar" (also divided by its std).
#: Either needs the whole utterance, so it is for offline synthesis only.
CMVN = ("none", "mean", "meanvar")


#: Per-speaker normalisation of the features: "none" or "meanvar" (each column minus its mean
#: over all of a speaker's audio, divided by its std: cepstral mean and variance normalisation
#: per speaker). A new voice's statistics come from its own audio: the whole input offline, a
#: running estimate starting from the training speakers' statistics when streaming.
SPEAKER_NORM = ("none", "meanvar")
#: Frames of weight the training speakers' statistics carry in the running estimate (3 s).
SPEAKER_PRIOR_FRAMES = 300


#: The front end's high-pass (Hz) before the pre-emphasis: below any voice's fundamental
#: (>= 50 Hz), it takes a recording's DC offset away (Rhubarb subtracts it too): a 1 % offset
#: had turned silent pauses into mouth shapes.
DC_CUTOFF_HZ = 20.0


class DCBlocker:
    """The first-order high-pass y[n] = x[n] - x[n-1] + a y[n-1], a = exp(-2 pi
    :data:`DC_CUTOFF_HZ` / rate), as if the signal had stood at its first sample before it (a
    constant offset gives 0 from the start). Fed in pieces of any size, it gives the output of
    the whole signal (the state carries over)."""

    def __init__(self, rate: float):
        self.a = math.exp(-2 * math.pi * DC_CUTOFF_HZ / rate)
        self._state = None

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """The filtered samples (N,) of the next N samples x (N,) of the signal."""
        x = np.asarray(x, dtype=np.float64)
        if len(x) == 0:
            return x
        if self._state is None:
            self._state = np.array([-x[0]])
        y, self._state = lfilter([1.0, -1.0], [1.0, -self.a], x, zi=self._state)
        return y


#: Phone features beside the MFCCs (``frontend.phone_features``): "none" or "pocketsphinx"
#: (the mouth shapes of the phones PocketSphinx recognises, :mod:`avmap.frontend.recognition`;
#: offline only).
PHONE_FEATURES = ("none", "pocketsphinx")


def audio_columns(phone_features: str = "none", audio: str = "mfcc",
                  reduced: int | None = None) -> list[str]:
    """The audio columns of a frame table: those of the front end ``audio``
    (:mod:`avmap.frontend.encoders`; "mfcc": the 39 MFCC features; an encoder: the log energy
    and its ``reduced`` dims), then with
    ``phone_features`` "pocketsphinx" the phone-shape columns
    (:data:`avmap.frontend.recognition.COLUMNS`)."""
    if phone_features not in PHONE_FEATURES:
        raise ValueError(f"frontend.phone_features: {phone_features!r} is not one of "
                         f"{PHONE_FEATURES}")
    return encoders.get(audio).columns(reduced) + (list(recognition.COLUMNS)
                                            if phone_features != "none" else [])


def speaker_statistics(feats: np.ndarray) -> dict:
    """{"mean": (39,), "std": (39,)} lists of one speaker's MFCC features (the first 39
    columns of ``feats`` (T, D)), all frames."""
    feats = feats[:, :N_FEATURES]
    return {"mean": feats.mean(0).tolist(), "std": np.maximum(feats.std(0), 1e-6).tolist()}


def speaker_normalise(feats: np.ndarray, stats: dict) -> np.ndarray:
    """Features (T, D) with their first 39 (the MFCCs) normalised by a speaker's statistics
    (:func:`speaker_statistics`); phone columns after them are left as they are."""
    out = np.array(feats, dtype=np.float64)
    out[..., :N_FEATURES] = ((out[..., :N_FEATURES] - np.asarray(stats["mean"]))
                             / np.asarray(stats["std"]))
    return out


class RunningSpeakerNorm:
    """Per-speaker normalisation while listening: the mean and std of the frames heard so far,
    starting from ``prior`` ({"mean", "std"}, e.g. the training speakers' average) with the
    weight of ``prior_frames`` frames. ``__call__(frame (39,))`` -> the normalised frame."""

    def __init__(self, prior: dict, prior_frames: int = SPEAKER_PRIOR_FRAMES):
        m, sd = np.asarray(prior["mean"], float), np.asarray(prior["std"], float)
        self._n = float(prior_frames)
        self._sum = m * self._n
        self._sq = (sd ** 2 + m ** 2) * self._n

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        self._n += 1
        self._sum += frame
        self._sq += frame ** 2
        mean = self._sum / self._n
        std = np.sqrt(np.maximum(self._sq / self._n - mean ** 2, 1e-12))
        return (frame - mean) / np.maximum(std, 1e-6)


def feature_lookahead(deltas: str) -> int:
    """Frames of audio beyond frame t that frame t's features need."""
    if deltas not in DELTAS:
        raise ValueError(f"deltas {deltas!r} is not one of {DELTAS}")
    return 2 * DELTA_N if deltas == "centred" else 0


def lookahead_s(audio: str = "mfcc", deltas: str = "centred") -> float:
    """Audio (s) after a frame's time stamp that the front end ``audio`` needs for the frame's
    features: the MFCCs' half analysis window and delta look-ahead (the log energy alone: the
    half window), or the encoder's (:attr:`avmap.frontend.encoders.Encoder.lookahead_s`) when
    later."""
    front = encoders.get(audio)
    own = WIN_S / 2 + (feature_lookahead(deltas) * STEP_S if front.mfcc else 0.0)
    return max(own, front.lookahead_s)


class AudioError(ValueError):
    """An audio file that cannot be turned into features; the message names the file."""


def frame_count(n_samples: int, rate: float) -> int:
    """Number of 10 ms frames python_speech_features makes of ``n_samples`` at ``rate`` Hz."""
    win = int(math.floor(WIN_S * rate + 0.5))  # python_speech_features rounds half up
    step = int(math.floor(STEP_S * rate + 0.5))
    if n_samples <= win:
        return 1
    return 1 + int(math.ceil((n_samples - win) / step))


def frame_times(n_frames: int) -> np.ndarray:
    """Time stamps (s) of frames 0..n_frames-1: the centres of their analysis windows."""
    return np.arange(n_frames) * STEP_S + WIN_S / 2


def speech_frames(log_energy: np.ndarray) -> np.ndarray:
    """Which frames (T,) of a take hold speech: log energy (feature a00) above
    p5 + 0.5 (p95 - p5) of the take's own (robust to its recording level and noise floor)."""
    p5, p95 = np.percentile(log_energy, [5, 95])
    return np.asarray(log_energy) > p5 + 0.5 * (p95 - p5)


#: A clip whose loudest 25 ms window stays below this level (RMS, dB re full scale) holds no
#: sound: digital silence or a low noise floor (speech peaks near -20 .. -3 dBFS).
SILENCE_DBFS = -60.0


def peak_dbfs(x: np.ndarray, rate: float) -> float:
    """The RMS level (dBFS; -inf for digital silence) of the loudest 25 ms analysis window of
    the samples x (N,) in [-1, 1], windows 10 ms apart."""
    win, step = int(round(WIN_S * rate)), int(round(STEP_S * rate))
    x = np.asarray(x, float)
    if len(x) < win:
        x = np.pad(x, (0, win - len(x)))
    power = np.convolve(x ** 2, np.ones(win) / win, mode="valid")[::step]
    peak = float(power.max(initial=0.0))
    return 10 * math.log10(peak) if peak > 0 else -math.inf


def read_wav(path: str | Path, min_seconds: float = 0.2, notes: list[str] | None = None,
             allow_silent: bool = False) -> tuple[np.ndarray, int]:
    """Read a WAV file (or Ogg Vorbis / FLAC: :data:`SNDFILE_SUFFIXES`) as mono float
    samples; returns (samples (N,), rate in Hz).

    Any PCM bit depth (8, 16, 24, 32 bit) or float WAV is accepted; PCM is scaled to [-1, 1].
    Multi-channel files are averaged to mono (the documented rule: all channels carry the same
    voice). Raises AudioError naming the file when it is unreadable, empty, shorter than
    ``min_seconds``, silent (all samples zero; accepted with ``allow_silent``, as synthesis
    does: a pause is a normal input), or sampled below 8 kHz. Two problems are repaired or tolerated,
    logged as warnings and appended to ``notes`` (one line each, for a QC table): a truncated
    file (its header announces more samples than it holds: the samples present are used) and
    float samples beyond +/-1 (used as is; they shift the log energy, not the cepstra).
    """
    path = Path(path)
    notes = [] if notes is None else notes
    first = len(notes)
    caught, sndfile = [], path.suffix.lower() in SNDFILE_SUFFIXES
    try:
        if sndfile:
            rate, data = _read_sndfile(path)
        else:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", wavfile.WavFileWarning)
                rate, data = wavfile.read(path)
    except FileNotFoundError:
        raise AudioError(f"{path}: {'audio' if sndfile else 'WAV'} file not found") from None
    except AudioError:
        raise
    except Exception as exc:  # scipy raises ValueError, EOFError, struct.error ...
        raise AudioError(f"{path}: not a readable WAV file ({exc})") from None
    if data.size == 0:
        raise AudioError(f"{path}: WAV file has no samples")
    if rate < MIN_RATE:
        raise AudioError(f"{path}: sample rate {rate} Hz is below {MIN_RATE} Hz; the 26-band "
                         "mel filter bank needs at least 8 kHz")
    if any("EOF prematurely" in str(w.message) for w in caught):
        notes.append(f"truncated WAV: the header announces more data than the file holds; "
                     f"the {data.shape[0] / rate:.3f} s present are used")
    if data.dtype == np.uint8:
        x = (data.astype(np.float64) - 128.0) / 128.0
    elif np.issubdtype(data.dtype, np.integer):
        x = data.astype(np.float64) / float(np.iinfo(data.dtype).max)
    else:
        x = data.astype(np.float64)
    if x.ndim == 2:
        x = x.mean(axis=1)
    if len(x) < min_seconds * rate:
        raise AudioError(f"{path}: only {len(x) / rate * 1000:.0f} ms of audio "
                         f"(at least {min_seconds * 1000:.0f} ms needed)")
    if not np.isfinite(x).all():
        raise AudioError(f"{path}: WAV samples contain NaN or infinity")
    if np.abs(x).max() == 0 and not allow_silent:
        raise AudioError(f"{path}: WAV file is silent (all samples are zero)")
    over = int((np.abs(x) > 1.0).sum())
    if over:
        notes.append(f"{over} float samples beyond +/-1 (peak {np.abs(x).max():.3g}); used as is")
    for note in notes[first:]:
        log.warning("%s: %s", path, note)
    return x, int(rate)


#: Compressed formats read through libsndfile (the ``soundfile`` package): Ogg Vorbis (what
#: Rhubarb 1.14 reads besides WAV) and FLAC. WAV stays with scipy (its truncated-file and
#: 24-bit handling above).
SNDFILE_SUFFIXES = (".ogg", ".oga", ".flac")


def _read_sndfile(path: Path) -> tuple[int, np.ndarray]:
    """(rate, samples (N,) or (N, C) float64 in [-1, 1]) of an Ogg Vorbis or FLAC file."""
    import soundfile

    if not path.exists():
        raise FileNotFoundError(path)
    try:
        data, rate = soundfile.read(path, dtype="float64", always_2d=False)
    except (RuntimeError, soundfile.LibsndfileError) as exc:
        raise AudioError(f"{path}: not a readable {path.suffix[1:].upper()} file ({exc})") \
            from None
    return int(rate), data


def wav_rate(path: str | Path) -> int | None:
    """Sample rate (Hz) in a WAV file's header, without reading its samples; None when the
    file is missing or unreadable (its own take reports that)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", wavfile.WavFileWarning)
            try:
                return int(wavfile.read(path, mmap=True)[0])
            except ValueError:                      # 24-bit PCM cannot be memory-mapped
                return int(wavfile.read(path)[0])
    except Exception:  # noqa: BLE001 - any unreadable file: its take fails with the reason
        return None


def to_rate(x: np.ndarray, rate: int, target: int | None) -> tuple[np.ndarray, int]:
    """Samples (N,) at ``rate`` Hz resampled to ``target`` Hz (polyphase; None: unchanged).

    MFCCs depend on the sample rate (the mel bands reach half of it), so audio synthesised
    with a model set must be at the rate the models were trained on.
    """
    if not target or target == rate:
        return x, rate
    g = math.gcd(int(rate), int(target))
    return resample_poly(x, int(target) // g, int(rate) // g), int(target)


def normalise_utterance(feats: np.ndarray, mode: str = "none") -> np.ndarray:
    """Features (T, 39) of one utterance after per-utterance normalisation ``mode`` (CMVN)."""
    if mode not in CMVN:
        raise ValueError(f"cmvn {mode!r} is not one of {CMVN}")
    if mode == "none":
        return feats
    out = feats - feats.mean(axis=0)
    return out / np.maximum(feats.std(axis=0), 1e-6) if mode == "meanvar" else out


def utterance_features(signal: np.ndarray, rate: float, deltas: str = "centred",
                       cmvn: str = "none", warp: float = 1.0, phone_features: str = "none",
                       shapes: np.ndarray | None = None, audio: str = "mfcc",
                       basis: dict | None = None, encoder_dir: str | None = None) -> np.ndarray:
    """The audio features (T, len(audio_columns(phone_features, audio))) of one utterance's
    samples as the front end computes them, T = :func:`frame_count`: with ``audio`` "mfcc"
    :func:`mfcc39` (with the filter bank's vocal-tract ``warp``), with "whisper-base" the
    log energy and the encoder's states reduced by ``basis``, with "mfcc+whisper-base" both
    (:func:`avmap.frontend.whisper.reduced`; the signal at 16 kHz, weights from
    ``encoder_dir`` or the installed wheels); then the per-utterance normalisation ``cmvn``;
    with ``phone_features`` "pocketsphinx" the phone-shape columns beside them
    (:func:`avmap.frontend.recognition.phone_features` of the signal as it is, or ``shapes``
    (T, 9) when the caller has them, e.g. for several warps of one signal)."""
    front = encoders.get(audio)
    if not front.mfcc and warp != 1.0:
        raise ValueError(f"a vocal-tract warp ({warp}) is a filter-bank option of the MFCCs; "
                         f"the {audio} front end hears the voice as it is")
    feats = mfcc39(signal, rate, deltas, warp) if front.mfcc else \
        log_energy(signal, rate)[:, None]
    if front.encoder:
        x16, _ = to_rate(signal, int(rate), whisper.RATE)
        feats = np.hstack([feats, whisper.reduced(x16, basis, frame_times(len(feats)),
                                                  encoder_dir, front.chunking)])
    feats = normalise_utterance(feats, cmvn)
    if phone_features == "none":
        return feats
    if shapes is None:
        shapes = recognition.phone_features(signal, rate, frame_times(len(feats)))
    return np.hstack([feats, shapes])


def nfft_for(rate: float) -> int:
    """Smallest power of two holding a whole 25 ms window at ``rate`` Hz (2048 at 44.1 kHz)."""
    return 1 << int(math.ceil(math.log2(WIN_S * rate)))


def mfcc39(signal: np.ndarray, rate: float, deltas: str = "centred",
           warp: float = 1.0) -> np.ndarray:
    """39-dim features, shape (frame_count(len(signal), rate), 39).

    Columns: log energy + c1..c12 (Hamming window, 26 mel bands, pre-emphasis 0.97), then
    their deltas and delta-deltas over +-2 frames, centred or causal (see :data:`DELTAS`).
    warp: vocal-tract length warp of the filter bank (:func:`warped_filterbanks`); 1: none.
    """
    feature_lookahead(deltas)
    static = _static_mfcc(signal, rate, warp)
    step = _delta if deltas == "centred" else _causal_delta
    d1 = step(static)
    return np.hstack([static, d1, step(d1)])


#: Below this share of the Nyquist frequency the VTLN warp is linear (f / warp); above it a
#: second linear piece maps the Nyquist frequency onto itself (the HTK-style piecewise warp).
WARP_CUTOFF = 0.8


def warped_filterbanks(nfft: int, rate: float, warp: float) -> np.ndarray:
    """The 26 mel filters (26, nfft // 2 + 1) read through a vocal-tract length warp: a bin at
    frequency f of the input counts as frequency h(f) = f / warp of the unwarped filter bank
    (piecewise linear, :data:`WARP_CUTOFF`), so a voice whose formants are ``warp`` times
    another's gives that voice's features. warp 1: python_speech_features' own filters."""
    fb = get_filterbanks(26, nfft, rate, 0, rate / 2)
    if warp == 1.0:
        return fb
    nyq = rate / 2
    f = np.linspace(0, nyq, fb.shape[1])
    cut = WARP_CUTOFF * nyq * min(1.0, warp)
    h = np.where(f <= cut, f / warp, cut / warp + (f - cut) * (nyq - cut / warp) / (nyq - cut))
    return np.stack([np.interp(h, f, band) for band in fb])


def _power_spectra(signal: np.ndarray, rate: float) -> np.ndarray:
    """Power spectra (T, nfft // 2 + 1) of the DC-blocked (:class:`DCBlocker`),
    pre-emphasised (0.97), Hamming-windowed 25 ms frames every 10 ms, as python_speech_features'
    mfcc computes them."""
    frames = sigproc.framesig(sigproc.preemphasis(DCBlocker(rate)(signal), 0.97), WIN_S * rate,
                              STEP_S * rate, np.hamming)
    return sigproc.powspec(frames, nfft_for(rate))


def log_energy(signal: np.ndarray, rate: float) -> np.ndarray:
    """The log frame energy (T,): feature a00 of every front end (MFCC's c0)."""
    return np.log(np.maximum(_power_spectra(signal, rate).sum(1), np.finfo(float).eps))


def _static_mfcc(signal: np.ndarray, rate: float, warp: float = 1.0) -> np.ndarray:
    """python_speech_features' mfcc with the settings of :func:`mfcc39` (appendEnergy, 26
    filters, lifter 22) through the filter bank of :func:`warped_filterbanks`: (T, N_CEPS);
    with warp 1 the same numbers as its ``mfcc``."""
    nfft = nfft_for(rate)
    pspec = _power_spectra(signal, rate)
    eps = np.finfo(float).eps
    energy = np.maximum(pspec.sum(1), eps)
    feat = np.log(np.maximum(pspec @ warped_filterbanks(nfft, rate, warp).T, eps))
    feat = lifter(dct(feat, type=2, axis=1, norm="ortho")[:, :N_CEPS], 22)
    feat[:, 0] = np.log(energy)
    return feat


def _delta(seq: np.ndarray) -> np.ndarray:
    """python_speech_features' delta over +-DELTA_N frames (edges repeated): (T, D)."""
    return delta(seq, DELTA_N)


def _causal_delta(seq: np.ndarray) -> np.ndarray:
    """The delta of frame t - DELTA_N, the first frame repeated before the start: (T, D).

    Uses frames t - 2 DELTA_N .. t only.
    """
    return delta(np.concatenate([np.repeat(seq[:1], DELTA_N, 0), seq]), DELTA_N)[:len(seq)]


class StreamingFeatures:
    """:func:`mfcc39` computed incrementally: push samples as they arrive, get each frame's
    39-dim feature as soon as it is final (equal to the offline features of the whole signal).

    A frame's static coefficients need its 25 ms window; with centred deltas its deltas need
    2 frames ahead and the delta-deltas 4, so frame k is final once the window of frame k + 4
    has arrived (or at :meth:`flush`, where the signal end is padded as python_speech_features
    does); with causal deltas frame k is final with its own window.
    """

    PREEMPH = 0.97

    def __init__(self, rate: float, deltas: str = "centred"):
        self.rate = rate
        self.ahead = feature_lookahead(deltas) // 2      # frames ahead per delta stage
        self._lag = DELTA_N - self.ahead                 # a causal delta is centred earlier
        self.win = int(math.floor(WIN_S * rate + 0.5))
        self.step = int(math.floor(STEP_S * rate + 0.5))
        self._nfft = nfft_for(rate)
        fb = get_filterbanks(26, self._nfft, rate, 0, rate / 2)      # (26, nfft // 2 + 1)
        nonzero = fb != 0
        from avmap.frontend import _mel   # here: the front end's batch jobs need no numba import
        self._mel_cepstrum = _mel.mel_cepstrum
        self._fb_lo = nonzero.argmax(axis=1)
        width = int((fb.shape[1] - nonzero[:, ::-1].argmax(axis=1) - self._fb_lo).max())
        self._fb_w = np.zeros((len(fb), width))          # each filter's band of bins
        for j, lo in enumerate(self._fb_lo):
            band = fb[j, lo:lo + width]
            self._fb_w[j, :len(band)] = band
        self._window = np.hamming(self.win)
        # the orthonormal DCT-II of the 26 log filter-bank energies, first N_CEPS rows, with
        # the lifter folded in: (26, N_CEPS)
        self._cepstra = dct(np.eye(26), type=2, axis=0, norm="ortho")[:N_CEPS].T * \
            lifter(np.ones((1, N_CEPS)), 22)
        self._k = np.arange(-DELTA_N, DELTA_N + 1)
        self._denominator = 2 * sum(i ** 2 for i in range(1, DELTA_N + 1))
        self._dc = DCBlocker(rate)
        self._buf = np.zeros(0)        # pre-emphasised samples from frame self._next on
        self._last = None              # last raw sample, for the pre-emphasis
        self._n = 0                    # samples pushed
        self._next = 0                 # next frame whose statics are to be computed
        self._static, self._delta, self._feat = [], [], []
        self._done = False

    @property
    def frames(self) -> int:
        """Frames of the samples pushed so far once flushed (:func:`frame_count`)."""
        return frame_count(self._n, self.rate)

    def _static_of(self, frame: np.ndarray) -> np.ndarray:
        """python_speech_features' mfcc of one pre-emphasised frame (13,): the FFT here, the
        rest in :func:`avmap.frontend._mel.mel_cepstrum` (filter bank, DCT and lifter built once;
        building the bank per frame cost 0.7 ms, and numpy's steps ~20 us a frame)."""
        out = np.empty(N_CEPS)
        self._mel_cepstrum(np.fft.rfft(frame * self._window, self._nfft), self._nfft,
                           self._fb_lo, self._fb_w, self._cepstra, out)
        return out

    def push(self, samples: np.ndarray) -> list[np.ndarray]:
        """Add mono float samples; returns the features (39,) that became final, in order."""
        x = self._dc(samples)
        if len(x) == 0:
            return []
        prev = x[0] if self._last is None else self._last  # psf keeps the first sample as is
        pre = np.concatenate([[x[0] - (0.0 if self._last is None else self.PREEMPH * prev)],
                              x[1:] - self.PREEMPH * x[:-1]])
        self._last = x[-1]
        self._n += len(x)
        self._buf = np.concatenate([self._buf, pre])
        while len(self._buf) >= self.win:
            self._static.append(self._static_of(self._buf[:self.win]))
            self._buf = self._buf[self.step:]
            self._next += 1
        return self._advance()

    def flush(self) -> list[np.ndarray]:
        """End of the signal: the remaining frames (zero-padded like python_speech_features)."""
        total = self.frames
        while self._next < total:
            frame = np.zeros(self.win)
            part = self._buf[:self.win]
            frame[:len(part)] = part
            self._static.append(self._static_of(frame))
            self._buf = self._buf[self.step:]
            self._next += 1
        self._done = True
        return self._advance()

    def _delta_at(self, seq: list[np.ndarray], t: int, last: int) -> np.ndarray:
        """python_speech_features' delta of frame t of ``seq`` (frames beyond 0..last
        repeat the edge ones), as it computes it."""
        rows = np.array([seq[min(max(i, 0), last)] for i in range(t - DELTA_N, t + DELTA_N + 1)])
        return np.dot(self._k, rows) / self._denominator

    def _advance(self) -> list[np.ndarray]:
        out = []
        while len(self._delta) < len(self._static) and (
                self._done or len(self._delta) + self.ahead < len(self._static)):
            self._delta.append(self._delta_at(self._static, len(self._delta) - self._lag,
                                              len(self._static) - 1))
        while len(self._feat) < len(self._delta) and (
                (self._done and len(self._delta) == len(self._static))
                or len(self._feat) + self.ahead < len(self._delta)):
            t = len(self._feat)
            dd = self._delta_at(self._delta, t - self._lag, len(self._delta) - 1)
            self._feat.append(np.concatenate([self._static[t], self._delta[t], dd]))
            out.append(self._feat[-1])
        return out


class StreamingAudio:
    """:func:`utterance_features` of a streamable front end ``audio``
    (:mod:`avmap.frontend.encoders`) computed as the audio arrives: push samples, get each
    frame's features (D,) once final, equal to the offline ones of the whole signal. The MFCCs
    (or their log energy a00 alone) come from :class:`StreamingFeatures`, an encoder's columns
    from :class:`avmap.frontend.whisper.LiveReduced` (``basis``: the model set's; the audio at
    its 16 kHz); a frame leaves when both of its parts are final."""

    def __init__(self, rate: float, deltas: str = "centred", audio: str = "mfcc",
                 basis: dict | None = None, encoder_dir: str | None = None):
        self.front = encoders.get(audio)
        if not self.front.streamable:
            raise ValueError(f"the {audio} front end needs seconds of audio on both sides of a "
                             "frame: it cannot stream")
        self._mfcc = StreamingFeatures(rate, deltas)
        self.win, self.step = self._mfcc.win, self._mfcc.step
        self._encoder = None
        if self.front.encoder:
            if int(rate) != self.front.rate:
                raise ValueError(f"the {audio} front end hears {self.front.rate} Hz audio, "
                                 f"not {rate} Hz: resample the input")
            self._encoder = whisper.LiveReduced(basis, WIN_S / 2, STEP_S, encoder_dir)
        self._own: list[np.ndarray] = []       # final MFCC rows waiting for their encoder part
        self._enc: list[np.ndarray] = []       # ... and the reverse

    def push(self, samples: np.ndarray) -> list[np.ndarray]:
        """Add mono float samples; returns the features of the frames that became final."""
        own = self._mfcc.push(samples)
        enc = self._encoder.push(samples) if self._encoder else None
        return self._pair(own, enc)

    def flush(self) -> list[np.ndarray]:
        """End of the signal: the remaining frames."""
        own = self._mfcc.flush()
        enc = (self._encoder.flush(self._mfcc.frames)
               if self._encoder else None)
        return self._pair(own, enc)

    def _pair(self, own: list[np.ndarray], enc: list[np.ndarray] | None) -> list[np.ndarray]:
        if not self.front.mfcc:
            own = [f[:1] for f in own]
        if enc is None:
            return own
        self._own += own
        self._enc += enc
        k = min(len(self._own), len(self._enc))
        out = [np.concatenate([a, b]) for a, b in zip(self._own[:k], self._enc[:k])]
        self._own, self._enc = self._own[k:], self._enc[k:]
        return out
