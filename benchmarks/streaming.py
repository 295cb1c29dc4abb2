"""Streaming synthesis on one core: compute per 10 ms frame (p50 / p99) and delay.

    python benchmarks/streaming.py [--results results] [--method fhmmi-causal]
        [--max-iter N] [--tol T]

Without --method: the model set's streaming default (``avmap stream``'s), the streamable
method with the lowest validation MSE.

Feeds the test utterances' WAVs of a finished pipeline run one 10 ms hop at a time.
"""
import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _record  # noqa: E402
import _flags  # noqa: E402
import _onecore  # noqa: E402,F401

import numpy as np  # noqa: E402

from avmap import corpus  # noqa: E402
from avmap.app import modelset  # noqa: E402
from avmap.frontend import features  # noqa: E402
from avmap.synthesis import methods, stream  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--results", default="results")
    ap.add_argument("--method", choices=methods.STREAMABLE)
    _flags.add_flags(ap)
    args = ap.parse_args()
    results = Path(args.results)
    ms = modelset.open_model_set(results / "models")
    bank, norm, cfg = ms.bank, ms.norm, _flags.settings(ms, args)
    args.method = args.method or ms.stream_method
    manifest = results / "corpus" / "manifest.csv"
    rows = [r for r in corpus.read_manifest(manifest) if r.split == "test"]
    per_frame, waits = [], []
    def read(row):               # at the models' rate, as avmap stream reads it
        x, rate = features.read_wav(manifest.parent / row.wav)
        return features.to_rate(x, rate, norm.get("audio_rate"))

    x, rate = read(rows[0])                                       # compile the kernels first
    hyb = ms.hybrid()
    warm = stream.StreamingSynthesizer(bank, norm, rate, cfg, args.method,
                                       hybrid=hyb)
    warm.push(x[:rate // 2])
    warm.flush()
    for r in rows:
        x, rate = read(r)
        synth = stream.StreamingSynthesizer(bank, norm, rate, cfg,
                                            args.method, hybrid=hyb)
        win, step = synth.window_samples, synth.hop_samples
        hops = [x[:win]] + [x[win + k * step: win + (k + 1) * step]
                            for k in range((len(x) - win) // step)]
        for hop in hops:
            t0 = time.perf_counter()
            out = synth.push(hop)
            dt = time.perf_counter() - t0
            if out:
                per_frame += [dt / len(out)] * len(out)     # each frame its share
                waits += [dt] * len(out)       # ... and the push it waits for, whole
        synth.flush()
    c, w = np.array(per_frame) * 1000, np.array(waits) * 1000
    algorithmic = synth.delay_ms
    print(f"subsets: {len(bank)}; method {args.method}; {len(c)} frames of {len(rows)} test "
          f"utterances; EM max_iter {cfg.max_iter}, tol {cfg.tol:g}")
    print(f"compute per 10 ms frame: p50 {np.percentile(c, 50):.2f} ms, "
          f"p99 {np.percentile(c, 99):.2f} ms, max {c.max():.2f} ms (target p99 < 0.5 ms)")
    print(f"algorithmic delay {algorithmic:.1f} ms ({synth.lookahead} frames of window "
          f"look-ahead + {features.lookahead_s(synth.audio, synth.deltas) * 1000:.1f} ms of "
          f"the {synth.audio} front end's ({synth.deltas} deltas))")
    print(f"compute of the push a frame waits for (a live encoder's hop makes 8 frames at "
          f"once): p50 {np.percentile(w, 50):.2f} ms, p99 {np.percentile(w, 99):.2f} ms")
    print(f"end-to-end delay (algorithmic + p99 of that push's compute): "
          f"{algorithmic + np.percentile(w, 99):.1f} ms")
    print(f"real-time factor of the streaming path: {10.0 / np.mean(c):.1f}x (mean; one core)")


if __name__ == "__main__":
    with _record.recorded(Path(__file__).stem):
        main()
