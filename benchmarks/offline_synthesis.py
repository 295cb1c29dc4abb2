"""Offline synthesis speed on one core: real-time factor of the bulk implementation, and its
ratio against a straightforward one (hmmlearn decode per window and subset, EM in Python).

    python benchmarks/offline_synthesis.py [--results results] [--naive-windows 20]

Uses the models and frames of a finished pipeline run (results/models, results/frames).
"""
import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _onecore  # noqa: E402,F401

import numpy as np  # noqa: E402

from avmap import fhmm, inversion, windows  # noqa: E402


def naive_window(models: dict, audio_win: np.ndarray, cfg) -> np.ndarray:
    """One window the straightforward way: hmmlearn per subset, EM looping over frames."""
    best = max(models, key=lambda s: models[s].audio_decode(audio_win)[0])
    m = models[best]
    _, path = m.audio_decode(audio_win)
    v = m.visual_hmm_
    w, mu, var = (np.asarray(a) for a in (v.weights_, v.means_, v.covars_))
    o = np.stack([np.einsum("m,md->d", w[s], mu[s])
                  for s in fhmm.flat_segments(1, len(audio_win), len(w))])
    for _ in range(cfg.max_iter):
        post = v.predict_proba(o)
        new = np.empty_like(o)
        for t in range(len(o)):
            cw, cm, cv = m.coupling_[path[t]]
            lc = np.array([np.log(cw[k]) + fhmm.log_normal_diag(o[t], cm[k], cv[k])
                           for k in range(len(cw))])
            h = np.exp(lc - lc.max())
            h /= h.sum()
            num = sum(cfg.k1 * h[k] * cm[k] / cv[k] for k in range(len(cw)))
            den = sum(cfg.k1 * h[k] / cv[k] for k in range(len(cw)))
            for i in range(len(w)):
                lm = np.array([np.log(w[i, l]) + fhmm.log_normal_diag(o[t], mu[i, l], var[i, l])
                               for l in range(w.shape[1])])
                r = np.exp(lm - lm.max())
                r /= r.sum()
                for l in range(w.shape[1]):
                    num = num + cfg.k2 * post[t, i] * r[l] * mu[i, l] / var[i, l]
                    den = den + cfg.k2 * post[t, i] * r[l] / var[i, l]
            new[t] = num / den
        done = np.abs(new - o).max() < cfg.tol
        o = new
        if done:
            break
    return o[len(o) // 2]


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--results", default="results")
    ap.add_argument("--naive-windows", type=int, default=20)
    args = ap.parse_args()
    results = Path(args.results)
    models = {}
    for p in sorted((results / "models").glob("shard*.npz")):
        models.update(fhmm.load(p.with_suffix("")))
    bank = inversion.ModelBank.from_models(models)
    norm = json.loads((results / "features" / "norm.json").read_text())
    fs = windows.load_frames(sorted((results / "frames").glob("*.parquet")), norm,
                             splits=("test",))
    cfg = inversion.SynthesisConfig()
    frames = sum(len(a) for a in fs.audio)
    t0 = time.perf_counter()
    for audio in fs.audio:
        scores = inversion.score_windows(bank, audio)
        chosen = inversion.choose_subsets(scores)
        paths = inversion.viterbi_paths(bank, audio, chosen)
        inv = inversion.invert(bank, chosen, paths, cfg.k1, cfg.k2, cfg.tol, cfg.max_iter)
        inversion.assemble(inv.windows, "middle")
    bulk = time.perf_counter() - t0
    audio = inversion.pad_edges(fs.audio[0], 6)
    t0 = time.perf_counter()
    for c in range(args.naive_windows):
        naive_window(models, audio[c:c + 13], cfg)
    naive = (time.perf_counter() - t0) / args.naive_windows
    rtf_bulk = frames * 0.01 / bulk
    rtf_naive = 0.01 / naive
    print(f"subsets: {len(bank)}; test audio: {frames * 0.01:.1f} s in {len(fs.audio)} utterances")
    print(f"bulk (avmap.inversion, fhmmi-middle): {bulk:.2f} s -> {rtf_bulk:.1f}x real time "
          f"on one core (target >= 300x)")
    print(f"straightforward (hmmlearn per window and subset, EM in Python): "
          f"{naive * 1000:.1f} ms per 10 ms frame -> {rtf_naive:.2f}x real time "
          f"({args.naive_windows} windows)")
    print(f"ratio bulk / straightforward: {rtf_bulk / rtf_naive:.0f}x")


if __name__ == "__main__":
    main()
