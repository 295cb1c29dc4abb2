"""Speech synthesis for the demo corpus: espeak-ng (formant synthesis) and Festival (voices
built from recordings of people).

- :class:`Espeak`: espeak-ng's C library (bundled by espeakng-loader), driven with ctypes in
  synchronous mode with phoneme events, which gives every phoneme's start (in samples of
  the 22050 Hz output) beside the audio itself;
- :class:`Festival`: a Festival voice (Debian's ``festival`` with e.g. ``festvox-kallpc16k``,
  ``festvox-kdlpc16k``: diphones of two men; ``festvox-us-slt-hts``: an HTS voice of CMU
  ARCTIC's slt, a woman) through its command line, one process per utterance: each segment's
  end time gives the phoneme starts.

:func:`engine` picks one by the voice's name (``festival:<voice>``: Festival).
"""
from __future__ import annotations

import ctypes
import functools
import re
import shutil
import subprocess
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.io import wavfile

_EVENT_LIST_TERMINATED = 0
_EVENT_PHONEME = 7
_AUDIO_OUTPUT_SYNCHRONOUS = 2
_INIT_PHONEME_EVENTS = 0x0001
_INIT_DONT_EXIT = 0x8000
_POS_CHARACTER = 1
_CHARS_UTF8 = 1
_SSML = 0x10
_PARAM_RATE = 1
_PARAM_PITCH = 3
_PARAM_RANGE = 4


class _Event(ctypes.Structure):
    _fields_ = [
        ("type", ctypes.c_int),
        ("unique_identifier", ctypes.c_uint),
        ("text_position", ctypes.c_int),
        ("length", ctypes.c_int),
        ("audio_position", ctypes.c_int),
        ("sample", ctypes.c_int),
        ("user_data", ctypes.c_void_p),
        ("id", ctypes.c_char * 8),
    ]


_Callback = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_short), ctypes.c_int,
                             ctypes.POINTER(_Event))


@dataclass
class Speech:
    """One synthesised utterance.

    audio: int16 samples, shape (N,), at ``rate`` Hz.
    phonemes: list of (espeak phoneme name without stress marks, start time in s).
    """

    audio: np.ndarray
    rate: int
    phonemes: list[tuple[str, float]]


class Espeak:
    """A process-wide espeak-ng engine (the C library is a singleton, hence the lock)."""

    #: espeak-ng reads SSML (per-word rates, pauses: :func:`avmap.demo.realism.speech_markup`).
    takes_markup = True

    _lock = threading.Lock()
    _lib = None
    _rate = None

    def __init__(self, voice: str = "en-us"):
        with Espeak._lock:
            if Espeak._lib is None:
                import espeakng_loader

                lib = ctypes.cdll.LoadLibrary(espeakng_loader.get_library_path())
                lib.espeak_TextToPhonemes.restype = ctypes.c_char_p
                rate = lib.espeak_Initialize(_AUDIO_OUTPUT_SYNCHRONOUS, 0,
                                             espeakng_loader.get_data_path().encode(),
                                             _INIT_PHONEME_EVENTS | _INIT_DONT_EXIT)
                if rate <= 0:
                    raise RuntimeError("espeak-ng failed to initialise")
                Espeak._lib, Espeak._rate = lib, rate
            if Espeak._lib.espeak_SetVoiceByName(voice.encode()) != 0:
                raise ValueError(f"espeak-ng has no voice {voice!r}")
        self.voice = voice

    @property
    def rate(self) -> int:
        """Output sample rate in Hz (22050 for espeak-ng)."""
        return Espeak._rate

    def phonemes(self, text: str) -> list[str]:
        """Phoneme names (stress marks removed) of ``text``, without synthesising audio."""
        lib = Espeak._lib
        with Espeak._lock:
            lib.espeak_SetVoiceByName(self.voice.encode())
            buf = ctypes.c_char_p(text.encode("utf-8"))
            ptr = ctypes.pointer(buf)
            out = []
            while buf.value:
                res = lib.espeak_TextToPhonemes(ctypes.cast(ptr, ctypes.POINTER(ctypes.c_void_p)),
                                                _CHARS_UTF8, 0)
                if res:
                    out.append(res.decode("utf-8"))
        return _split_phoneme_string(" ".join(out))

    def synthesize(self, text: str, words_per_minute: int = 170, pitch: int = 50,
                   pitch_range: int = 50, ssml: bool = False) -> Speech:
        """Speak ``text``; returns the audio and each phoneme's start time (pauses are
        phonemes "_" / "_:"). ssml: ``text`` is SSML (e.g. ``<prosody rate='80%'>``,
        ``<break time='200ms'/>``), as espeak-ng understands it."""
        lib = Espeak._lib
        chunks: list[np.ndarray] = []
        events: list[tuple[str, int]] = []

        def collect(wav, n, ev):
            if n > 0:
                chunks.append(np.ctypeslib.as_array(wav, shape=(n,)).copy())
            i = 0
            while ev[i].type != _EVENT_LIST_TERMINATED:
                if ev[i].type == _EVENT_PHONEME:
                    events.append((ev[i].id.decode("utf-8", "replace"), ev[i].sample))
                i += 1
            return 0

        callback = _Callback(collect)
        data = text.encode("utf-8")
        with Espeak._lock:
            lib.espeak_SetVoiceByName(self.voice.encode())
            lib.espeak_SetParameter(_PARAM_RATE, int(words_per_minute), 0)
            lib.espeak_SetParameter(_PARAM_PITCH, int(pitch), 0)
            lib.espeak_SetParameter(_PARAM_RANGE, int(pitch_range), 0)
            lib.espeak_SetSynthCallback(callback)
            err = lib.espeak_Synth(data, len(data) + 1, 0, _POS_CHARACTER, 0,
                                   _CHARS_UTF8 | (_SSML if ssml else 0), None, None)
            lib.espeak_Synchronize()
        if err != 0 or not chunks:
            raise RuntimeError(f"espeak-ng could not synthesise {text!r} (error {err})")
        audio = np.concatenate(chunks).astype(np.int16)
        phonemes = [(clean_phoneme(name), sample / self.rate) for name, sample in events]
        return Speech(audio=audio, rate=self.rate, phonemes=[p for p in phonemes if p[0]])


