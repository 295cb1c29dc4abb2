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
    hears it (:func:`avmap.synthesis.vtln.standardised_features`), at the model set's rate.
    Read and analysed a block at a time (bounded memory on any length; ``progress(share)``
    after each) unless its front end needs the whole signal (an encoder, phone features) or
    ``vtln_search`` asks for the filter-bank warp under which the audio models find the voice
    most likely (:func:`avmap.synthesis.vtln.choose_warp`): then read whole."""
    target = ms.norm.get("audio_rate")
    with features.AudioFile(path, allow_silent=True) as f:
        warp = 1.0
        if ms.phone_features == "none" and not encoders.get(ms.audio).encoder \
                and not vtln_search:
            feats, n, level = features.file_features(f, target, ms.deltas,
                                                     ms.norm.get("cmvn", "none"),
                                                     audio=ms.audio, progress=progress)
            z = vtln.standardised(ms, feats)
            heard = Heard(z, n / (target or f.rate), level, f.rate)
        else:
            x, rate = features.to_rate(f.read(0, f.n), f.rate, target)
            shapes = vtln.phone_shapes(ms, x, rate)
            if vtln_search:
                warp, _ = vtln.choose_warp(ms, x, rate, shapes=shapes)
            heard = hear_samples(ms, x, rate, warp, shapes, f.rate)
        f.finish()
    return heard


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


def voice_warning(ms, heard: Heard) -> str | None:
    """The voice guard's line (:func:`avmap.synthesis.guard.warning`) when the voice heard
    is unlike every training voice of ``ms``; None when it is like one, or for a silent file."""
    if heard.silent:
        return None
    return guard.warning(guard.voice_score(ms.bank, heard.features), ms.voice)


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
