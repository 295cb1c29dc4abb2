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
    ``frontend.audio_rate``); chunking: how the encoder hears a take (a key of
    :data:`avmap.frontend.whisper.CHUNKINGS`; None without an encoder); lookahead_s: audio
    after a frame's time stamp the encoder's columns need (the MFCCs' own:
    :func:`avmap.frontend.features.lookahead_s`); streamable: ``avmap stream`` / ``serve``
    can use it; cost: CPU time per second of audio on one core (benchmarks/encoders.py
    measures it).
    """

    name: str
    mfcc: bool
    encoder: str | None
    rate: int | None
    chunking: str | None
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


#: The sliding chunking's encoder columns need the end of the hop holding the state after a
#: frame: at most one hop and one state step after the frame's time stamp.
_LIVE_AHEAD = whisper.LIVE_HOP_S + whisper.STATE_STEP_S
_CENTRED_AHEAD = whisper.CHUNK_S / 2 + whisper.HOP_S / 2
_LIVE = f"{whisper.NAME}-live"
ENCODERS = {
    "mfcc": Encoder("mfcc", True, None, None, None, 0.0, True,
                    "12 MFCC + log energy with deltas and delta-deltas: ~2 ms per s"),
    whisper.NAME: Encoder(whisper.NAME, False, whisper.NAME, whisper.RATE, "centred",
                          _CENTRED_AHEAD, False, "log energy + Whisper base's states (4 s "
                          "chunks 2 s apart) reduced by a PCA: ~50 ms per s"),
    f"mfcc+{whisper.NAME}": Encoder(f"mfcc+{whisper.NAME}", True, whisper.NAME, whisper.RATE,
                                    "centred", _CENTRED_AHEAD, False,
                                    "both of the above, side by side"),
    _LIVE: Encoder(_LIVE, False, whisper.NAME, whisper.RATE, "sliding", _LIVE_AHEAD, True,
                   f"log energy + Whisper base's states ({whisper.LIVE_CHUNK_S:g} s chunks "
                   f"every {whisper.LIVE_HOP_S * 1000:g} ms) reduced by a PCA: ~0.35-0.6 s "
                   "per s"),
    f"mfcc+{_LIVE}": Encoder(f"mfcc+{_LIVE}", True, whisper.NAME, whisper.RATE, "sliding",
                             _LIVE_AHEAD, True, f"the MFCCs and {_LIVE}, side by side"),
}


def get(name: str) -> Encoder:
    """The front end called ``name``; ValueError naming the known ones otherwise."""
    try:
        return ENCODERS[name]
    except KeyError:
        raise ValueError(f"frontend.audio: {name!r} is not one of {sorted(ENCODERS)}") from None
