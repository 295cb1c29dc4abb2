"""A finished run as the benchmarks that score its held-out WAVs read it: the model set, the
corpus manifest's takes of some splits and the frame tables (the truth)."""
from pathlib import Path

import pandas as pd

from avmap import corpus
from avmap.app import modelset


def add_flags(ap, splits: list[str]) -> None:
    ap.add_argument("--results", default="results")
    ap.add_argument("--splits", nargs="+", default=splits)
    ap.add_argument("--manifest", help="the corpus manifest (default: the demo corpus's)")


def tables(results, kind: str = "frames") -> pd.DataFrame:
    """Every table of a finished run's ``results``/``kind`` (frames: the truth and the
    features; synthesis: the methods' predictions) concatenated, in file order."""
    return pd.concat([pd.read_parquet(p) for p in sorted((Path(results) / kind).glob("*.parquet"))],
                     ignore_index=True)


def open_run(args):
    """(model set, manifest path, its rows of ``args.splits``, every frame table of the run
    concatenated) of ``args.results``."""
    results = Path(args.results)
    ms = modelset.open_model_set(results / "models")
    manifest = Path(args.manifest or results / "corpus" / "manifest.csv")
    rows = [r for r in corpus.read_manifest(manifest) if r.split in args.splits]
    return ms, manifest, rows, tables(results)
