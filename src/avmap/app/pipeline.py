"""A recording in, lip motion out: the one path from an audio file to FAP streams that
``avmap synthesize``, the ``rhubarb`` drop-in and the benchmarks take.

:func:`hear` reads and analyses the file as the model set was trained on its audio (a block at
a time, whole when the front end needs the whole signal, or under the vocal-tract length warp
the audio models like best); :func:`synthesize` runs a method of the registry on what was
heard and returns :class:`Tracks` in FAPU (the face at rest for a silent file).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avmap.frontend import encoders, features
from avmap.output import rhubarb
from avmap.synthesis import guard, methods, synthesize as synthesis, vtln


@dataclass(frozen=True)
class Heard:
    """An audio file as a model set hears it: its standardised features (T, Da), its
    duration (s), the level of its loudest window (dBFS), the file's own sample rate (Hz) and
    the filter-bank warp it was heard with (1.0: none)."""

    features: np.ndarray
    duration_s: float
    peak_dbfs: float
    file_rate: int
    warp: float = 1.0

    @property
    def silent(self) -> bool:
        """No sound: the loudest window below :data:`avmap.frontend.features.SILENCE_DBFS`."""
        return self.peak_dbfs < features.SILENCE_DBFS


@dataclass(frozen=True)
class Tracks:
    """FAP streams of one recording: ``values`` (T, F) in FAPU at 100 fps, one column per
    name of ``columns``, made by ``method``."""

    columns: list[str]
    values: np.ndarray
    method: str

    @property
    def times(self) -> np.ndarray:
        """Each frame's time stamp (T,) in s."""
        return features.frame_times(len(self.values))

    def as_dict(self) -> dict[str, np.ndarray]:
        """{FAP column: (T,)}."""
        return dict(zip(self.columns, self.values.T))


def hear(ms, path, vtln_search: bool = False, progress=None) -> Heard:
    """The audio file ``path`` as the model set ``ms`` (:class:`avmap.app.modelset.ModelSet`)
    hears it (:func:`avmap.synthesis.vtln.standardised_features`), at the model set's rate:
    :class:`Listening` to it, gathered (``vtln_search``, ``progress``: as there)."""
    with Listening(ms, path, vtln_search, progress, score_voice=False) as heard:
        z = np.vstack(list(heard))
    return Heard(z, heard.duration_s, heard.peak_dbfs, heard.file_rate, heard.warp)


#: Frames a :class:`Listening` to a file its front end reads whole gives at a time.
WHOLE_BLOCK = 3000


