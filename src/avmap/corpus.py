"""The corpus contract: a ``manifest.csv`` naming every take's C3D and WAV file, its sentence,
repetition, split and (optionally) speaker, audio offset and phone alignment (a
``start<TAB>end<TAB>phone`` file, :mod:`avmap.frontend.phones`). Shared by the demo corpus (:mod:`avmap.demo`) and
any user corpus.

Splits: ``train``, ``validation`` and ``test`` (required), and ``new_speaker`` (optional): takes
of speakers who have no training take, the voices and faces a model set never saw; and
``adaptation`` (optional): other takes of such speakers, to adapt a model set to them
(:mod:`avmap.app.adaptation`), never trained on nor scored.
"""
from __future__ import annotations

import bisect
import csv
import io
import itertools
import math
import re
from dataclasses import asdict, dataclass
from pathlib import Path

MANIFEST_COLUMNS = ("utterance", "sentence", "repetition", "split", "c3d", "wav", "text")
OPTIONAL_COLUMNS = ("offset_s", "speaker", "phones")
SPLITS = ("train", "validation", "test", "new_speaker", "adaptation")
REQUIRED_SPLITS = ("train", "validation", "test")
#: The splits every method is synthesised and scored on (those the corpus has).
EVALUATED_SPLITS = ("validation", "test", "new_speaker")
#: The speaker of takes whose manifest has no speaker column (or leaves it empty).
DEFAULT_SPEAKER = "speaker"


@dataclass
class Utterance:
    """One row of the manifest (paths relative to the manifest)."""

    utterance: str
    sentence: str        # an id shared by the repetitions of a sentence (any text, e.g. DP-01)
    repetition: int
    split: str
    c3d: str
    wav: str
    text: str
    offset_s: float = 0.0  # optional manifest column: audio start minus mocap start (s)
    speaker: str = DEFAULT_SPEAKER  # optional manifest column: who speaks (any id)
    phones: str = ""     # optional manifest column: the take's phone alignment (avmap.frontend.phones)


#: Utterance ids become file names: letters, digits, ".", "_" and "-", not starting with ".".
SAFE_ID = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]*")


class ManifestError(ValueError):
    """A manifest that cannot be used; the message names the file, line and column."""


def _value(path, line, column, text, kind):
    """``text`` of ``column`` on ``line`` as ``kind`` (int or float), or a named error."""
    try:
        value = kind(text)
    except (TypeError, ValueError):
        raise ManifestError(f"{path}, line {line}, column {column}: {text!r} is not "
                            f"{'an integer' if kind is int else 'a number'}") from None
    if kind is float and not math.isfinite(value):
        raise ManifestError(f"{path}, line {line}, column {column}: {text!r} is not finite")
    return value


def _inside(path, line, column, rel: str) -> str:
    """A file path of the manifest, refused when empty, absolute or leaving its folder as
    written (a ``..`` above it); symbolic links inside the folder (data on shared storage)
    are followed, wherever they point."""
    parts = Path(rel).parts
    depth = [sum(1 if p != ".." else -1 for p in parts[:k + 1] if p != ".")
             for k in range(len(parts))]
    if not rel or Path(rel).is_absolute() or min(depth, default=0) < 0:
        raise ManifestError(f"{path}, line {line}, column {column}: {rel!r} is not a path "
                            "inside the corpus folder (paths are relative to the manifest)")
    return rel


def _manifest_text(path: Path) -> str:
    """The manifest's text: UTF-8, with or without the byte-order mark a spreadsheet's
    "CSV UTF-8" writes; ManifestError naming the line of the first byte that is not UTF-8."""
    raw = path.read_bytes()
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise ManifestError(f"{path}, line {line}: byte 0x{raw[exc.start]:02x} is not UTF-8; "
                            "save the manifest as UTF-8 (a spreadsheet's \"CSV UTF-8\")") \
            from None


