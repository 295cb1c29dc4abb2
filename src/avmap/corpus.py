"""The corpus contract: a ``manifest.csv`` naming every take's C3D and WAV file, its sentence,
repetition and split. Shared by the demo corpus (:mod:`avmap.demo`) and any user corpus.
"""
from __future__ import annotations

import csv
from dataclasses import asdict, dataclass
from pathlib import Path

MANIFEST_COLUMNS = ("utterance", "sentence", "repetition", "split", "c3d", "wav", "text")
SPLITS = ("train", "validation", "test")


@dataclass
class Utterance:
    """One row of the manifest (paths relative to the manifest)."""

    utterance: str
    sentence: int
    repetition: int
    split: str
    c3d: str
    wav: str
    text: str
    offset_s: float = 0.0  # optional manifest column: audio start minus mocap start (s)


def read_manifest(path: str | Path) -> list[Utterance]:
    """Read and check a corpus manifest; paths in the result stay relative to the manifest."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such manifest")
    with open(path, newline="") as h:
        reader = csv.DictReader(h)
        missing = [c for c in MANIFEST_COLUMNS if c not in (reader.fieldnames or [])]
        if missing:
            raise ValueError(f"{path}: manifest lacks columns {missing}; it has "
                             f"{reader.fieldnames}")
        rows = []
        for i, r in enumerate(reader, start=2):
            if r["split"] not in SPLITS:
                raise ValueError(f"{path}, line {i}: split {r['split']!r} is not one of {SPLITS}")
            rows.append(Utterance(r["utterance"], int(r["sentence"]), int(r["repetition"]),
                                  r["split"], r["c3d"], r["wav"], r["text"],
                                  float(r.get("offset_s") or 0.0)))
    ids = [r.utterance for r in rows]
    if len(set(ids)) != len(ids):
        raise ValueError(f"{path}: utterance ids are not unique")
    return rows


def write_manifest(path: Path, rows: list[Utterance]) -> None:
    with open(path, "w", newline="") as h:
        w = csv.DictWriter(h, fieldnames=MANIFEST_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow(asdict(r))