#: The prefix of a Festival voice's name in ``corpus.demo.speakers`` (``festival:kal_diphone``).
FESTIVAL = "festival:"
#: Festival's US phones (the radio phone set: ARPAbet in lower case) -> the espeak-ng
#: names the lip model (:mod:`avmap.face.articulation`) and the phone files know.
FESTIVAL_TO_ESPEAK = {
    "aa": "A:", "ae": "a", "ah": "V", "ao": "O:", "aw": "aU", "ax": "@", "ay": "aI", "eh": "E",
    "er": "3:", "ey": "eI", "ih": "I", "iy": "i:", "ow": "oU", "oy": "OI", "uh": "U",
    "uw": "u:", "b": "b", "ch": "tS", "d": "d", "dh": "D", "f": "f", "g": "g", "hh": "h",
    "jh": "dZ", "k": "k", "l": "l", "m": "m", "n": "n", "ng": "N", "p": "p", "r": "r",
    "s": "s", "sh": "S", "t": "t", "th": "T", "v": "v", "w": "w", "y": "j", "z": "z",
    "zh": "Z", "pau": "_", "h#": "_", "brth": "_",
}
#: espeak-ng's default speaking rate (words per minute), Festival's duration stretch 1.
_ESPEAK_WPM = 175.0


class VoiceUnavailable(RuntimeError):
    """A voice whose synthesiser or voice data is not installed."""


@functools.lru_cache(maxsize=None)
def festival_missing(voice: str) -> str | None:
    """Why the Festival voice ``voice`` (e.g. ``kal_diphone``) cannot speak here, None when
    it can (checked once per process)."""
    if not re.fullmatch(r"[A-Za-z0-9_]+", voice):
        return f"{voice!r} is not a Festival voice name"
    exe = shutil.which("festival")
    if exe is None:
        return "festival is not installed (make voices, as root, installs it)"
    res = subprocess.run([exe, "--pipe"], input=f"(voice_{voice})\n", capture_output=True,
                         text=True, timeout=60)
    if "error" in (res.stdout + res.stderr).lower() or res.returncode:
        return f"Festival has no voice {voice} (make voices, as root, installs the demo's)"
    return None


