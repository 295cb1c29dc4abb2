"""The audio front ends a model set can hear with (``frontend.audio``), one record each."""
from __future__ import annotations

from dataclasses import dataclass

from avmap.frontend import whisper

#: The 39 MFCC columns (12 MFCC + log energy, deltas, delta-deltas).
MFCC_COLUMNS = tuple(f"a{i:02d}" for i in range(39))


@dataclass(frozen=True)
class Encoder:
    """An audio front end: what it hears and what it gives, per 10 ms frame of the pipeline.

    mfcc: it gives the 39 MFCCs (whose a00 is the log frame energy; a front end without them
    gives the log energy alone as a00: speech detection, the neutral check and the mouth
    cues read it); encoder: the pretrained encoder whose reduced states follow (None: none);
    rate: the sample rate (Hz) the encoder hears (None: the corpus's,
    ``frontend.audio_rate``); lookahead_s: audio after a frame's centre its features need;
    streamable: ``avmap stream`` / ``serve`` can use it; cost: CPU time per second of audio
    on one core (benchmarks/encoders.py measures it).
    """

    name: str
    mfcc: bool
    encoder: str | None
    rate: int | None
    lookahead_s: float
    streamable: bool
    cost: str

    def columns(self, reduced: int | None = None) -> list[str]:
        """The frame table's audio columns: the MFCCs' (or the log energy a00), then the
        encoder's ``reduced`` dims (``frontend.encoder_dims``; None: :data:`whisper.DIMS`)."""
        out = list(MFCC_COLUMNS) if self.mfcc else ["a00"]
        if self.encoder:
            out += [f"w{i:02d}" for i in range(reduced or whisper.DIMS)]
        return out


_MFCC_AHEAD = 0.0525    # a 25 ms window's second half and 4 frames of deltas
_WHISPER_AHEAD = whisper.CHUNK_S / 2 + whisper.HOP_S / 2
ENCODERS = {
    "mfcc": Encoder("mfcc", True, None, None, _MFCC_AHEAD, True,
                    "12 MFCC + log energy with deltas and delta-deltas: ~2 ms per s"),
    whisper.NAME: Encoder(whisper.NAME, False, whisper.NAME, whisper.RATE, _WHISPER_AHEAD,
                          False, "log energy + Whisper base's states reduced by a PCA: "
                          "~50 ms per s"),
    f"mfcc+{whisper.NAME}": Encoder(f"mfcc+{whisper.NAME}", True, whisper.NAME, whisper.RATE,
                                    _WHISPER_AHEAD, False, "both of the above, side by side"),
}


def get(name: str) -> Encoder:
    """The front end called ``name``; ValueError naming the known ones otherwise."""
    try:
        return ENCODERS[name]
    except KeyError:
        raise ValueError(f"frontend.audio: {name!r} is not one of {sorted(ENCODERS)}") from None
