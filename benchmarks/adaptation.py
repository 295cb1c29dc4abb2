"""Adaptation to a new speaker on a finished run: ACC of the model set's methods on each new
speaker's new_speaker takes after adapting it to 0, 1, 3 and 10 of that speaker's adaptation
takes (avmap adapt: to the face from lips and audio, and to the voice from audio alone),
beside the within-speaker test ACC of the model set as trained.

    python benchmarks/adaptation.py --results results [--takes 0 1 3 10] [--tau 300] [--fhmm-tau 5]
        [--audio none] [--voice fmllr-diag] [--methods fhmmi-hybrid-trajectory ...] [--record]

Reads results/models, results/frames and results/metrics.csv (the test split's row).
"""
import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _record  # noqa: E402

import pandas as pd  # noqa: E402

from avmap.app import adaptation, modelset  # noqa: E402
from avmap.frontend import windows  # noqa: E402
from avmap.report import adaptation as curve_mod, document  # noqa: E402

FAPS = ["fap51", "fap52", "fap53", "fap54", "fap59", "fap60"]


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--results", default="results")
    ap.add_argument("--takes", nargs="+", type=int,
                    default=list(adaptation.AdaptationConfig.takes))
    ap.add_argument("--tau", type=float, default=adaptation.AdaptationConfig.tau,
                    help="the regression prior's weight (frames)")
    ap.add_argument("--fhmm-tau", type=float, default=adaptation.AdaptationConfig.fhmm_tau)
    ap.add_argument("--audio", choices=adaptation.AUDIO, default=adaptation.AdaptationConfig.audio,
                    help="the audio transform beside the lips' adaptation")
    ap.add_argument("--voice", choices=adaptation.AUDIO, default=adaptation.AdaptationConfig.voice,
                    help="the audio transform of the voice-only adaptation")
    ap.add_argument("--jobs", type=int, default=2, help="threads (default 2)")
    ap.add_argument("--methods", nargs="+", help="default: the core methods a model set "
                    "synthesises (FHMM, hybrid, expert)")
    args = ap.parse_args()
    results = Path(args.results)
    ms = modelset.open_model_set(results / "models")
    which = args.methods or curve_mod.adapted_methods("core")
    paths = sorted((results / "frames").glob("*.parquet"))
    adapt_fs = windows.load_frames(paths, ms.norm, ("adaptation",))
    eval_fs = windows.load_frames(paths, ms.norm, ("new_speaker",))
    truth = pd.concat([pd.read_parquet(p) for p in paths], ignore_index=True)
    cfg = adaptation.AdaptationConfig(tau=args.tau, fhmm_tau=args.fhmm_tau,
                                      takes=tuple(args.takes), audio=args.audio,
                                      voice=args.voice)
    start = time.perf_counter()
    table = curve_mod.curve(ms, adapt_fs, eval_fs, truth, which, cfg, log=print, jobs=args.jobs)
    print(f"\n{time.perf_counter() - start:.0f} s for the curve; model set {results / 'models'}, "
          f"tau {args.tau}, fhmm_tau {args.fhmm_tau}, audio {args.audio}, voice {args.voice}")
    table = curve_mod.by_kind(table)
    mean = table[table["fap"] == "mean"]
    print("\nmean ACC over FAPs on the new speakers' new_speaker takes (mean over speakers), "
          "per adaptation takes (0: as trained):")
    print(document.adaptation_table(table, pd.read_csv(results / "metrics.csv")).to_string(
        index=False))
    print("\nper speaker:")
    print(mean.pivot_table(index=["adaptation", "speaker", "method"], columns="takes",
                           values="acc").round(3).to_string())
    print("\nmean normalised MSE:")
    print(mean.pivot_table(index=["adaptation", "method"], columns="takes", values="mse")
          .round(3).to_string())
    print("\nACC per FAP (mean over speakers):")
    per = table[table["fap"].isin(FAPS)]
    print(per.pivot_table(index=["adaptation", "method", "takes"], columns="fap", values="acc")
          .round(3).to_string())
    seconds = mean.groupby("takes")["seconds"].mean()
    print("\nvalid seconds per speaker's adaptation takes: "
          + ", ".join(f"{n}: {s:.1f}" for n, s in seconds.items()))


if __name__ == "__main__":
    with _record.recorded(Path(__file__).stem):
        main()
