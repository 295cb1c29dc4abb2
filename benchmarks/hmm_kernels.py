"""The HMM kernels on equal-length windows (avmap.model.hmm), as training calls them: Viterbi
paths and log-space forward-backward of N windows of W frames and K states, BLAS on one
thread. With ``--against``, the same kernels of another checkout's hmm.py timed in the same
run (e.g. a git worktree of the previous commit), their outputs compared bit for bit.

    python benchmarks/hmm_kernels.py [--windows 5000] [--states 4]
        [--against OTHER_CHECKOUT/src/avmap/model/hmm.py] [--record]
"""
import argparse
import importlib.util
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).parent))
import _record  # noqa: E402

import numpy as np  # noqa: E402

from avmap.model import hmm  # noqa: E402


def load(path: Path):
    """The hmm module of another checkout, by file."""
    spec = importlib.util.spec_from_file_location("hmm_against", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def problem(n: int, k: int, w: int = 13, seed: int = 0):
    """State log-likelihoods (N, W, K) and a left-right topology's log start / transitions."""
    rng = np.random.default_rng(seed)
    logb = rng.normal(scale=30, size=(n, w, k)) - 40
    trans = np.triu(rng.uniform(size=(k, k)))
    with np.errstate(divide="ignore"):
        return logb, np.log(np.eye(k)[0]), np.log(trans / trans.sum(1, keepdims=True))


def timed(module, logb, logstart, logtrans, repeats: int = 5) -> dict:
    """Best-of-``repeats`` seconds of each kernel, and its outputs."""
    module.viterbi(logstart, logtrans, logb[:4])                 # compiled before timing
    module.forward_backward(logstart, logtrans, logb[:4])
    out = {}
    for name, fn in (("viterbi", module.viterbi), ("forward_backward", module.forward_backward)):
        best = np.inf
        for _ in range(repeats):
            t = time.perf_counter()
            result = fn(logstart, logtrans, logb)
            best = min(best, time.perf_counter() - t)
        out[name] = (best, result)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--windows", type=int, default=5000)
    ap.add_argument("--states", type=int, default=4)
    ap.add_argument("--against", type=Path)
    args = ap.parse_args()
    logb, logstart, logtrans = problem(args.windows, args.states)
    here = timed(hmm, logb, logstart, logtrans)
    other = timed(load(args.against), logb, logstart, logtrans) if args.against else None
    print(f"{args.windows} windows of 13 frames, {args.states} states, one thread")
    for name, (seconds, result) in here.items():
        line = f"{name:18s} {1e6 * seconds / args.windows:7.2f} us a window"
        if other:
            s2, r2 = other[name]
            same = all(np.array_equal(a, b) for a, b in zip(result, r2))
            line += (f"   against: {1e6 * s2 / args.windows:7.2f} us ({s2 / seconds:.2f}x this "
                     f"one's time), outputs {'bit-identical' if same else 'DIFFER'}")
        print(line)


if __name__ == "__main__":
    with _record.recorded(Path(__file__).stem):
        main()
