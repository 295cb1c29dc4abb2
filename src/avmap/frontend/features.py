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
    level = PeakLevel(rate)
    for piece in blocks_of(np.asarray(x, float), rate):
        level.push(piece)
    return level.dbfs()


class PeakLevel:
    """:func:`peak_dbfs` of a signal fed in consecutive pieces (bounded memory)."""

    def __init__(self, rate: float):
        self.win, self.step = int(round(WIN_S * rate)), int(round(STEP_S * rate))
        self._held = np.zeros(0)         # the samples from the next window's start on
        self._windows, self._peak = 0, 0.0

    def push(self, piece: np.ndarray) -> None:
        held = np.concatenate([self._held, piece])
        k = (len(held) - self.win) // self.step + 1 if len(held) >= self.win else 0
        if k:
            self._level(held[:(k - 1) * self.step + self.win])
            self._windows += k
        self._held = held[k * self.step:]

    def _level(self, x: np.ndarray) -> None:
        power = np.convolve(x ** 2, np.ones(self.win) / self.win, mode="valid")[::self.step]
        self._peak = max(self._peak, float(power.max(initial=0.0)))

    def dbfs(self) -> float:
        """The level of the signal pushed so far (shorter than a window: zero-padded)."""
        if not self._windows:
            self._level(np.pad(self._held, (0, self.win - len(self._held))))
        return 10 * math.log10(self._peak) if self._peak > 0 else -math.inf


#: Seconds of audio the front end analyses at a time: on an input of any length its working
#: memory (frames, spectra, the samples read and resampled) is that of one block.
BLOCK_S = 30


def blocks_of(signal: np.ndarray, rate: float):
    """``signal`` (N,) as consecutive pieces of :data:`BLOCK_S` seconds (the last shorter)."""
    n = int(BLOCK_S * rate)
    return (signal[i:i + n] for i in range(0, len(signal), n))


def read_wav(path: str | Path, min_seconds: float = 0.2, notes: list[str] | None = None,
             allow_silent: bool = False) -> tuple[np.ndarray, int]:
    """Read a WAV file (or Ogg Vorbis / FLAC: :data:`SNDFILE_SUFFIXES`) as mono float
    samples; returns (samples (N,), rate in Hz): :class:`AudioFile`'s checks, all at once."""
    with AudioFile(path, min_seconds, notes, allow_silent) as f:
        x = f.read(0, f.n)
        f.finish()
    return x, f.rate