class Listening:
    """The audio file ``path`` as the model set ``ms`` hears it (:func:`hear`), a block at a
    time: a context manager; iterate once for the standardised features (n, Da) of
    consecutive frames, ``frames`` of them in all.

    The file is read, resampled and analysed as the blocks are drawn (bounded memory on any
    length) unless its front end needs the whole signal (an encoder, phone features,
    per-utterance or per-speaker normalisation) or ``vtln_search`` asks for the filter-bank
    warp under which the audio models find the voice most likely
    (:func:`avmap.synthesis.vtln.choose_warp`): then it is read whole at once. ``frames``,
    ``duration_s`` (s), ``file_rate`` (Hz) and ``warp`` are known at once; ``loud`` says
    whether a window of what was read so far reached
    :data:`avmap.frontend.features.SILENCE_DBFS`; after the last block, ``peak_dbfs``,
    ``silent``, ``energy`` (T,) (every frame's a00, which the speech detector reads over the
    whole take) and, with ``score_voice``, :meth:`voice_warning`. ``progress(share)`` as the
    file is read (0..1)."""

    def __init__(self, ms, path, vtln_search: bool = False, progress=None,
                 score_voice: bool = True):
        self.ms, self.path = ms, path
        self._file = features.AudioFile(path, allow_silent=True)
        try:
            self._open(ms, vtln_search, progress)
        except BaseException:
            self._file.close()
            raise
        # per frame, filled as the blocks are read
        self._energy = np.empty(self.frames)
        self._best = np.empty(self.frames) if score_voice else None

    def _open(self, ms, vtln_search: bool, progress) -> None:
        """Read the file whole when its front end needs it, else set the stream up."""
        self.file_rate, self.warp, self._read, self._done = self._file.rate, 1.0, False, 0
        target = ms.norm.get("audio_rate")
        whole = ms.phone_features != "none" or encoders.get(ms.audio).encoder or vtln_search \
            or ms.norm.get("cmvn", "none") != "none" \
            or ms.norm.get("speaker_norm", "none") != "none"
        if whole:
            x, rate = features.to_rate(self._file.read(0, self._file.n), self._file.rate, target)
            shapes = vtln.phone_shapes(ms, x, rate)
            if vtln_search:
                self.warp, _ = vtln.choose_warp(ms, x, rate, shapes=shapes)
            self._whole = hear_samples(ms, x, rate, self.warp, shapes, self._file.rate)
            self._stream, self.frames = None, len(self._whole.features)
            self.duration_s = self._whole.duration_s
            if progress is not None:
                progress(1.0)
        else:
            self._whole = None
            self._stream = features.FileFeatures(self._file, target, ms.deltas, 1.0, ms.audio,
                                                 progress)
            self.frames = self._stream.frames
            self.duration_s = self._stream.expected / self._stream.rate

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._file.close()

    def __iter__(self):
        if self._read:
            raise RuntimeError(f"{self.path}: a Listening is read once")
        self._read = True
        if self._whole is not None:
            z = self._whole.features
            blocks = (z[a:a + WHOLE_BLOCK] for a in range(0, len(z), WHOLE_BLOCK))
        else:
            blocks = (self.ms.standardiser.audio(b) for b in self._stream)
        for z in blocks:
            a, self._done = self._done, self._done + len(z)
            self._energy[a:self._done] = z[:, 0]
            if self._best is not None:
                self._best[a:self._done] = guard.frame_best(self.ms.bank, z)
            yield z
        self._file.finish()

    @property
    def peak_dbfs(self) -> float:
        """The level of the loudest window read so far (dBFS)."""
        return self._whole.peak_dbfs if self._whole is not None else self._stream.dbfs()

    @property
    def loud(self) -> bool:
        """Whether a window read so far reached the level of sound."""
        return self.peak_dbfs >= features.SILENCE_DBFS

    @property
    def silent(self) -> bool:
        """No sound in the whole file (after the last block)."""
        return not self.loud

    @property
    def energy(self) -> np.ndarray:
        """The a00 feature (n,) of the n frames read so far."""
        return self._energy[:self._done]

    def voice_warning(self) -> str | None:
        """The voice guard's line (:func:`avmap.synthesis.guard.warning`) when the voice of
        the file is unlike every training voice of the model set; None when it is like one,
        or for a silent file (after the last block)."""
        if self._best is None:
            raise RuntimeError(f"{self.path}: listened to without score_voice")
        if self.silent:
            return None
        return guard.warning(guard.score(self._best[:self._done], self.energy),
                             self.ms.voice)


def hear_samples(ms, x: np.ndarray, rate: int, warp: float = 1.0, shapes=None,
                 file_rate: int | None = None) -> Heard:
    """Samples ``x`` (N,) already at the model set's rate ``rate`` (Hz) as ``ms`` hears them,
    with the filter bank warped by ``warp``; ``shapes``: their phone-shape columns
    (:func:`avmap.synthesis.vtln.phone_shapes`) if the caller has them; ``file_rate``: the
    rate they were recorded at (default ``rate``)."""
    if shapes is None:
        shapes = vtln.phone_shapes(ms, x, rate)
    return Heard(vtln.standardised_features(ms, x, rate, warp, shapes), len(x) / rate,
                 features.peak_dbfs(x, rate), file_rate or rate, warp)


