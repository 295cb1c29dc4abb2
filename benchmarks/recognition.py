"""The phone-shape front end's cost and accuracy (frontend.phone_features: pocketsphinx):
PocketSphinx's allphone decoding of a corpus's WAVs on one core, as a share of real time,
and, for the takes with a phone alignment, how often the recognised phones' Rhubarb shapes
agree with the aligned phones' shapes frame by frame (and, as chance, with the alignment
moved by 0.5 s).

    python benchmarks/recognition.py --corpus results/corpus [--takes 40] [--record]
"""
import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _onecore  # noqa: E402,F401  (one BLAS thread: the figures are per core)
import _record  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from avmap import corpus  # noqa: E402
from avmap.frontend import features, phones, recognition  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--corpus", default="results/corpus", type=Path)
    ap.add_argument("--takes", type=int, default=40, help="an even stride of this many takes")
    args = ap.parse_args()
    rows = corpus.read_manifest(args.corpus / "manifest.csv")
    rows = [rows[i] for i in np.linspace(0, len(rows) - 1, min(args.takes, len(rows))
                                          ).round().astype(int)]
    recognition.decoder()                                   # model loading, not counted
    out = []
    for r in rows:
        x, rate = features.read_wav(args.corpus / r.wav)
        t0 = time.perf_counter()
        heard = recognition.recognise(x, rate)
        dt = time.perf_counter() - t0
        row = {"take": r.utterance, "speaker": r.speaker, "split": r.split,
               "seconds": len(x) / rate, "decode_s": dt}
        if r.phones:
            times = features.frame_times(features.frame_count(len(x), rate))
            truth = phones.frame_shapes(phones.read_phones(args.corpus / r.phones), times)
            got = phones.frame_shapes(heard, times)
            row["agree"] = float((got == truth).mean())
            row["agree_moved"] = float((got == np.roll(truth, 50)).mean())
        out.append(row)
    t = pd.DataFrame(out)
    print(f"{len(t)} takes, {t.seconds.sum():.1f} s of audio decoded in {t.decode_s.sum():.1f} s "
          f"on one core: {t.decode_s.sum() / t.seconds.sum():.3f} x real time "
          f"(model loading excluded)")
    if "agree" in t:
        by = t.groupby("split")[["seconds", "agree", "agree_moved"]].agg(
            {"seconds": "sum", "agree": "mean", "agree_moved": "mean"}).round(3)
        print("shape agreement with the phone alignments, mean over takes "
              "(agree_moved: the alignment 0.5 s off, chance):")
        print(by.to_string())
        print(f"all: {t.agree.mean():.3f} (moved {t.agree_moved.mean():.3f})")


if __name__ == "__main__":
    with _record.recorded(Path(__file__).stem):
        main()
