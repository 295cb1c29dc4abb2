"""Test-time vocal-tract length normalisation on a finished run: ACC of the model set's
default method from each held-out take's WAV, with the filter bank unwarped and warped by
the factor the audio models find most likely (avmap synthesize --vtln), per split and FAP;
and the voice guard's verdict per take.

    python benchmarks/new_voices.py --results results [--splits new_speaker test] [--record]

Reads results/models, results/frames and the corpus the run's manifest names.
"""
import argparse
import json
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
from avmap.synthesis import guard, vtln  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    _run.add_flags(ap, ["new_speaker", "test"])
    args = ap.parse_args()
    results = Path(args.results)
    ms, manifest, rows, truth = _run.open_run(args)
    st, method, bank = ms.standardiser, ms.default_method, ms.bank
    preds, notes = [], []
    for r in rows:
        x, rate = features.read_wav(manifest.parent / r.wav)
        x, rate = features.to_rate(x, rate, ms.norm.get("audio_rate"))
        shapes = vtln.phone_shapes(ms, x, rate)
        warp, _ = vtln.choose_warp(ms, x, rate, shapes=shapes)
        for name, w in (("unwarped", 1.0), ("vtln", warp)):
            heard = pipeline.hear_samples(ms, x, rate, w, shapes)
            t = pd.DataFrame(pipeline.synthesize(ms, heard, method).values,
                             columns=st.visual_columns)
            preds.append(t.assign(utterance=r.utterance, frame=np.arange(len(t)), method=name))
            if name == "unwarped":
                score = guard.voice_score(bank, heard.features)
        notes.append((r.utterance, r.speaker, r.split, warp,
                      guard.warning(score, ms.voice) is not None))
    table = scoring.metrics(pd.concat(preds, ignore_index=True), truth, st.visual_columns)
    mean = table[table["fap"] == "mean"].pivot_table(index="method", columns="split",
                                                     values="acc")
    print(f"model set {results / 'models'} (default method {method}); mean ACC over FAPs:")
    print(mean.round(3).to_string())
    per = table[table["fap"].isin(["fap51", "fap52", "fap53", "fap54", "fap59", "fap60"])]
    print("\nACC per FAP:")
    print(per.pivot_table(index=["split", "method"], columns="fap", values="acc")
          .round(3).to_string())
    takes = pd.DataFrame(notes, columns=["utterance", "speaker", "split", "warp", "guard"])
    print("\nwarp chosen and guard verdict (True: unlike every training voice), per speaker:")
    print(takes.groupby(["split", "speaker"]).agg(takes=("warp", "size"),
                                                  warp=("warp", "median"),
                                                  guard=("guard", "mean")).round(2).to_string())
    print(json.dumps({"vtln_gain": {s: float(mean.loc["vtln", s] - mean.loc["unwarped", s])
                                    for s in mean.columns}}))


if __name__ == "__main__":
    with _record.recorded(Path(__file__).stem):
        main()