class AudioFile:
    """An audio file's samples as mono float64, a span at a time (a long file costs the memory
    of the span read): WAV memory-mapped (24-bit PCM and truncated files are read whole),
    Ogg Vorbis / FLAC through libsndfile (seeking).

    Any PCM bit depth (8, 16, 24, 32 bit) or float WAV is accepted; PCM is scaled to [-1, 1].
    Multi-channel files are averaged to mono (the documented rule: all channels carry the same
    voice). Raises AudioError naming the file when it is unreadable, empty, shorter than
    ``min_seconds``, sampled below 8 kHz (on opening), holds NaN or infinity (when read), or
    is silent (all samples zero, at :meth:`finish`; accepted with ``allow_silent``, as
    synthesis does: a pause is a normal input). Two problems are repaired or tolerated, logged
    as warnings at :meth:`finish` and appended to ``notes`` (one line each, for a QC table): a
    truncated file (its header announces more samples than it holds: the samples present are
    used) and float samples beyond +/-1 (used as is; they shift the log energy, not the
    cepstra)."""

    def __init__(self, path: str | Path, min_seconds: float = 0.2,
                 notes: list[str] | None = None, allow_silent: bool = False):
        self.path = Path(path)
        self.notes = [] if notes is None else notes
        self._first, self.allow_silent = len(self.notes), allow_silent
        self._snd, self._data = None, None
        self._counted, self._peak, self._over = 0, 0.0, 0
        sndfile, truncated = self.path.suffix.lower() in SNDFILE_SUFFIXES, False
        try:
            if sndfile:
                self._snd = _open_sndfile(self.path)
                self.rate, self.n = int(self._snd.samplerate), int(self._snd.frames)
            else:
                rate, self._data, truncated = _open_wav(self.path)
                self.rate, self.n = int(rate), int(self._data.shape[0] if self._data.size else 0)
        except FileNotFoundError:
            raise AudioError(f"{self.path}: {'audio' if sndfile else 'WAV'} file not found") \
                from None
        except AudioError:
            raise
        except Exception as exc:  # scipy raises ValueError, EOFError, struct.error ...
            raise AudioError(f"{self.path}: not a readable WAV file ({exc})") from None
        if self.n == 0:
            self.close()
            raise AudioError(f"{self.path}: WAV file has no samples")
        if self.rate < MIN_RATE:
            self.close()
            raise AudioError(f"{self.path}: sample rate {self.rate} Hz is below {MIN_RATE} Hz; "
                             "the 26-band mel filter bank needs at least 8 kHz")
        if truncated:
            self.notes.append(f"truncated WAV: the header announces more data than the file "
                              f"holds; the {self.n / self.rate:.3f} s present are used")
        if self.n < min_seconds * self.rate:
            self.close()
            raise AudioError(f"{self.path}: only {self.n / self.rate * 1000:.0f} ms of audio "
                             f"(at least {min_seconds * 1000:.0f} ms needed)")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        if self._snd is not None:
            self._snd.close()
        self._data = None

    def read(self, start: int, stop: int) -> np.ndarray:
        """Samples start..stop (mono float64); refuses NaN or infinity naming the file."""
        stop = min(stop, self.n)
        if self._snd is not None:
            self._snd.seek(start)
            data = self._snd.read(stop - start, dtype="float64", always_2d=False)
        else:
            data = self._data[start:stop]
        if data.dtype == np.uint8:
            x = (data.astype(np.float64) - 128.0) / 128.0
        elif np.issubdtype(data.dtype, np.integer):
            x = data.astype(np.float64) / float(np.iinfo(data.dtype).max)
        else:
            x = data.astype(np.float64)
        if x.ndim == 2:
            x = x.mean(axis=1)
        if not np.isfinite(x).all():
            raise AudioError(f"{self.path}: WAV samples contain NaN or infinity")
        new = np.abs(x[max(0, self._counted - start):])      # each sample counted once
        self._counted = max(self._counted, stop)
        self._peak = max(self._peak, float(new.max(initial=0.0)))
        self._over += int((new > 1.0).sum())
        return x

    def pieces(self, target: int | None = None):
        """The whole signal at ``target`` Hz (None: as it is) as :func:`blocks_of` pieces
        of :func:`to_rate` of it, resampled a block at a time: the same numbers (each block
        resampled with a second of the signal on either side, blocks starting at whole
        seconds, where the polyphase filter's phase is that of the whole signal's)."""
        if not target or target == self.rate:
            yield from (self.read(a, a + int(BLOCK_S * self.rate))
                        for a in range(0, self.n, int(BLOCK_S * self.rate)))
            return
        g = math.gcd(self.rate, int(target))
        up, down = int(target) // g, self.rate // g
        block, margin = BLOCK_S * self.rate, self.rate
        for a in range(0, self.n, block):
            lo, b = max(0, a - margin), min(self.n, a + block)
            y = resample_poly(self.read(lo, b + margin), up, down)
            first = (a - lo) * up // down
            yield y[first:first + (-(-b * up // down)) - a * up // down]

    def finish(self) -> None:
        """After the last read: refuse a silent file, note samples beyond +/-1, log the
        notes."""
        if self._peak == 0 and not self.allow_silent:
            raise AudioError(f"{self.path}: WAV file is silent (all samples are zero)")
        if self._over:
            self.notes.append(f"{self._over} float samples beyond +/-1 (peak "
                              f"{self._peak:.3g}); used as is")
        for note in self.notes[self._first:]:
            log.warning("%s: %s", self.path, note)


def _open_wav(path: Path):
    """(rate, samples (N,) or (N, C) as stored, truncated?) of a WAV file: the samples as
    :class:`_WavSpans` where scipy can memory-map them (not 24-bit PCM, not a truncated file),
    else read whole."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", wavfile.WavFileWarning)
        try:
            rate, data = wavfile.read(path, mmap=True)
            data = _WavSpans(path, data)
        except FileNotFoundError:
            raise
        except Exception:  # noqa: BLE001 - 24-bit, truncated, or unreadable: read it whole
            caught.clear()
            rate, data = wavfile.read(path)
    return rate, data, any("EOF prematurely" in str(w.message) for w in caught)


class _WavSpans:
    """A WAV file's sample array (N,) or (N, C), read span by span from the file (a
    memory-mapped array would count every page read in the process's resident memory)."""

    def __init__(self, path: Path, mapped: np.memmap):
        self.path, self.dtype, self.shape = path, mapped.dtype, mapped.shape
        self.size, self._offset = mapped.size, mapped.offset
        self._frame = mapped.dtype.itemsize * (mapped.shape[1] if mapped.ndim == 2 else 1)
        del mapped

    def __getitem__(self, span: slice) -> np.ndarray:
        start, stop, _ = span.indices(self.shape[0])
        n = max(0, stop - start)
        x = np.fromfile(self.path, self.dtype, n * (self._frame // self.dtype.itemsize),
                        offset=self._offset + start * self._frame)
        return x.reshape((n,) + self.shape[1:])


#: Compressed formats read through libsndfile (the ``soundfile`` package): Ogg Vorbis (what
#: Rhubarb 1.14 reads besides WAV) and FLAC. WAV stays with scipy (its truncated-file and
#: 24-bit handling above).
SNDFILE_SUFFIXES = (".ogg", ".oga", ".flac")


def _open_sndfile(path: Path):
    """An Ogg Vorbis or FLAC file opened with libsndfile (``soundfile.SoundFile``)."""
    import soundfile

    if not path.exists():
        raise FileNotFoundError(path)
    try:
        return soundfile.SoundFile(path)
    except (RuntimeError, soundfile.LibsndfileError) as exc:
        raise AudioError(f"{path}: not a readable {path.suffix[1:].upper()} file ({exc})") \
            from None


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
    feats = _own_columns(static_mfcc(blocks_of(signal, rate), rate, warp), front, deltas)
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


def _own_columns(static: np.ndarray, front, deltas: str) -> np.ndarray:
    """The columns a front end (an :mod:`avmap.frontend.encoders` record) takes from the
    statics (T, 13): all 39 MFCCs, or the log energy a00 alone."""
    return with_deltas(static, deltas) if front.mfcc else static[:, :1]


def file_features(audio_file: AudioFile, target: int | None = None, deltas: str = "centred",
                  cmvn: str = "none", warp: float = 1.0,
                  audio: str = "mfcc", progress=None) -> tuple[np.ndarray, int, float]:
    """:func:`utterance_features` of an :class:`AudioFile`'s samples at ``target`` Hz (None:
    its own rate) for a front end ``audio`` without an encoder and without phone features
    (:class:`FileFeatures`, gathered, then the per-utterance normalisation ``cmvn``):
    (features (T, D), samples at that rate, :func:`peak_dbfs` of them). ``progress(share)``
    after each block (share of the file read, 0..1)."""
    stream = FileFeatures(audio_file, target, deltas, warp, audio, progress)
    feats = np.vstack(list(stream))
    return normalise_utterance(feats, cmvn), stream.samples, stream.dbfs()


class FileFeatures:
    """:func:`utterance_features` (without per-utterance normalisation) of an
    :class:`AudioFile`'s samples at ``target`` Hz (None: its own rate), for a front end
    ``audio`` without an encoder, read, resampled and analysed a block at a time
    (:data:`BLOCK_S`): iterating yields the features of consecutive frames, blocks (n, D)
    that together equal the whole signal's (bounded memory on any length). ``frames`` (the
    total T) is known before the first block; ``samples`` (at that rate) and :meth:`dbfs`
    (:func:`peak_dbfs`) count what has been read so far. ``progress(share)`` after each block
    (share of the file read, 0..1)."""

    def __init__(self, audio_file: AudioFile, target: int | None = None,
                 deltas: str = "centred", warp: float = 1.0, audio: str = "mfcc",
                 progress=None):
        self.front = encoders.get(audio)
        if self.front.encoder:
            raise ValueError(f"the {audio} front end encodes the whole signal: read it whole")
        feature_lookahead(deltas)
        self.file, self.target, self.deltas, self.warp = audio_file, target, deltas, warp
        self.rate = target or audio_file.rate
        self.expected = -(-audio_file.n * self.rate // audio_file.rate)
        self.frames = frame_count(self.expected, self.rate)
        self.samples, self._level, self._progress = 0, PeakLevel(self.rate), progress

    def dbfs(self) -> float:
        """:func:`peak_dbfs` of the samples read so far."""
        return self._level.dbfs()

    def _pieces(self):
        for piece in self.file.pieces(self.target):
            self._level.push(piece)
            self.samples += len(piece)
            yield piece
            if self._progress is not None:
                self._progress(self.samples / self.expected)

    def __iter__(self):
        statics = static_blocks(self._pieces(), self.rate, self.warp)
        if not self.front.mfcc:
            yield from (s[:, :1] for s in statics)
            return
        yield from delta_blocks(statics, self.deltas)


#: Frames of context either side that make a block's deltas and delta-deltas those of the
#: whole signal (:data:`DELTA_N` for each, causal ones looking back twice as far).
DELTA_CONTEXT = 4 * DELTA_N


def delta_blocks(statics, deltas: str = "centred"):
    """:func:`with_deltas` of statics given as consecutive blocks (n, 13): consecutive blocks
    (m, 39) that together equal :func:`with_deltas` of all of them, each computed over the
    frames it needs (:data:`DELTA_CONTEXT` either side) alone."""
    c = DELTA_CONTEXT
    held, done = np.zeros((0, N_CEPS)), 0       # held: frames done - c .. ; done: emitted
    first = 0                                    # frame index of held[0]
    for block in statics:
        held = np.vstack([held, block])
        stop = first + len(held) - c             # frames whose right context has arrived
        if stop > done:
            out = with_deltas(held, deltas)
            yield out[done - first:stop - first]
            done = stop
            keep = max(0, done - c - first)
            held, first = held[keep:], first + keep
    if first + len(held) > done:
        yield with_deltas(held, deltas)[done - first:]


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
    return with_deltas(static_mfcc(blocks_of(signal, rate), rate, warp), deltas)


def with_deltas(static: np.ndarray, deltas: str = "centred") -> np.ndarray:
    """The statics (T, 13) with their deltas and delta-deltas (:data:`DELTAS`): (T, 39)."""
    feature_lookahead(deltas)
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


def log_energy(signal: np.ndarray, rate: float) -> np.ndarray:
    """The log frame energy (T,): feature a00 of every front end (MFCC's c0)."""
    return static_mfcc(blocks_of(signal, rate), rate)[:, 0]


def static_mfcc(pieces, rate: float, warp: float = 1.0) -> np.ndarray:
    """python_speech_features' mfcc with the settings of :func:`mfcc39` (appendEnergy, 26
    filters, lifter 22) through the filter bank of :func:`warped_filterbanks`, of the
    DC-blocked signal (:class:`DCBlocker`) given as consecutive ``pieces`` (e.g.
    :func:`blocks_of`): (T, N_CEPS), T = :func:`frame_count` of all the samples; with warp 1
    the same numbers as its ``mfcc`` of the DC-blocked signal (:func:`static_blocks`
    gathered)."""
    return np.vstack(list(static_blocks(pieces, rate, warp)) or [np.zeros((0, N_CEPS))])


def static_blocks(pieces, rate: float, warp: float = 1.0):
    """:func:`static_mfcc` a piece at a time: the statics (n, N_CEPS) of the frames each
    piece completes (the last block: the zero-padded end, as psf pads it)."""
    dc, fb = DCBlocker(rate), warped_filterbanks(nfft_for(rate), rate, warp)
    win, step = int(math.floor(WIN_S * rate + 0.5)), int(math.floor(STEP_S * rate + 0.5))
    held, last, n, made = np.zeros(0), None, 0, 0    # held: pre-emphasised, from next frame
    for piece in pieces:
        y = dc(piece)
        if not len(y):
            continue
        head = y[0] if last is None else y[0] - 0.97 * last   # psf keeps the first sample
        held = np.concatenate([held, [head], y[1:] - 0.97 * y[:-1]])
        last, n = y[-1], n + len(y)
        k = (len(held) - win) // step + 1 if len(held) >= win else 0
        if k:
            yield _statics(held[:(k - 1) * step + win], rate, fb)
            made += k
            held = held[k * step:]
    rest = frame_count(n, rate) - made
    if rest > 0:                                 # the end zero-padded, as psf pads it
        tail = np.zeros((rest - 1) * step + win)
        tail[:min(len(held), len(tail))] = held[:len(tail)]
        yield _statics(tail, rate, fb)


def _statics(pre: np.ndarray, rate: float, fb: np.ndarray) -> np.ndarray:
    """The statics (K, N_CEPS) of the K frames that tile the pre-emphasised samples ``pre``
    exactly ((K - 1) step + win of them), through the filter bank fb (26, nfft // 2 + 1)."""
    frames = sigproc.framesig(pre, WIN_S * rate, STEP_S * rate, np.hamming)
    pspec = sigproc.powspec(frames, nfft_for(rate))
    eps = np.finfo(float).eps
    energy = np.maximum(pspec.sum(1), eps)
    feat = np.log(np.maximum(pspec @ fb.T, eps))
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
        self._static, self._delta = _Recent(), _Recent()
        self._made = 0                 # frames whose features were returned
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
        while self._made < len(self._delta) and (
                (self._done and len(self._delta) == len(self._static))
                or self._made + self.ahead < len(self._delta)):
            t = self._made
            dd = self._delta_at(self._delta, t - self._lag, len(self._delta) - 1)
            out.append(np.concatenate([self._static[t], self._delta[t], dd]))
            self._made += 1
        # what later frames still read: their statics and deltas from DELTA_N before the
        # next delta's / feature's centre (a stream of any length holds a few frames)
        self._static.forget_before(min(self._made, len(self._delta) - self._lag - DELTA_N))
        self._delta.forget_before(self._made - self._lag - DELTA_N)
        return out


class _Recent:
    """The items appended so far, indexed from the first (``len`` counts them all), holding only
    those from :meth:`forget_before`'s index on."""

    def __init__(self):
        self._items, self._first = [], 0

    def __len__(self) -> int:
        return self._first + len(self._items)

    def __getitem__(self, i: int):
        if i < self._first:
            raise IndexError(f"item {i} was forgotten (items from {self._first} are held)")
        return self._items[i - self._first]

    def append(self, item) -> None:
        self._items.append(item)

    def forget_before(self, i: int) -> None:
        if i > self._first:
            del self._items[:i - self._first]
            self._first = i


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
