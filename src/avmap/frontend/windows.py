"""Tapped-delay windows over frame tables: 13 frames (6 back, current, 6 ahead) by default."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from avmap.corpus import DEFAULT_SPEAKER
from avmap.frontend.features import speaker_normalise


def valid_centres(valid: np.ndarray, length: int = 13) -> np.ndarray:
    """Centre frames whose whole window of ``length`` frames lies inside and is valid.

    valid: (T,) bool of one utterance. Returns int indices (N,).
    """
    half = length // 2
    valid = np.asarray(valid, bool)
    if len(valid) < length:
        return np.zeros(0, int)
    bad = np.concatenate([[0], np.cumsum(~valid)])
    centres = np.arange(half, len(valid) - half)
    ok = bad[centres + half + 1] - bad[centres - half] == 0
    return centres[ok]


def stack(x: np.ndarray, centres: np.ndarray, length: int = 13) -> np.ndarray:
    """Windows of ``x`` (T, D) around ``centres`` (N,): shape (N, length, D)."""
    half = length // 2
    offsets = np.arange(-half, half + 1)
    return x[np.asarray(centres)[:, None] + offsets[None, :]]


def edge_index(start: int, stop: int, n: int) -> np.ndarray:
    """Frame indices start..stop-1 of an utterance of n frames, edges repeated (clipped)."""
    return np.clip(np.arange(start, stop), 0, n - 1)


def edge_frames(x: np.ndarray, start: int, stop: int) -> np.ndarray:
    """Frames start..stop-1 of x (T, D), the first / last frame repeated beyond the edges."""
    return x[edge_index(start, stop, len(x))]


def pad_edges(x: np.ndarray, half: int) -> np.ndarray:
    """x (T, D) with its first and last frame repeated ``half`` times: (T + 2 half, D), so
    that every frame has a whole window."""
    return edge_frames(x, -half, len(x) + half)


def padded_spans(blocks, total: int, size: int, half: int):
    """A stream of frames cut into spans: ``blocks`` are consecutive arrays (n, D) of
    ``total`` frames in all; yields (a, b, frames a - half .. b + half - 1 (b - a + 2 half,
    D), the first / last frame repeated beyond the edges, as :func:`edge_frames`) for the
    spans a..b-1 of ``size`` frames, each as soon as the blocks reach frame b + half, holding
    only the frames a later span still reads (bounded memory on a stream of any length)."""
    source, held, first = iter(blocks), None, 0      # held: frames first..
    for a in range(0, total, size):
        b = min(total, a + size)
        while held is None or first + len(held) < min(total, b + half):
            piece = next(source, None)
            if piece is None:
                have = first + (0 if held is None else len(held))
                raise ValueError(f"the stream ended after {have} of its {total} frames")
            held = piece if held is None else np.concatenate([held, piece])
        yield a, b, held[edge_index(a - half - first, b + half - first,
                                    min(len(held), total - first))]
        keep = max(0, b - half) - first                # the next span reads from b - half
        held, first = held[keep:], first + keep


@dataclass(frozen=True)
class Standardiser:
    """The front end's normalisation statistics (norm.json), split into FAPs and audio.

    Columns in norm.json order; means and standard deviations (D,) in FAPU / feature units;
    audio_transform: None, or (A (Da, Da), b (Da,)) applied to the z-scored audio of an
    adapted model set (:mod:`avmap.synthesis.fmllr`).
    """

    visual_columns: list[str]
    audio_columns: list[str]
    visual_mean: np.ndarray
    visual_std: np.ndarray
    audio_mean: np.ndarray
    audio_std: np.ndarray
    audio_transform: tuple | None = None

    @classmethod
    def from_norm(cls, norm: dict) -> "Standardiser":
        """From norm.json's {"columns", "mean", "std"} (FAP columns start with "fap") and an
        adapted model set's "audio_transform" {"A", "b"}."""
        cols = list(norm["columns"])
        mean, std = dict(zip(cols, norm["mean"])), dict(zip(cols, norm["std"]))
        vis = [c for c in cols if c.startswith("fap")]
        aud = [c for c in cols if not c.startswith("fap")]
        pick = lambda d, names: np.array([d[c] for c in names], dtype=np.float64)
        t = norm.get("audio_transform")
        transform = None if t is None else (np.asarray(t["A"], np.float64),
                                            np.asarray(t["b"], np.float64))
        if transform is not None and (transform[0].shape != (len(aud), len(aud))
                                      or transform[1].shape != (len(aud),)):
            raise ValueError(f"audio_transform of shapes {transform[0].shape} and "
                             f"{transform[1].shape} for {len(aud)} audio features")
        return cls(vis, aud, pick(mean, vis), pick(std, vis), pick(mean, aud), pick(std, aud),
                   transform)

    def audio(self, feats: np.ndarray) -> np.ndarray:
        """Audio features (T, Da) or one frame (Da,) as the models read them: z-scored with
        the training statistics, then the adapted set's audio transform."""
        return transform_audio((feats - self.audio_mean) / self.audio_std,
                               self.audio_transform)

    def faps(self, z: np.ndarray) -> np.ndarray:
        """Standardised visual frames z (T, Dv) or one frame (Dv,) in FAPU."""
        return z * self.visual_std + self.visual_mean


