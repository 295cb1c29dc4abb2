"""The audio front ends a model set can hear with (``frontend.audio``), one record each."""
from __future__ import annotations

from dataclasses import dataclass

from avmap.frontend import whisper


@dataclass(frozen=True)
class Encoder:
    """An audio front end: what it hears and what it gives, per 10 ms frame of the pipeline.

    rate: the sample rate (Hz) it hears (None: the corpus's, ``frontend.audio_rate``);
    step_s: its own frame step (s); dims: the columns it gives each frame (an encoder's by default); lookahead_s: audio
    after a frame's centre its features need; streamable: ``avmap stream`` / ``serve`` can
    use it; cost: CPU time per second of audio on one core (measured by
    benchmarks/encoders.py).
    """

    name: str
    rate: int | None
    step_s: float
    dims: int
    lookahead_s: float
    streamable: bool
    cost: str

    def columns(self, reduced: int | None = None) -> list[str]:
        """The frame table's audio columns: a00 is the log frame energy in both front ends
        (speech detection, the neutral check and the mouth cues read it), then the encoder's
        ``reduced`` dims (``frontend.encoder_dims``; None: :attr:`dims` - 1)."""
        if self.name == "mfcc":
            return [f"a{i:02d}" for i in range(self.dims)]
        return ["a00"] + [f"w{i:02d}" for i in range(reduced or self.dims - 1)]


ENCODERS = {
    "mfcc": Encoder("mfcc", None, 0.01, 39, 0.0525, True,
                    "12 MFCC + log energy with deltas and delta-deltas: ~5 ms per s"),
    whisper.NAME: Encoder(whisper.NAME, whisper.RATE, whisper.STATE_STEP_S, 1 + whisper.DIMS,
                          whisper.CHUNK_S / 2 + whisper.HOP_S / 2, False,
                          "log energy + Whisper base's states reduced by PCA: ~60 ms per s"),
}


def get(name: str) -> Encoder:
    """The front end called ``name``; ValueError naming the known ones otherwise."""
    try:
        return ENCODERS[name]
    except KeyError:
        raise ValueError(f"frontend.audio: {name!r} is not one of {sorted(ENCODERS)}") from None
