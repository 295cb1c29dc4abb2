"""Offline synthesis speed on one core: real-time factor of the bulk implementation, and its
ratio against a straightforward one (hmmlearn decode per window and subset, EM in Python).

    python benchmarks/offline_synthesis.py [--results results] [--naive-windows 20]

Uses the models and frames of a finished pipeline run (results/models, results/frames).
"""
import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _onecore  # noqa: E402,F401

import numpy as np  # noqa: E402

from avmap import assembly, inversion, modelset, reference, subsets, windows  # noqa: E402


def naive_window(models: dict, audio_win: np.ndarray, cfg) -> np.ndarray:
    """One window the straightforward way: hmmlearn per subset, EM looping over frames."""
    best, path = reference.best_subset(models, audio_win)
    o = reference.invert_window(models[best], path, cfg.k1, cfg.k2, cfg.tol, cfg.max_iter)
    return o[len(o) // 2]


def bulk_middle(bank, audio, cfg):
    """fhmmi-middle frames (T, Dv) of one utterance the bulk way, and Viterbi runs per window."""
    emis = subsets.frame_emissions(bank, windows.pad_edges(audio, 6))
    chosen, runs = subsets.best_subsets(bank, emis)
    paths = subsets.state_paths(bank, emis, chosen)
    inv = inversion.invert(bank, chosen, paths, cfg.k1, cfg.k2, cfg.tol, cfg.max_iter)
    return assembly.assemble(inv.windows, "middle"), runs


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--results", default="results")
    ap.add_argument("--naive-windows", type=int, default=20)
    args = ap.parse_args()
    results = Path(args.results)
    ms = modelset.open_model_set(results / "models")
    models, bank = ms.models, ms.bank()
    fs = windows.load_frames(sorted((results / "frames").glob("*.parquet")), ms.norm,
                             splits=("test",))
    cfg = ms.synthesis
    frames = sum(len(a) for a in fs.audio)
    bulk_middle(bank, fs.audio[0][:20], cfg)      # compile the kernels (cached) before timing
    t0 = time.perf_counter()
    runs = np.concatenate([bulk_middle(bank, audio, cfg)[1] for audio in fs.audio])
    bulk = time.perf_counter() - t0
    audio = windows.pad_edges(fs.audio[0], 6)
    t0 = time.perf_counter()
    for c in range(args.naive_windows):
        naive_window(models, audio[c:c + 13], cfg)
    naive = (time.perf_counter() - t0) / args.naive_windows
    rtf_bulk = frames * 0.01 / bulk
    rtf_naive = 0.01 / naive
    print(f"subsets: {len(bank)}; test audio: {frames * 0.01:.1f} s in {len(fs.audio)} utterances")
    print(f"bulk (avmap.inversion, fhmmi-middle): {bulk:.2f} s -> {rtf_bulk:.1f}x real time "
          f"on one core (target >= 300x)")
    print(f"branch and bound: {runs.mean():.1f} of {len(bank)} subsets Viterbi-scored per "
          f"window on average (max {runs.max()})")
    print(f"straightforward (hmmlearn per window and subset, EM in Python): "
          f"{naive * 1000:.1f} ms per 10 ms frame -> {rtf_naive:.2f}x real time "
          f"({args.naive_windows} windows)")
    print(f"ratio bulk / straightforward: {rtf_bulk / rtf_naive:.0f}x")


if __name__ == "__main__":
    main()
