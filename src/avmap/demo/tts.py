"""Speech synthesis with espeak-ng through its C library (bundled by espeakng-loader).

The library is driven with ctypes in synchronous mode with phoneme events, which gives
every phoneme's start (in samples of the 22050 Hz output) beside the audio itself.
"""
from __future__ import annotations

import ctypes
import re
import threading
from dataclasses import dataclass

import numpy as np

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
