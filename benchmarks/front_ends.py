"""Finished runs side by side, e.g. one per audio front end (``frontend.audio``): each core
method's ACC with its 95 % interval (results/metrics_ci.csv: a bootstrap over the takes) per
split, and each run's difference to the first.

    python benchmarks/front_ends.py --runs mfcc=RUN1/results whisper-base=RUN2/results
        [--methods fhmmi-hybrid-trajectory ridge ...] [--per-speaker] [--record]

``--per-speaker``: also each method's mean ACC on each held-out speaker's takes alone.

A run is ``benchmarks/pipeline.py --workdir DIR [--set frontend.audio=whisper-base]``.
"""
import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _record  # noqa: E402
import _run  # noqa: E402

import pandas as pd  # noqa: E402

from avmap.evaluation import scoring  # noqa: E402

#: The methods of the default set and the honest baselines beside them.
CORE = ("fhmmi-hybrid-trajectory", "gmm-mlpg", "expert-trajectory", "mlp", "ridge",
        "fhmmi-middle")
SPLITS = ("test", "validation", "new_speaker")


def table(runs: dict[str, Path], methods) -> pd.DataFrame:
    """One row per method, for each run and split "acc [lo, hi]" and, after the first run,
    its ACC minus the first run's."""
    ci = {name: pd.read_csv(Path(d) / "metrics_ci.csv").drop_duplicates(["method", "split"])
          .set_index(["method", "split"]) for name, d in runs.items()}
    first = next(iter(ci))
    rows = []
    for m in methods:
        row = {"method": m}
        for name, c in ci.items():
            for s in SPLITS:
                if (m, s) not in c.index:
                    continue
                r = c.loc[(m, s)]
                row[f"{name} {s}"] = f"{r.acc:.3f} [{r.acc_lo:.3f}, {r.acc_hi:.3f}]"
                if name != first and (m, s) in ci[first].index:
                    row[f"{name} - {first} {s}"] = f"{r.acc - ci[first].loc[(m, s)].acc:+.3f}"
        rows.append(row)
    return pd.DataFrame(rows).set_index("method")


def per_speaker(results: Path, methods) -> pd.DataFrame:
    """Mean ACC over FAPs (:func:`avmap.evaluation.scoring.metrics`) of each of ``methods``
    on each speaker's takes of each split, one row per split and speaker."""
    results = Path(results)
    truth = _run.tables(results)
    truth = truth[truth["split"].isin(SPLITS)]
    truth["split"] = truth["split"] + " " + truth["speaker"]
    faps = [c for c in truth.columns if c.startswith("fap")]
    preds = _run.tables(results, "synthesis")
    m = scoring.metrics(preds[preds["method"].isin(methods)], truth, faps)
    t = m[m["fap"] == "mean"].pivot(index="split", columns="method", values="acc")
    return t[[c for c in methods if c in t.columns]].round(3)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", nargs="+", required=True, metavar="NAME=RESULTS")
    ap.add_argument("--methods", nargs="+", default=list(CORE))
    ap.add_argument("--per-speaker", action="store_true")
    args = ap.parse_args()
    runs = dict(r.split("=", 1) for r in args.runs)
    t = table(runs, args.methods)
    for s in SPLITS:
        cols = [c for c in t.columns if c.endswith(f" {s}")]
        print(f"\n{s}:")
        print(t[cols].to_markdown(disable_numparse=True))
    for name, d in runs.items() if args.per_speaker else ():
        print(f"\n{name}, per speaker:")
        print(per_speaker(d, args.methods).to_markdown())


if __name__ == "__main__":
    with _record.recorded(Path(__file__).stem):
        main()
