"""The band a user's audio has, on a finished run: ACC of the model set's default method from
each held-out take's WAV as recorded, and from copies of it at lower sample rates (16 kHz,
8 kHz telephone: resampled down, then to the models' rate as `avmap synthesize` reads any WAV),
per split, with each copy's difference to the original.

    python benchmarks/sample_rates.py --results results [--rates 16000 8000]
        [--splits test new_speaker] [--record]

Reads results/models, results/frames and the corpus the run's manifest names.
"""
import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _record  # noqa: E402
import _run  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from avmap.app import pipeline  # noqa: E402
from avmap.evaluation import scoring  # noqa: E402
from avmap.frontend import features  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rates", nargs="+", type=int, default=[16000, 8000])
    _run.add_flags(ap, ["test", "new_speaker"])
    args = ap.parse_args()
    results = Path(args.results)
    ms, manifest, rows, truth = _run.open_run(args)
    st, method = ms.standardiser, ms.default_method
    preds = []
    for r in rows:
        original, rate = features.read_wav(manifest.parent / r.wav)
        copies = {"original": (original, rate)}
        copies.update({f"{k // 1000} kHz": features.to_rate(original, rate, k)
                       for k in args.rates if k < rate})
        for name, (x, at) in copies.items():
            x, at = features.to_rate(x, at, ms.norm.get("audio_rate"))
            t = pd.DataFrame(pipeline.synthesize(ms, pipeline.hear_samples(ms, x, at),
                                                 method).values, columns=st.visual_columns)
            preds.append(t.assign(utterance=r.utterance, frame=np.arange(len(t)), method=name))
    table = scoring.metrics(pd.concat(preds, ignore_index=True), truth, st.visual_columns)
    mean = table[table["fap"] == "mean"].pivot_table(index="method", columns="split",
                                                     values="acc")
    print(f"model set {results / 'models'} (default method {method}, trained at "
          f"{ms.norm.get('audio_rate')} Hz); mean ACC over FAPs, {len(rows)} takes:")
    print(mean.round(3).to_string())
    print("\nminus the original recording's:")
    print((mean - mean.loc["original"]).drop("original").round(3).to_string())


if __name__ == "__main__":
    with _record.recorded(Path(__file__).stem):
        main()
