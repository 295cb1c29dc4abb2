"""Offline synthesis speed on one core: real-time factor of the bulk implementation, and its
ratio against a straightforward one (hmmlearn decode per window and subset, EM in Python);
the pipeline's default method on one core, from the test takes' features and as the whole
``avmap synthesize`` command on one WAV of the test takes (start-up, reading, features,
synthesis, the CSV); and the speed-up of ``--jobs 2`` on a long input (the test audio repeated
to at least 300 s; joblib threads), with its output compared to one process.

    python benchmarks/offline_synthesis.py [--results results] [--manifest M]
        [--naive-windows 20] [--max-iter N] [--tol T]

Uses the models and frames of a finished pipeline run (results/models, results/frames).
"""
import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _record  # noqa: E402
import _flags  # noqa: E402
import _onecore  # noqa: E402,F401

import numpy as np  # noqa: E402
from scipy.io import wavfile  # noqa: E402

from avmap import corpus  # noqa: E402
from avmap.app import modelset  # noqa: E402
from avmap.frontend import features, windows  # noqa: E402
from avmap.synthesis import assembly, inversion, reference, subsets, synthesize  # noqa: E402
from avmap.synthesis._em import LANES  # noqa: E402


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


def command_line(results: Path, manifest: Path, ms) -> tuple[float, float, str]:
    """(seconds of audio, wall seconds, the command's last line) of ``avmap synthesize`` with
    the run's model set on one WAV of every test take of ``manifest`` end to end, at the
    models' rate (a new process: start-up included)."""
    takes = [r for r in corpus.read_manifest(manifest) if r.split == "test"]
    rate = ms.norm.get("audio_rate")
    audio = [features.to_rate(*features.read_wav(manifest.parent / r.wav), rate)[0]
             for r in takes]
    with tempfile.TemporaryDirectory() as tmp:
        wav, out = Path(tmp) / "test_takes.wav", Path(tmp) / "faps.csv"
        wavfile.write(wav, rate, np.concatenate(audio).astype(np.float32))
        t0 = time.perf_counter()
        run = subprocess.run([sys.executable, "-m", "avmap.app.cli", "synthesize", "--models",
                              str(results / "models"), "--wav", str(wav), "--out", str(out)],
                             capture_output=True, text=True, check=True)
        wall = time.perf_counter() - t0
    return sum(len(a) for a in audio) / rate, wall, run.stdout.strip().splitlines()[-1]


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--results", default="results")
    ap.add_argument("--manifest", help="the corpus manifest (default: the demo corpus's)")
    ap.add_argument("--naive-windows", type=int, default=20)
    _flags.add_flags(ap)
    args = ap.parse_args()
    results = Path(args.results)
    ms = modelset.open_model_set(results / "models")
    models, bank = ms.models, ms.bank
    fs = windows.load_frames(sorted((results / "frames").glob("*.parquet")), ms.norm,
                             splits=("test",))
    cfg = _flags.settings(ms, args)
    frames = sum(len(a) for a in fs.audio)
    bulk_middle(bank, fs.audio[0][:20], cfg)      # compile the kernels (cached) before timing:
    bulk_middle(bank, fs.audio[0][:3 * LANES], cfg)    # one window at a time, lanes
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
    print(f"subsets: {len(bank)}; test audio: {frames * 0.01:.1f} s in {len(fs.audio)} utterances; "
          f"EM max_iter {cfg.max_iter}, tol {cfg.tol:g}")
    print(f"bulk (avmap.synthesis.inversion, fhmmi-middle): {bulk:.2f} s -> {rtf_bulk:.1f}x real time "
          f"on one core (target >= 300x)")
    print(f"branch and bound: {runs.mean():.1f} of {len(bank)} subsets Viterbi-scored per "
          f"window on average (max {runs.max()})")
    print(f"straightforward (hmmlearn per window and subset, EM in Python): "
          f"{naive * 1000:.1f} ms per 10 ms frame -> {rtf_naive:.2f}x real time "
          f"({args.naive_windows} windows)")
    print(f"ratio bulk / straightforward: {rtf_bulk / rtf_naive:.0f}x")
    default = ms.default_method or "fhmmi-middle"
    dyn, hyb = ms.dynamics(), ms.hybrid()
    method = lambda audio, jobs=1: synthesize.synthesize_method(bank, audio, cfg, default,
                                                              ms.window, dynamics=dyn, jobs=jobs,
                                                              hybrid=hyb)
    method(fs.audio[0][:50])
    t0 = time.perf_counter()
    for audio in fs.audio:
        method(audio)
    took = time.perf_counter() - t0
    print(f"default method {default}, synthesis from the test takes' features: {took:.2f} s -> "
          f"{frames * 0.01 / took:.1f}x real time on one core (target >= 300x)")
    seconds, wall, line = command_line(results, Path(args.manifest or results / "corpus"
                                                     / "manifest.csv"), ms)
    print(f"the whole command, avmap synthesize on one WAV of the test takes ({seconds:.1f} s): "
          f"{wall:.2f} s wall -> {seconds / wall:.1f}x real time on one core, start-up, "
          f"reading, features and the CSV included; it says: {line}")
    long = np.concatenate(fs.audio * int(np.ceil(30000 / frames)))
    method(long[:2000], jobs=2)                 # load the kernels
    t0 = time.perf_counter()
    one = method(long)
    t1 = time.perf_counter()
    two = method(long, jobs=2)
    t2 = time.perf_counter()
    print(f"--jobs 2 on {len(long) / 100:.0f} s of audio: {t1 - t0:.2f} s with 1 thread, "
          f"{t2 - t1:.2f} s with 2 -> speed-up {(t1 - t0) / (t2 - t1):.2f} (target >= 1.6); "
          f"outputs identical: {bool(np.array_equal(one, two))}")


if __name__ == "__main__":
    with _record.recorded(Path(__file__).stem):
        main()
