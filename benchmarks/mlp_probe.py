"""How much a nonlinear regression of the same audio window reaches: a probe, not a method.

    python benchmarks/mlp_probe.py [--results results]

Fits scikit-learn's MLPRegressor (one hidden layer, early stopping, seeded) from a 128-dim PCA
of the 13-frame audio window (the ridge baseline's input: 6 frames of look-ahead, 112.5 ms
with centred deltas) to the centre FAP frame on the training frames of a finished pipeline
run, and prints its mean ACC / normalised MSE over the FAPs on test and validation, beside the
run's ridge and best FHMM method within the same delay (from metrics.csv). It tells whether a
quality target at that delay is within reach of any regression of that window.
"""
import argparse
import json
import time
from pathlib import Path

import numpy as np
import pandas as pd
from sklearn.decomposition import PCA
from sklearn.neural_network import MLPRegressor

from avmap import baselines, windows


def score(model, pca, scale, fs):
    """Mean over FAPs of ACC and normalised MSE on the valid frames of ``fs``."""
    pred = [model.predict(pca.transform(baselines.audio_windows(a)) / scale)[ok]
            for a, ok in zip(fs.audio, fs.valid)]
    p, t = np.vstack(pred), np.vstack([v[ok] for v, ok in zip(fs.visual, fs.valid)])
    acc = np.mean([np.corrcoef(p[:, j], t[:, j])[0, 1] for j in range(t.shape[1])])
    return acc, np.mean(((p - t) ** 2).mean(axis=0) / t.var(axis=0))


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--results", default="results")
    ap.add_argument("--hidden", type=int, default=128)
    ap.add_argument("--alpha", type=float, default=10.0, help="L2 penalty")
    args = ap.parse_args()
    res = Path(args.results)
    norm = json.loads((res / "features" / "norm.json").read_text())
    tables = sorted((res / "frames").glob("*.parquet"))
    load = lambda split: windows.load_frames(tables, norm, splits=(split,))
    x, visual, centres, _ = baselines.training_pairs(load("train"))
    t0 = time.perf_counter()
    pca = PCA(128, random_state=0).fit(x)
    z = pca.transform(x)
    scale = z.std(axis=0)
    model = MLPRegressor(hidden_layer_sizes=(args.hidden,), alpha=args.alpha,
                         early_stopping=True, random_state=0, max_iter=200)
    model.fit(z / scale, visual[centres])
    print(f"MLP ({args.hidden} hidden, alpha {args.alpha:g}) on {len(x)} training windows, "
          f"fitted in {time.perf_counter() - t0:.0f} s")
    metrics = pd.read_csv(res / "metrics.csv")
    mean = metrics[metrics["fap"] == "mean"]
    for split in ("test", "validation"):
        acc, mse = score(model, pca, scale, load(split))
        m = mean[(mean["split"] == split) & (mean["delay_ms"] <= 112.5 + 1e-9)]
        ridge = m[m["method"] == "ridge"].iloc[0]
        fhmm = m[m["method"].str.startswith("fhmmi")].sort_values("acc").iloc[-1]
        print(f"{split}: MLP ACC {acc:.3f} MSE {mse:.3f}; ridge {ridge['acc']:.3f} / "
              f"{ridge['mse']:.3f}; best FHMM within 112.5 ms {fhmm['method']} "
              f"{fhmm['acc']:.3f} / {fhmm['mse']:.3f}")


if __name__ == "__main__":
    main()