def read_manifest(path: str | Path) -> list[Utterance]:
    """Read and check a corpus manifest; paths in the result stay relative to the manifest.

    Refused, naming file, line and column: missing columns, a split other than train /
    validation / test / new_speaker / adaptation, a repetition that is no integer or an offset_s that is no number,
    utterance ids that are not safe as file names or not unique, paths that are absolute
    or leave the corpus folder; a manifest without a train, validation or test take; and a
    new_speaker or adaptation take whose speaker has training takes.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such manifest")
    reader = csv.DictReader(io.StringIO(_manifest_text(path), newline=""))
    missing = [c for c in MANIFEST_COLUMNS if c not in (reader.fieldnames or [])]
    if missing:
        raise ManifestError(f"{path}: manifest lacks columns {missing}; it has "
                            f"{reader.fieldnames}")
    rows, seen = [], {}
    for i, r in enumerate(reader, start=2):
        short = [c for c in reader.fieldnames if r.get(c) is None]
        if short:
            raise ManifestError(f"{path}, line {i}: {len(reader.fieldnames) - len(short)} "
                                f"cells, {len(reader.fieldnames)} columns: no "
                                f"{', '.join(short)}")
        if r["split"] not in SPLITS:
            raise ManifestError(f"{path}, line {i}, column split: {r['split']!r} is not "
                                f"one of {SPLITS}")
        utt = r["utterance"] or ""
        if not SAFE_ID.fullmatch(utt):
            raise ManifestError(f"{path}, line {i}, column utterance: {utt!r} is not a "
                                "safe id (letters, digits, '.', '_', '-'; it names files)")
        if utt in seen:
            raise ManifestError(f"{path}, line {i}, column utterance: {utt!r} is already "
                                f"the id of line {seen[utt]}")
        seen[utt] = i
        rows.append(Utterance(
            utt, str(r["sentence"]).strip(), _value(path, i, "repetition", r["repetition"], int),
            r["split"], _inside(path, i, "c3d", r["c3d"]),
            _inside(path, i, "wav", r["wav"]), r["text"],
            _value(path, i, "offset_s", r.get("offset_s") or 0.0, float),
            (r.get("speaker") or "").strip() or DEFAULT_SPEAKER,
            _inside(path, i, "phones", r["phones"]) if (r.get("phones") or "").strip()
            else ""))
    trained = {r.speaker for r in rows if r.split == "train"}
    for i, r in enumerate(rows, start=2):
        if r.split in ("new_speaker", "adaptation") and r.speaker in trained:
            raise ManifestError(f"{path}, line {i}, column speaker: {r.speaker!r} has training "
                                f"takes, so this {r.split} take cannot be of a new speaker")
    for split in REQUIRED_SPLITS:
        if not any(r.split == split for r in rows):
            raise ManifestError(f"{path}: no {split} take ({len(rows)} rows); the pipeline "
                                "needs train, validation and test takes")
    return rows


def evaluated_splits(rows: list[Utterance]) -> list[str]:
    """The evaluated splits (:data:`EVALUATED_SPLITS`) that ``rows`` have takes of."""
    have = {r.split for r in rows}
    return [s for s in EVALUATED_SPLITS if s in have]


#: The front end's work on an augmented copy of a take, in takes: its signal-level voice
#: (room, noise) and a second feature extraction. Measured on the demo corpus: 0.11 s per take,
#: 0.85 s with 2 copies (``frames.process_utterance``, augment 0 against 2).
COPY_COST = 3.5


def front_end_batches(takes: list[tuple[str, str]], per_job: int,
                      augment: int = 0) -> dict[str, list[str]]:
    """The front end's jobs {"b0000": [utterance, ...], ...} for ``takes`` [(utterance,
    split)] in corpus order: ceil(N / ``per_job``) batches of consecutive takes (the frame
    tables keep the corpus order), cut where they hold about equal work, a training take
    counting 1 + :data:`COPY_COST` x ``augment`` (its augmented copies), any other 1."""
    if not takes:
        return {}
    n = math.ceil(len(takes) / per_job)
    cost = list(itertools.accumulate(1 + COPY_COST * augment if split == "train" else 1
                                     for _, split in takes))
    bounds = {0, len(takes)}
    for k in range(1, n):                 # the cut whose work before it is nearest k / n
        target = cost[-1] * k / n
        j = bisect.bisect_left(cost, target)          # takes before: j or j + 1
        bounds.add(j if j and target - cost[j - 1] <= cost[j] - target else j + 1)
    bounds = sorted(bounds)
    return {f"b{k:04d}": [u for u, _ in takes[a:b]]
            for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:]))}


def write_manifest(path: Path, rows: list[Utterance]) -> None:
    """Write ``rows`` as a manifest (the required columns, then speaker, and phones when a
    row has a phone alignment)."""
    extra = ("speaker", "phones") if any(r.phones for r in rows) else ("speaker",)
    with open(path, "w", newline="") as h:
        w = csv.DictWriter(h, fieldnames=MANIFEST_COLUMNS + extra, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow(asdict(r))