def method_for(ms, method: str | None = None) -> tuple[str, str | None]:
    """The method to synthesise a file with: ``method``, or the model set's default; the
    paper's method (:data:`avmap.synthesis.methods.PAPER`) in place of one that needs the whole
    utterance's subset Viterbi (not block-wise), with the reason as the second value (None
    when the method is the one asked for)."""
    name = method or ms.default_method
    if methods.get(name).blockwise:
        return name, None
    which = "the method" if method else "the model set's default method"
    return methods.PAPER, (f"{which} {name} needs the whole utterance's subset Viterbi; "
                           f"synthesising with {methods.PAPER} (choose one with --method)")


def synthesize(ms, heard: Heard, method: str, cfg=None, block: int = synthesis.BLOCK,
               jobs: int = 1, progress=None) -> Tracks:
    """FAP streams of what was heard (:func:`hear`) by ``method`` (block-wise: see
    :func:`method_for`) with the EM settings ``cfg`` (default: the model set's), ``block``
    frames at a time on ``jobs`` processes (``progress(done, total)`` in frames). A silent
    file gives the face at rest: every FAP 0."""
    st = ms.standardiser
    if heard.silent:
        return Tracks(st.visual_columns, np.zeros((len(heard.features),
                                                   len(st.visual_columns))), method)
    z = synthesis.synthesize_method(ms.bank, heard.features, cfg or ms.synthesis, method,
                                    ms.window, block=block, progress=progress,
                                    dynamics=ms.dynamics(), jobs=jobs, hybrid=ms.hybrid())
    return Tracks(st.visual_columns, st.faps(z), method)


def fap_blocks(ms, heard: Listening, method: str, cfg=None, block: int = synthesis.BLOCK,
               jobs: int = 1, progress=None):
    """:func:`synthesize` of a file being listened to, a block at a time: consecutive FAP
    blocks (n, F) in FAPU, columns :attr:`Tracks.columns`, as the synthesis makes them
    (:func:`avmap.synthesis.synthesize.synthesize_blocks`). A silent file gives the face at
    rest (every FAP 0): the blocks are held until a window of the file is loud (for a
    leading stretch of silence only)."""
    st, held = ms.standardiser, []
    for z in synthesis.synthesize_blocks(ms.bank, heard, heard.frames, cfg or ms.synthesis,
                                         method, ms.window, block, progress, ms.dynamics(),
                                         jobs, ms.hybrid()):
        held.append(st.faps(z))
        if heard.loud:
            yield from held
            held = []
    if heard.silent:
        width = len(st.visual_columns)
        for a in range(0, heard.frames, block):
            yield np.zeros((min(block, heard.frames - a), width))
    else:
        yield from held


def mouth_shapes(ms, heard: Listening, jobs: int = 1, warn=lambda line: None,
                 method: str | None = None, cfg=None) -> np.ndarray:
    """Per-frame Rhubarb shapes (T,) of a file being listened to: the model set's shape
    classifier on its audio windows a block at a time
    (:func:`avmap.output.rhubarb.stream_shapes`), or, without one, the FAP prototype rule on
    the FAPs of ``method`` (default: the model set's; ``cfg``, ``jobs``: as for
    :func:`fap_blocks`) (:func:`avmap.output.rhubarb.prototype_shapes`, which reads the whole
    take's FAPs); X throughout for a silent file. ``warn`` gets the reason when the default
    method is replaced."""
    if ms.mouth_shapes is not None:
        labels, done = np.empty(heard.frames, "<U1"), 0
        for block in rhubarb.stream_shapes(ms.mouth_shapes, heard, heard.frames, ms.window):
            labels[done:done + len(block)] = block
            done += len(block)
    else:
        if method is None:
            method, why = method_for(ms)
            if why:
                warn(why)
        faps = np.vstack(list(fap_blocks(ms, heard, method, cfg, jobs=jobs)))
        labels = rhubarb.prototype_shapes(dict(zip(ms.standardiser.visual_columns, faps.T)),
                                          features.speech_frames(heard.energy))
    return np.full(len(labels), "X") if heard.silent else labels