class Festival:
    """A Festival voice, e.g. ``kal_diphone``, ``ked_diphone``, ``cmu_us_slt_arctic_hts``.

    The speaking rate is Festival's duration stretch (an HTS voice's speech rate); pitch is
    the voice's own (the demo's vocal-tract warp moves it with the formants), and markup is
    not read: a take's rate varies, its words' rates and pauses do not (as espeak-ng's do).
    """

    takes_markup = False

    def __init__(self, voice: str):
        why = festival_missing(voice)
        if why:
            raise VoiceUnavailable(f"Festival voice {voice}: {why}")
        self.voice = voice

    def synthesize(self, text: str, words_per_minute: int = 170, pitch: int = 50,
                   pitch_range: int = 50, ssml: bool = False) -> Speech:
        """Speak ``text`` (plain text; pitch, pitch_range and ssml are espeak-ng's and not
        used); returns the audio at the voice's rate and each phoneme's start time."""
        if ssml:
            raise ValueError("Festival voices read plain text, not SSML")
        quoted = text.replace("\\", " ").replace('"', " ")
        with tempfile.TemporaryDirectory(prefix="avmap-festival-") as tmp:
            wav, segs = Path(tmp) / "u.wav", Path(tmp) / "u.segs"
            speed = words_per_minute / _ESPEAK_WPM     # diphones: a stretch; HTS: a rate
            script = (f"(voice_{self.voice})\n"
                      f"(Parameter.set 'Duration_Stretch {1 / speed:.4f})\n"
                      f"(set! hts_engine_params (append hts_engine_params "
                      f"(list '(\"-r\" {speed:.4f}))))\n"
                      f'(set! utt (SynthText "{quoted}"))\n'
                      f'(utt.save.wave utt "{wav}" \'riff)\n'
                      f'(utt.save.segs utt "{segs}")\n')
            res = subprocess.run([shutil.which("festival"), "--pipe"], input=script,
                                 capture_output=True, text=True, timeout=120)
            if res.returncode or not wav.exists() or not segs.exists():
                raise RuntimeError(f"Festival voice {self.voice} could not synthesise "
                                   f"{text!r}: {(res.stdout + res.stderr).strip()[-300:]}")
            rate, audio = wavfile.read(wav)
            ends = festival_segments(segs.read_text())
        starts = [0.0] + [t for t, _ in ends[:-1]]
        phonemes = [(FESTIVAL_TO_ESPEAK.get(p, p), t) for t, (_, p) in zip(starts, ends)]
        return Speech(audio=np.asarray(audio, np.int16), rate=int(rate), phonemes=phonemes)


def festival_segments(text: str) -> list[tuple[float, str]]:
    """The segments [(end time s, phone)] of a Festival ``utt.save.segs`` file (a ``#`` line,
    then "end 100 phone" per segment)."""
    out = []
    for line in text.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0] != "#":
            out.append((float(parts[0]), parts[2]))
    return out


def engine(voice: str, variant: str = ""):
    """The synthesiser of a demo speaker's ``voice``: :class:`Festival` for
    ``festival:<voice>`` (``variant`` must be empty), else :class:`Espeak` (``voice+variant``).
    Raises :class:`VoiceUnavailable` when the voice is not installed."""
    if voice.startswith(FESTIVAL):
        return Festival(voice[len(FESTIVAL):])
    return Espeak(voice + (f"+{variant}" if variant else ""))


def missing(voice: str) -> str | None:
    """Why a demo speaker's ``voice`` cannot speak here (None: it can); espeak-ng is always
    there (a Python dependency), Festival voices are Debian packages."""
    if voice.startswith(FESTIVAL):
        return festival_missing(voice[len(FESTIVAL):])
    return None


def clean_phoneme(name: str) -> str:
    """Strip espeak's stress marks and variant digits: "'u:" -> "u:", "@2" -> "@"."""
    return re.sub(r"[',%=]|(?<=\D)\d+$", "", name.strip())


def _split_phoneme_string(s: str) -> list[str]:
    """Split espeak's phoneme mnemonics string (words separated by spaces) into phonemes."""
    out = []
    for word in s.split():
        out.extend(p for p in _tokenise_word(re.sub(r"[',%=]", "", word)) if p not in ("_", ":"))
    return out


# Multi-character espeak (en) phoneme names, longest first, for tokenising mnemonics strings.
_MULTI = sorted(["aI@", "aU@", "A:", "A@", "e@", "i@", "I@", "U@", "O@", "o@", "3:", "i:", "u:",
                 "O:", "aI", "aU", "eI", "oU", "OI", "tS", "dZ", "@L", "aa", "a#", "I2", "@5",
                 "3", "0"], key=len, reverse=True)


def _tokenise_word(word: str) -> list[str]:
    out, i = [], 0
    while i < len(word):
        for m in _MULTI:
            if word.startswith(m, i):
                out.append(m)
                i += len(m)
                break
        else:
            if word[i].isdigit():
                i += 1
                continue
            out.append(word[i])
            i += 1
    return out
