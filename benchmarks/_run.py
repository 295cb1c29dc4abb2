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


def open_run(args):
    """(model set, manifest path, its rows of ``args.splits``, every frame table of the run
    concatenated) of ``args.results``."""
    results = Path(args.results)
    ms = modelset.open_model_set(results / "models")
    manifest = Path(args.manifest or results / "corpus" / "manifest.csv")
    rows = [r for r in corpus.read_manifest(manifest) if r.split in args.splits]
    truth = pd.concat([pd.read_parquet(p) for p in sorted((results / "frames").glob("*.parquet"))],
                      ignore_index=True)
    return ms, manifest, rows, truth
