"""Streaming synthesis: audio in chunks as it arrives, FAP frames out as soon as they are final.

The output equals the offline synthesis of the same audio (:func:`avmap.synthesis.synthesize.
synthesize_all`) to floating-point tolerance. Frame t is emitted when the audio of
frame t + L + F has arrived, L being the assembly's look-ahead (6 frames for "fhmmi-middle"
and "fhmmi-causal", 12 for "fhmmi-overlap-add") and F the features' own (4 frames of
delta-delta context with centred deltas, 0 with ``frontend.deltas: causal``); nothing else
waits.
"""
from __future__ import annotations

import numpy as np

from avmap.frontend import encoders, features, windows
from avmap.model.bank import ModelBank
from avmap.synthesis import assembly, fmllr, guard, methods, subsets, synthesize, trajectory

#: Frames (10 ms) of the voice score's memory: the last 10 minutes.
VOICE_FRAMES = 60000


class StreamingSynthesizer:
    """Incremental FHMM-inversion synthesiser for one utterance.

    bank: the subsets' models; norm: the front end's normalisation statistics
    ({"columns", "mean", "std"}); rate: audio sample rate in Hz; method: one of
    :data:`avmap.synthesis.methods.STREAMABLE`; hybrid: the model set's
    :class:`avmap.synthesis.hybrid.Hybrid` (needed by the fhmmi-hybrid methods); on_frame:
    called as on_frame(t, audio window (length, Da)) as frame t becomes final, with the
    standardised audio window centred on it (edges repeated), e.g. for a classifier of the
    frame's mouth shape; adapt_voice: adapt to the voice as it listens
    (:class:`avmap.synthesis.fmllr.RunningVoice`). :meth:`push` takes mono float samples and
    returns the new frames as (frame index, FAP values (Dv,) in FAPU); :meth:`flush` ends the
    utterance. The voice score covers the last :data:`VOICE_FRAMES` frames, so a stream that
    runs for hours keeps bounded memory.
    """

    def __init__(self, bank: ModelBank, norm: dict, rate: float,
                 cfg: synthesize.SynthesisConfig, method: str = "fhmmi-causal",
                 length: int = 13, hybrid=None, on_frame=None, adapt_voice: bool = False):
        if method not in methods.STREAMABLE:
            raise ValueError(f"method {method!r} cannot stream; one of {methods.STREAMABLE}")
        self._method = methods.get(method)
        if self._method.needs_regression and hybrid is None:
            raise ValueError(f"{method} needs the model set's hybrid regression (hybrid.npz)")
        self._st = windows.Standardiser.from_norm(norm)
        self.faps = self._st.visual_columns
        self.bank, self.cfg, self.method, self.length = bank, cfg, method, length
        self.hybrid = hybrid if self._method.needs_regression else None
        self.half = length // 2
        self._assembly = self._method.assembly
        self.lookahead = self._method.lookahead(self.half)
        # a fixed-lag trajectory: the visual dynamics' precisions, the hybrid's of its windows'
        self._trajectory = self._assembly == "trajectory-lag"
        if self._trajectory:
            if "visual_dynamics" not in norm:
                raise ValueError(f"{method} needs the visual deltas' statistics of the model "
                                 "set's normalisation (norm visual_dynamics), which this one "
                                 "predates: rerun its pipeline, or stream another method")
            self._dyn = trajectory.dynamics(norm, self.faps)
            self._predicted = self.hybrid.delta_precision if self.hybrid is not None else None
        trained = norm.get("audio_rate")
        if trained and trained != rate:
            raise ValueError(f"the models were trained on {trained} Hz audio, not {rate} Hz: "
                             f"resample the input (MFCCs depend on the rate)")
        self.audio = norm.get("audio", "mfcc")
        if not encoders.get(self.audio).streamable:
            raise ValueError(f"the models hear with the {self.audio} front end, which needs "
                             "seconds of audio on both sides of a frame: synthesise offline "
                             "(avmap synthesize) instead, or train with its live chunking "
                             f"(frontend.audio: {self.audio}-live)")
        if norm.get("cmvn", "none") != "none":
            raise ValueError(f"the models were trained with per-utterance normalisation "
                             f"(frontend.cmvn: {norm['cmvn']}), which needs the whole "
                             "utterance: synthesise offline (avmap synthesize) instead")
        if norm.get("phone_features", "none") != "none":
            raise ValueError(f"the models were trained with phone features "
                             f"(frontend.phone_features: {norm['phone_features']}), whose "
                             "recogniser needs the whole utterance: synthesise offline "
                             "(avmap synthesize) instead")
        self.deltas = norm.get("deltas", "centred")
        self._features = features.StreamingAudio(rate, self.deltas, self.audio,
                                                 norm.get("encoder"))
        # per-speaker normalisation: a running estimate from the training speakers' statistics
        self._speaker = (features.RunningSpeakerNorm(norm["speaker_prior"])
                         if norm.get("speaker_norm", "none") != "none" else None)
        # adaptation to the voice while listening (fmllr.RunningVoice)
        self._voice = fmllr.RunningVoice(bank) if adapt_voice else None
        # the last frames' standardised audio, emissions and inverted windows (means and
        # precisions), frame or centre i in row i % cap: a window is inverted as soon as its
        # last frame arrives, so it needs at most the last length + 1 frames, and a frame
        # leaves as soon as its windows are in, so it needs at most the last length + 1
        # windows (a fixed-lag trajectory: its history too)
        self._cap = 4 * length + (trajectory.HISTORY if self._trajectory else 0)
        self._audio = np.empty((self._cap, self._st.audio_mean.shape[0]))
        self._emis = np.empty((self._cap,) + bank.a_means.shape[:2])
        self._windows = np.empty((self._cap, length, len(self.faps)))
        self._precisions = np.ones((self._cap, length, len(self.faps)))
        self._n = 0
        # (best audio-state log-likelihood, energy) of the last frames heard: a ring of
        # VOICE_FRAMES rows (16 bytes a frame; a deque of tuples took 130)
        self._heard = np.empty((VOICE_FRAMES, 2))
        self._on_frame = on_frame
        self._inverted = 0
        self._emitted = 0
        self._done = False

    def voice_score(self) -> float:
        """The voice score (:func:`avmap.synthesis.guard.score`) of the audio heard so far."""
        heard = self._heard[:min(self._n, VOICE_FRAMES)]
        return guard.score(heard[:, 0], heard[:, 1])

    @property
    def delay_ms(self) -> float:
        """Algorithmic delay: from a frame's time stamp to the last audio sample it needs."""
        return methods.delay_ms(self.lookahead, self.deltas, self.audio)

    @property
    def window_samples(self) -> int:
        """Samples in one 25 ms analysis window (the first frame needs that many)."""
        return self._features.win

    @property
    def hop_samples(self) -> int:
        """Samples per 10 ms hop (each further frame needs that many more)."""
        return self._features.step

    def push(self, samples: np.ndarray) -> list[tuple[int, np.ndarray]]:
        """Feed audio samples; returns the FAP frames that became final."""
        return self._take(self._features.push(samples))

    def flush(self) -> list[tuple[int, np.ndarray]]:
        """End of the audio: the remaining frames."""
        feats = self._features.flush()
        self._done = True
        return self._take(feats)

    def _take(self, feats: list[np.ndarray]) -> list[tuple[int, np.ndarray]]:
        out = []
        for f in feats:
            if self._speaker is not None:
                f = self._speaker(f)
            z = self._st.audio(f)
            if self._voice is not None:
                raw, z = z, self._voice.transform(z)
            self._audio[self._n % self._cap] = z
            self._emis[self._n % self._cap] = subsets.frame_emissions(self.bank, z[None])[0]
            if self._voice is not None:
                self._voice.update(raw, self._emis[self._n % self._cap].reshape(-1))
            self._heard[self._n % VOICE_FRAMES] = self._emis[self._n % self._cap].max(), z[0]
            self._n += 1
            self._invert_ready(ended=False)
            self._emit_ready(out)
        self._invert_ready(ended=self._done)
        self._emit_ready(out)
        return out

    def _invert_ready(self, ended: bool) -> None:
        """Invert the windows whose last frame is known (every one once the utterance
        ``ended`` and all its frames are in)."""
        n = self._n
        while self._inverted < n and (ended or self._inverted + self.half < n):
            row = self._inverted % self._cap
            self._windows[row], self._precisions[row] = self._invert(self._inverted, n)
            self._inverted += 1

    def _emit_ready(self, out: list) -> None:
        """Append to ``out`` the frames whose windows are all inverted, as (index, FAPs)."""
        n = self._n
        while self._emitted < n and self._ready(self._emitted, n):
            t = self._emitted
            out.append((t, self._frame(t, n)))
            if self._on_frame is not None:
                rows = windows.edge_index(t - self.half, t + self.half + 1, n) % self._cap
                self._on_frame(t, self._audio[rows])
            self._emitted += 1

    def _invert(self, c: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The inverted window (W, Dv) centred on frame c (edges repeated, as offline) and its
        precisions (W, Dv)."""
        a, b = c - self.half, c + self.half + 1
        start = a % self._cap
        if a >= 0 and b <= n and start + self.length <= self._cap:
            rows = slice(start, start + self.length)             # a view of the buffers
        else:
            rows = windows.edge_index(a, b, n) % self._cap
        emis = self._emis[rows]
        audio = None if self.hybrid is None else self._audio[rows]
        src = self._method.source
        win, prec = synthesize.window_sources(self.bank, audio, self.cfg, self.length, (src,),
                                              self.hybrid, emis=emis)[src]
        return win[0], prec[0]

    def _last_centre(self, t: int, n: int) -> int:
        """The last window centre that frame t needs (n: the frames known so far)."""
        if self._trajectory:
            last = t + self.lookahead - self.half
            return min(last, n - 1) if self._done else last
        return assembly.centres(self._assembly, t, n if self._done else t + self.half + 1,
                                self.half)[-1]

    def _ready(self, t: int, n: int) -> bool:
        """Whether every window that frame t's assembly needs is inverted."""
        return self._inverted > self._last_centre(t, n)

    def _frame(self, t: int, n: int) -> np.ndarray:
        if self._trajectory:
            z = self._trajectory_frame(t, n)
        else:
            z = assembly.frame(self._windows, self._assembly, t, n, self.half)
        return self._st.faps(z)

    def _trajectory_frame(self, t: int, n: int) -> np.ndarray:
        """Frame t (Dv,) of the fixed-lag MLPG (:func:`avmap.synthesis.trajectory.fixed_lag`)
        from the windows centred on its system's frames, t - HISTORY - h .. the last it needs;
        the frames after those up to t + lag, which its system spans but no window it
        reads is centred on, get placeholder windows."""
        first = max(0, max(0, t - trajectory.HISTORY) - self.half)
        last = self._last_centre(t, n)
        stop = min(n, t + self.lookahead + 1) if self._done else t + self.lookahead + 1
        rows = np.arange(first, last + 1) % self._cap
        pad = ((0, stop - 1 - last), (0, 0), (0, 0))
        means = np.pad(self._windows[rows], pad)
        precisions = np.pad(self._precisions[rows], pad, constant_values=1.0)
        return trajectory.fixed_lag(means, precisions, self._dyn, self.lookahead,
                                    predicted=self._predicted,
                                    frames=(t - first, t - first + 1))[0]