def transform_audio(z: np.ndarray, transform) -> np.ndarray:
    """z-scored audio features (T, Da) or one frame (Da,) after an adapted model set's audio
    transform (A (Da, Da), b (Da,)): z A' + b; ``z`` itself for None."""
    if transform is None:
        return z
    a, b = transform
    return z @ a.T + b


@dataclass
class FrameSet:
    """Standardised frames of several utterances, one array per utterance.

    visual[i] (T_i, Dv) and audio[i] (T_i, Da) are z-scored with the training statistics;
    valid[i] (T_i,) bool. skipped: utterances left out, with the reason; speakers[i]: who
    speaks utterance i; mouth_shapes[i] (T_i,) its frames' Rhubarb shapes from its phone
    alignment (:mod:`avmap.frontend.phones`), None without one; sources[i]: the take it comes
    from (itself, or for an augmented copy in another voice its original).
    """

    utterances: list[str]
    splits: list[str]
    visual: list[np.ndarray]
    audio: list[np.ndarray]
    valid: list[np.ndarray]
    visual_columns: list[str]
    audio_columns: list[str]
    visual_mean: np.ndarray
    visual_std: np.ndarray
    skipped: dict[str, str] = field(default_factory=dict)
    speakers: list[str] = field(default_factory=list)
    mouth_shapes: list = field(default_factory=list)
    sources: list[str] = field(default_factory=list)

    def __post_init__(self):
        if not self.sources:                 # no augmented copies: each take its own source
            self.sources = list(self.utterances)

    def index(self) -> dict[str, int]:
        """Utterance id -> position."""
        return {u: i for i, u in enumerate(self.utterances)}

    def source_ids(self) -> np.ndarray:
        """(U,) int: the source take of each utterance, numbered in order of first
        appearance: an augmented copy shares its original's number, so that a held-out
        fold drawn over these numbers never has a near copy of its takes in training."""
        number = {s: i for i, s in enumerate(dict.fromkeys(self.sources))}
        return np.array([number[s] for s in self.sources], np.int64)

    def select(self, indices) -> "FrameSet":
        """The utterances at ``indices`` (in that order), as a FrameSet of their own."""
        idx = list(indices)
        pick = lambda values: [values[i] for i in idx] if values else []
        return FrameSet(pick(self.utterances), pick(self.splits), pick(self.visual),
                        pick(self.audio), pick(self.valid), self.visual_columns,
                        self.audio_columns, self.visual_mean, self.visual_std, {},
                        pick(self.speakers), pick(self.mouth_shapes), pick(self.sources))

    def transformed(self, transform) -> "FrameSet":
        """The frame set with its audio after the audio transform (A, b)
        (:func:`transform_audio`; itself for None)."""
        if transform is None:
            return self
        return dataclasses.replace(self, audio=[transform_audio(z, transform)
                                                for z in self.audio])

    def prediction_table(self, i: int, method: str, z: np.ndarray) -> pd.DataFrame:
        """Standardised visual frames ``z`` (T_i, Dv) of utterance i as a table in FAPU."""
        table = pd.DataFrame(z * self.visual_std + self.visual_mean, columns=self.visual_columns)
        table.insert(0, "method", method)
        table.insert(0, "frame", np.arange(len(z), dtype=np.int32))
        table.insert(0, "utterance", self.utterances[i])
        return table


def load_frames(paths, norm: dict, splits=("train",)) -> FrameSet:
    """Read frame tables (Parquet) of the wanted splits and z-score them with ``norm``.

    paths: the front end's batch tables, each holding one or more utterances (one that failed
    has no rows). norm: {"columns", "mean", "std"} from the front end (training split only).
    An utterance that lacks a column of ``norm`` is skipped and named in ``skipped``.
    """
    return frames_of_tables((pd.read_parquet(p) for p in paths), norm, splits)


def frames_of_tables(tables, norm: dict, splits=("train",)) -> FrameSet:
    """:func:`load_frames` of frame tables (DataFrames) already read."""
    st = Standardiser.from_norm(norm)
    cols = st.visual_columns + st.audio_columns
    out = FrameSet([], [], [], [], [], st.visual_columns, st.audio_columns, st.visual_mean,
                   st.visual_std)
    takes = (t for table in tables for _, t in table.groupby("utterance", sort=False))
    for t in takes:
        utt, split = t["utterance"].iloc[0], t["split"].iloc[0]
        if split not in splits:
            continue
        missing = [c for c in cols if c not in t.columns or t[c].isna().all()]
        if missing:
            out.skipped[utt] = f"lacks columns {missing}"
            continue
        out.utterances.append(utt)
        out.splits.append(split)
        out.speakers.append(str(t["speaker"].iloc[0]) if "speaker" in t else DEFAULT_SPEAKER)
        out.visual.append((t[st.visual_columns].to_numpy(np.float64) - st.visual_mean)
                          / st.visual_std)
        audio = t[st.audio_columns].to_numpy(np.float64)
        if norm.get("speaker_norm", "none") != "none":
            audio = speaker_normalise(audio, norm["speakers"][str(t["speaker"].iloc[0])])
        out.audio.append(st.audio(audio))
        out.valid.append(t["valid"].to_numpy(bool))
        out.mouth_shapes.append(t["mouth_shape"].to_numpy(str) if "mouth_shape" in t
                                and t["mouth_shape"].notna().all() else None)
        out.sources.append(str(t["source"].iloc[0]) if "source" in t else utt)
    return out
