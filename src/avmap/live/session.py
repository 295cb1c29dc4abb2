"""One live stream: audio chunks in, lip frames out as soon as each is final.

A :class:`LiveSession` holds one :class:`avmap.synthesis.stream.StreamingSynthesizer` and
turns each final frame into what a client draws: its time stamp, FAPs (FAPU), ARKit weights
(:mod:`avmap.output.arkit`, the model set's pooled calibration) and Rhubarb shape (the model
set's shape classifier on the frame's audio window, :mod:`avmap.model.mouth_shapes`; the FAP
prototype rule without one). The message schema it speaks (:data:`SAMPLE_FORMATS`,
:func:`parse_start`, :func:`decode_chunk`) is the server's (:mod:`avmap.live.server`).
"""
from __future__ import annotations

import json

import numpy as np

from avmap.app import modelset
from avmap.frontend import features
from avmap.output import arkit, render, rhubarb
from avmap.synthesis import stream

#: Audio sample formats a client may announce: little-endian 16-bit PCM or 32-bit float, mono.
SAMPLE_FORMATS = {"s16le": np.dtype("<i2"), "f32le": np.dtype("<f4")}
#: The largest audio chunk accepted, in seconds of audio.
MAX_CHUNK_S = 1.0


class ProtocolError(ValueError):
    """A client message the server refuses; ``code`` is the WebSocket close code to send."""

    def __init__(self, message: str, code: int = 1008):
        super().__init__(message)
        self.code = code


def parse_start(text: str, model_rate: int) -> dict:
    """The client's first message, {"type": "start", "sample_rate": Hz, "format": "s16le" or
    "f32le", "channels": 1}, checked; a clear :class:`ProtocolError` otherwise."""
    try:
        msg = json.loads(text)
    except (TypeError, ValueError, RecursionError):
        raise ProtocolError(f"the first message must be JSON, e.g. {{\"type\": \"start\", "
                            f"\"sample_rate\": {model_rate}, \"format\": \"f32le\"}}",
                            1007) from None
    if not isinstance(msg, dict) or msg.get("type") != "start":
        raise ProtocolError("the first message must be {\"type\": \"start\", ...}")
    rate, fmt, channels = msg.get("sample_rate"), msg.get("format"), msg.get("channels", 1)
    if not isinstance(fmt, str) or fmt not in SAMPLE_FORMATS:
        raise ProtocolError(f"format {fmt!r} is not supported: one of "
                            f"{', '.join(SAMPLE_FORMATS)} (mono)", 1003)
    if channels != 1 or isinstance(channels, bool):
        raise ProtocolError(f"{channels!r} channels: send mono audio", 1003)
    if not isinstance(rate, int) or isinstance(rate, bool) or rate != model_rate:
        raise ProtocolError(f"sample rate {rate!r} Hz is not supported: this model set takes "
                            f"{model_rate} Hz (resample on the client)", 1003)
    return {"sample_rate": rate, "format": fmt}


def decode_chunk(data: bytes, fmt: str, rate: int) -> np.ndarray:
    """An audio chunk's samples as floats in [-1, 1]; refused when larger than
    :data:`MAX_CHUNK_S` of audio or not a whole number of samples."""
    dtype = SAMPLE_FORMATS[fmt]
    limit = int(MAX_CHUNK_S * rate) * dtype.itemsize
    if len(data) > limit:
        raise ProtocolError(f"audio chunk of {len(data)} bytes exceeds {limit} bytes "
                            f"({MAX_CHUNK_S:g} s of {fmt} at {rate} Hz)", 1009)
    if len(data) % dtype.itemsize:
        raise ProtocolError(f"audio chunk of {len(data)} bytes is not a whole number of "
                            f"{fmt} samples ({dtype.itemsize} bytes each)", 1007)
    x = np.frombuffer(data, dtype)
    if fmt == "s16le":
        return x.astype(np.float64) / 32768.0
    x = x.astype(np.float64)
    if not np.isfinite(x).all():
        raise ProtocolError("audio chunk holds NaN or infinite samples", 1007)
    return x


