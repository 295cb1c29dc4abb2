"""The ``avmap`` command line."""
from __future__ import annotations

import argparse
import logging
import sys
import time

from avmap import corpus

#: The paper's corpus size: 129 sentences x 5 repetitions + 9 test sentences (about 3000 s).
PAPER_SCALE = {"sentences": 129, "repetitions": 5, "test_sentences": 9}


def _demo_corpus(args) -> int:
    settings = dict(PAPER_SCALE) if args.paper_scale else {}
    for key in ("seed", "sentences", "repetitions", "test_sentences", "mocap_rate",
                "audio_rate", "marker_set"):
        value = getattr(args, key)
        if value is not None:
            settings[key] = value
    cfg = corpus.CorpusConfig.from_dict(settings)
    t0 = time.perf_counter()
    manifest = corpus.generate(args.out_dir, cfg)
    n = len(corpus.read_manifest(manifest))
    print(f"{n} utterances written to {manifest} in {time.perf_counter() - t0:.1f} s")
    return 0


def _stream(args) -> int:
    import json
    from pathlib import Path

    import numpy as np

    from avmap import features, inversion, stream

    results = Path(args.results)
    bank = inversion.load_bank(results / "models")
    norm = json.loads((results / "features" / "norm.json").read_text())
    x, rate = features.read_wav(args.wav)
    synth = stream.StreamingSynthesizer(bank, norm, rate, inversion.SynthesisConfig(),
                                        args.method)
    chunk = max(1, int(round(args.chunk_ms / 1000 * rate)))
    rows, compute = [], []
    for i in range(0, len(x), chunk):
        t0 = time.perf_counter()
        rows += synth.push(x[i:i + chunk])
        compute.append(time.perf_counter() - t0)
    rows += synth.flush()
    with open(args.out, "w") as h:
        h.write("frame,time," + ",".join(synth.faps) + "\n")
        times = features.frame_times(len(rows))
        for (t, v), s in zip(rows, times):
            h.write(f"{t},{s:.4f}," + ",".join(f"{a:.3f}" for a in v) + "\n")
    c = np.array(compute) * 1000
    print(f"{len(rows)} frames to {args.out}; algorithmic delay {synth.delay_ms:.1f} ms; "
          f"compute per "
          f"{args.chunk_ms:g} ms chunk p50 {np.percentile(c, 50):.2f} ms, "
          f"p99 {np.percentile(c, 99):.2f} ms")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="avmap", description=__doc__)
    parser.add_argument("-v", "--verbose", action="store_true", help="log more")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("demo-corpus", help="generate the demo talking-face corpus (C3D + WAV)")
    p.add_argument("out_dir")
    p.add_argument("--seed", type=int)
    p.add_argument("--sentences", type=int, help="training sentences S (x repetitions)")
    p.add_argument("--repetitions", type=int, help="repetitions per sentence (last = validation)")
    p.add_argument("--test-sentences", type=int, help="other sentences M for the test split")
    p.add_argument("--mocap-rate", type=float, help="marker sampling rate in Hz (default 75)")
    p.add_argument("--audio-rate", type=int, help="WAV sample rate in Hz (default 44100)")
    p.add_argument("--marker-set", choices=["full", "reduced"],
                   help="full: 50 FDP markers with head markers; reduced: 8.1-8.4 only")
    p.add_argument("--paper-scale", action="store_true",
                   help="the paper's size: 129 sentences x 5 + 9 test sentences")
    p.set_defaults(func=_demo_corpus)
    p = sub.add_parser("stream", help="synthesise FAPs from a WAV incrementally, as a live "
                                      "input would arrive, and report the per-chunk compute")
    p.add_argument("--results", default="results",
                   help="a pipeline's results folder (models/ and features/norm.json)")
    p.add_argument("--wav", required=True)
    p.add_argument("--out", required=True, help="CSV of frame, time (s) and FAPs (FAPU)")
    p.add_argument("--method", default="fhmmi-causal",
                   choices=["fhmmi-middle", "fhmmi-causal", "fhmmi-overlap-add"])
    p.add_argument("--chunk-ms", type=float, default=10.0, help="audio per push (ms)")
    p.set_defaults(func=_stream)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except (ValueError, OSError) as exc:
        print(f"avmap: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
