"""Human speech through demo-trained model sets, scored with the corpus statistics that need
only audio and FAPs (avmap.evaluation.corpus_stats), against real lips' ranges: lip aperture
vs log energy (peak r), the 95th percentile of the frame-to-frame change, the lag of the
mouth-width speed behind the energy, the FAP variance above 8 Hz. Also the voice guard's
verdict and the VTLN warp chosen.

    python benchmarks/human_speech.py --models NAME=results/models [NAME=DIR ...]
        --wav a.wav [b.wav ...] [--record]

Public recordings to try (read in place, none committed): PocketSphinx's test data, e.g.
from a clone of github.com/cmusphinx/pocketsphinx, test/data/librivox/*.wav (LibriVox, public
domain), test/data/cards/*.wav, test/data/goforward.raw (16 kHz 16-bit raw: convert first).
"""
import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _record  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from avmap.evaluation import corpus_stats  # noqa: E402
from avmap.frontend import features  # noqa: E402
from avmap.model import modelset  # noqa: E402
from avmap.synthesis import guard, synthesize, vtln  # noqa: E402

#: The statistics that need only the audio and the FAPs.
STATS = ("aperture_energy_r", "step_p95", "width_speed_lag_ms", "hf_pct")


def take_table(ms, path: Path):
    """One recording synthesised by the model set's default method, unwarped: a frame table
    with the predicted FAPs and the recording's own (unnormalised) audio features, its voice
    score, the warp :func:`avmap.synthesis.vtln.choose_warp` would choose, its seconds."""
    x, rate = features.read_wav(path)
    x, rate = features.to_rate(x, rate, ms.norm.get("audio_rate"))
    shapes = vtln.phone_shapes(ms, x, rate)
    z = vtln.standardised_features(ms, x, rate, 1.0, shapes)
    st = ms.standardiser
    out = synthesize.synthesize_method(ms.bank, z, ms.synthesis, ms.default_method, ms.window,
                                       dynamics=ms.dynamics(), hybrid=ms.hybrid())
    t = pd.DataFrame(out * st.visual_std + st.visual_mean, columns=st.visual_columns)
    raw = features.utterance_features(x, rate, ms.deltas)
    t[list(features.FEATURE_COLUMNS)] = raw[:len(t)]
    t = t.assign(utterance=path.stem, split="test", frame=np.arange(len(t)), valid=True)
    warp, _ = vtln.choose_warp(ms, x, rate, shapes=shapes)
    return t, guard.voice_score(ms.bank, z), warp, len(x) / rate


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--models", nargs="+", required=True, metavar="NAME=DIR")
    ap.add_argument("--wav", nargs="+", required=True, type=Path)
    args = ap.parse_args()
    rows = []
    for item in args.models:
        name, _, directory = item.partition("=")
        ms = modelset.open_model_set(directory)
        for wav in args.wav:
            t, score, warp, seconds = take_table(ms, wav)
            stats = corpus_stats.corpus_statistics(t, {}, window=ms.window)
            rows.append({"models": name, "recording": wav.name,
                         "seconds": round(seconds, 1),
                         **{k: stats[k] for k in STATS},
                         "unlike training voices": ("n/a" if ms.voice is None else
                                                    guard.warning(score, ms.voice) is not None),
                         "vtln warp": warp})
    table = pd.DataFrame(rows)
    real = {k: corpus_stats.REAL_SPEECH[k] for k in STATS}
    print("real lips (mean, low, high): " + "; ".join(
        f"{k} {m:g} ({lo if lo is not None else '-'} to {hi if hi is not None else '-'})"
        for k, (m, lo, hi) in real.items()))
    print(table.round(3).to_string(index=False))
    print("\nmean over recordings:")
    print(table.groupby("models")[list(STATS)].mean().round(3).to_string())


if __name__ == "__main__":
    with _record.recorded(Path(__file__).stem):
        main()