class LiveSession:
    """The frames of one live stream from a shared model set ``ms``.

    method: the streaming method (default: the model set's streaming default); adapt_voice:
    adapt to the voice as it listens (:class:`avmap.synthesis.fmllr.RunningVoice`).
    :meth:`push` takes samples and returns the frames that became final as dicts {"index",
    "t" (s), "faps" [Dv] FAPU, "arkit" [len(arkit.SHAPES)], "shape"}; :meth:`flush` ends it.
    """

    def __init__(self, ms: modelset.ModelSet, method: str | None = None,
                 adapt_voice: bool = False):
        self.ms = ms
        self.classifier = ms.mouth_shapes
        self._windows: dict[int, np.ndarray] = {}      # audio windows of frames to classify
        on_frame = None if self.classifier is None else self._windows.__setitem__
        self.synth = stream.StreamingSynthesizer(
            ms.bank, ms.norm, int(ms.norm["audio_rate"]), ms.synthesis,
            method or ms.stream_method, ms.window, ms.hybrid(), on_frame=on_frame,
            adapt_voice=adapt_voice)
        self.calibration = ms.arkit
        if self.calibration:                     # the mapping's inputs, in its FAP order
            cols = list(self.synth.faps)
            self._fap_index = [cols.index(c) if c in cols else None for c in arkit.FAP_COLUMNS]
            self._rest = arkit.rest_vector(self.calibration,
                                           [i is not None for i in self._fap_index])
        self.frames_out = 0

    @property
    def delay_ms(self) -> float:
        """Algorithmic delay (ms) from a frame's time stamp to the last sample it needs."""
        return self.synth.delay_ms

    def ready_message(self, fmt: str) -> dict:
        """The server's answer to a start message: what the frames will hold."""
        return {"type": "ready", "sample_rate": int(self.ms.norm["audio_rate"]),
                "format": fmt, "frame_rate": round(1 / features.STEP_S),
                "delay_ms": self.delay_ms, "method": self.synth.method,
                "faps": list(self.synth.faps),
                "arkit": list(arkit.SHAPES) if self.calibration else [],
                "shapes": "ABCDEFGHX", "max_chunk_s": MAX_CHUNK_S,
                "geometry": render.drawing_geometry(self.synth.faps)}

    def push(self, samples: np.ndarray) -> list[dict]:
        return self._frames(self.synth.push(samples))

    def flush(self) -> list[dict]:
        return self._frames(self.synth.flush())

    def _frames(self, rows) -> list[dict]:
        """The final frames ``rows`` [(index, FAPs (Dv,))] as messages, their ARKit weights
        and shapes computed for the whole batch at once."""
        if not rows:
            return []
        index = np.array([t for t, _ in rows])
        values = np.stack([v for _, v in rows])                     # (N, Dv)
        if self.classifier is not None:
            shapes = self.classifier.predict(np.stack([self._windows.pop(int(t)).reshape(-1)
                                                       for t in index]))
        else:
            shapes = rhubarb.prototype_shapes(dict(zip(self.synth.faps, values.T)),
                                              np.ones(len(index), bool))
        stamps = index * features.STEP_S + features.WIN_S / 2
        out = [{"index": int(t), "t": round(float(stamp), 4),
                "faps": np.round(v, 2).tolist(), "shape": str(shape)}
               for t, stamp, v, shape in zip(index, stamps, values, shapes)]
        if self.calibration:
            x = np.zeros((len(values), len(arkit.FAP_COLUMNS)))
            for k, i in enumerate(self._fap_index):
                if i is not None:
                    x[:, k] = values[:, i]
            table = np.round(arkit.weight_matrix(x, self._rest, self.calibration["range"]), 4)
            for frame, row in zip(out, table.tolist()):
                frame["arkit"] = row
        self.frames_out += len(out)
        return out
