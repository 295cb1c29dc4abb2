"""Speed against quality of the synthesis settings, on one core: per setting, a method's
real-time factor on the test audio of a finished run, and its ACC and normalised MSE on
the test and validation utterances (the means over the FAPs of :func:`avmap.evaluation.scoring.
metrics`, which makes metrics.csv).

    python benchmarks/em_settings.py [--results results] [--method M]
        [--set max_iter=5,tol=0.01 ...]

Each --set is one more row (synthesis keys: max_iter, tol, n_best, k1, k2, subset_scale);
without any, the rows are the model set's own settings, a tighter EM (max_iter 20 and 10
with tol 0.001), and n_best 2 and 1. The settings change only the synthesis: the hybrid's calibration stays
the one the pipeline made with the model set's settings.
"""
import argparse
import dataclasses
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _record  # noqa: E402
import _onecore  # noqa: E402,F401

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from avmap.app import modelset  # noqa: E402
from avmap.evaluation import scoring  # noqa: E402
from avmap.frontend import windows  # noqa: E402
from avmap.synthesis import synthesize  # noqa: E402

ROWS = ("", "max_iter=20,tol=0.001", "max_iter=10,tol=0.001", "n_best=2", "n_best=1")


def parse(row: str) -> dict:
    """{key: value} of "key=value,key=value" (ints stay ints)."""
    out = {}
    for item in filter(None, row.split(",")):
        key, value = item.split("=")
        out[key] = int(value) if value.lstrip("-").isdigit() else float(value)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--results", default="results")
    ap.add_argument("--method", help="default: the model set's default method")
    ap.add_argument("--set", action="append", dest="rows", metavar="KEY=VALUE[,...]")
    args = ap.parse_args()
    results = Path(args.results)
    ms = modelset.open_model_set(results / "models")
    bank, dyn, hyb = ms.bank, ms.dynamics(), ms.hybrid()
    method = args.method or ms.default_method or "fhmmi-middle"
    tables = sorted((results / "frames").glob("*.parquet"))
    splits = {s: windows.load_frames(tables, ms.norm, splits=(s,)) for s in ("test", "validation")}
    test = splits["test"]
    seconds = sum(len(a) for a in test.audio) * 0.01

    def run(cfg, audios):
        return [synthesize.synthesize_method(bank, a, cfg, method, ms.window, dynamics=dyn,
                                            hybrid=hyb) for a in audios]

    run(ms.synthesis, [test.audio[0][:60]])              # compile the kernels first
    print(f"method {method}; {len(bank)} subsets; test audio {seconds:.1f} s; settings as "
          f"trained: {dataclasses.asdict(ms.synthesis)}")
    speed, parts = {}, []
    for row in args.rows or ROWS:
        name = row or "as trained"
        cfg = dataclasses.replace(ms.synthesis, **parse(row))
        best = np.inf
        for _ in range(3):                                # the fastest of three passes
            t0 = time.perf_counter()
            pred = run(cfg, test.audio)
            best = min(best, time.perf_counter() - t0)
        speed[name] = seconds / best
        for fs, frames in ((test, pred), (splits["validation"],
                                          run(cfg, splits["validation"].audio))):
            parts += [fs.prediction_table(i, name, z) for i, z in enumerate(frames)]
    truth = pd.concat([pd.read_parquet(p) for p in tables], ignore_index=True)
    table = scoring.metrics(pd.concat(parts, ignore_index=True), truth, test.visual_columns)
    mean = table[table["fap"] == "mean"].set_index(["method", "split"])
    print("setting | real time, one core | test ACC / NMSE | validation ACC / NMSE")
    for name, rtf in speed.items():
        t, v = mean.loc[(name, "test")], mean.loc[(name, "validation")]
        print(f"{name} | {rtf:.1f}x | {t['acc']:.4f} / {t['mse']:.4f} | "
              f"{v['acc']:.4f} / {v['mse']:.4f}")

if __name__ == "__main__":
    with _record.recorded(Path(__file__).stem):
        main()
