"""Compile the numba kernels once, into their on-disk cache, before the pipeline needs them.

Every kernel is compiled on first use and cached next to its module (``cache=True``). On a
fresh clone, the pipeline's parallel jobs would each compile the kernels they need at once;
``python -m avmap.app.kernels`` (run by the Makefile's install step) runs the real code paths
that use them (the MFCC filter bank, Fused HMM training and MAP adaptation, every synthesis
method whole and blockwise, streaming, the corpus statistics' DTW) on a second of random data, so that the
pipeline, the CLI and the tests load them compiled. Nothing it computes is kept.
"""
from __future__ import annotations

import time

import numpy as np

from avmap.evaluation import corpus_stats
from avmap.frontend import features, windows
from avmap.model import fhmm
from avmap.model.bank import ModelBank
from avmap.synthesis import hybrid, methods, stream, synthesize


def warm(rate: int = 16000, seconds: float = 1.0, length: int = 13) -> float:
    """Run every kernel once on random data; returns the seconds it took."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(0)
    x = 0.1 * rng.normal(size=int(rate * seconds))
    z = features.mfcc39(x, rate)
    z = (z - z.mean(0)) / z.std(0)
    corpus_stats.dtw_path(z[:, :features.N_CEPS].copy(), z[::2, :features.N_CEPS].copy())
    da, dv = z.shape[1], 2
    audio = windows.stack(z, windows.valid_centres(np.ones(len(z), bool), length), length)
    visual = np.cumsum(rng.normal(size=(len(audio), length, dv)), axis=1) * 0.1
    models = {s: fhmm.FusedHMM(n_iter=2, n_segmental=1, random_state=s).fit(
        audio[s::2], visual[s::2]) for s in range(2)}
    fhmm.map_adapt(models[0], audio, visual, 5.0, adapt_audio=False)
    bank = ModelBank.from_models(models)
    cfg = synthesize.SynthesisConfig(methods="all")
    dyn, hyb = np.ones((2, dv)), hybrid.Hybrid.random(da, dv, length)
    synthesize.synthesize_all(bank, z, cfg, length, dynamics=dyn, hybrid=hyb)
    for m in methods.REGISTRY.values():
        if m.blockwise:
            synthesize.synthesize_method(bank, z, cfg, m.name, length, block=16,
                                         dynamics=dyn, hybrid=hyb)
    norm = {"columns": ["fap51", "fap52"] + list(features.FEATURE_COLUMNS),
            "mean": [0.0] * (dv + da), "std": [1.0] * (dv + da), "deltas": "centred",
            "visual_dynamics": {"delta_var": {"fap51": 1.0, "fap52": 1.0},
                                "delta2_var": {"fap51": 1.0, "fap52": 1.0}}}
    for name in methods.STREAMABLE:
        synth = stream.StreamingSynthesizer(bank, norm, rate, cfg, name, length, hybrid=hyb)
        synth.push(x)
        synth.flush()
    return time.perf_counter() - t0


def main() -> int:
    print(f"avmap: numba kernels compiled and cached in {warm():.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
