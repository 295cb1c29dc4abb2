"""Human speech through demo-trained model sets, scored with the corpus statistics that need
only audio and FAPs (avmap.evaluation.corpus_stats), against real lips' ranges: lip aperture
vs log energy (peak r), the 95th percentile of the frame-to-frame change, the lag of the
mouth-width speed behind the energy, the FAP variance above 8 Hz. Also the voice guard's
verdict and the VTLN warp chosen.

    python benchmarks/human_speech.py --models NAME=results/models [NAME=DIR ...]
        --wav a.wav [b.wav ...] [--methods fhmmi-hybrid-trajectory ridge ...] [--record]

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

from avmap.app import modelset  # noqa: E402
from avmap.evaluation import corpus_stats  # noqa: E402
from avmap.frontend import features, windows  # noqa: E402
from avmap.synthesis import guard, hybrid, synthesize, vtln  # noqa: E402

#: The statistics that need only the audio and the FAPs.
STATS = ("aperture_energy_r", "step_p95", "width_speed_lag_ms", "hf_pct")


#: Window regressions a model set stores (models/expert_<name>.npz): their centre frame is
#: the baseline of that name, fitted with the penalty its whole window chose.
EXPERTS = ("ridge", "mlp")


def load_experts(ms, directory: Path, methods: list[str]) -> dict:
    """{name: WindowRegression} of the :data:`EXPERTS` among ``methods``, read once."""
    st = ms.standardiser
    return {m: hybrid.WindowRegression.load(directory / f"expert_{m}.npz", ms.window,
                                            len(st.audio_columns), len(st.visual_columns))
            for m in methods if m in EXPERTS}


def method_frames(ms, experts: dict, z: np.ndarray, method: str) -> np.ndarray:
    """One method's FAPs (T, Dv), FAPU, from standardised audio ``z`` (T, Da): a method of
    the registry, or the centre frame of a stored window regression (``experts``,
    :func:`load_experts`)."""
    st = ms.standardiser
    if method in experts:
        out = experts[method].prior(windows.pad_edges(z, ms.window // 2))[:, ms.window // 2]
    else:
        out = synthesize.synthesize_method(ms.bank, z, ms.synthesis, method, ms.window,
                                           dynamics=ms.dynamics(), hybrid=ms.hybrid())
    return st.faps(out)


def take_tables(ms, experts: dict, path: Path, methods: list[str]):
    """One recording synthesised unwarped by each of ``methods`` (experts: as for
    :func:`method_frames`): {method: frame table with the predicted FAPs and the recording's own
    (unnormalised) audio features}, its voice score, the warp
    :func:`avmap.synthesis.vtln.choose_warp` would choose, its seconds."""
    x, rate = features.read_wav(path)
    x, rate = features.to_rate(x, rate, ms.norm.get("audio_rate"))
    shapes = vtln.phone_shapes(ms, x, rate)
    z = vtln.standardised_features(ms, x, rate, 1.0, shapes)
    raw = features.utterance_features(x, rate, ms.deltas)
    tables = {}
    for method in methods:
        t = pd.DataFrame(method_frames(ms, experts, z, method),
                         columns=ms.standardiser.visual_columns)
        t[list(features.FEATURE_COLUMNS)] = raw[:len(t)]
        tables[method] = t.assign(utterance=path.stem, split="test", frame=np.arange(len(t)),
                                  valid=True)
    warp, _ = vtln.choose_warp(ms, x, rate, shapes=shapes)
    return tables, guard.voice_score(ms.bank, z), warp, len(x) / rate


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--models", nargs="+", required=True, metavar="NAME=DIR")
    ap.add_argument("--wav", nargs="+", required=True, type=Path)
    ap.add_argument("--methods", nargs="+", help="methods of the registry, or ridge / mlp "
                    "(the centre frame of the stored window regression); default: the model "
                    "set's default method")
    args = ap.parse_args()
    rows = []
    for item in args.models:
        name, _, directory = item.partition("=")
        ms = modelset.open_model_set(directory)
        methods = args.methods or [ms.default_method]
        experts = load_experts(ms, Path(directory), methods)
        for wav in args.wav:
            tables, score, warp, seconds = take_tables(ms, experts, wav, methods)
            for method, t in tables.items():
                stats = corpus_stats.corpus_statistics(t, {}, window=ms.window)
                rows.append({"models": name, "method": method, "recording": wav.name,
                             "seconds": round(seconds, 1),
                             **{k: stats[k] for k in STATS},
                             "unlike training voices": ("n/a" if ms.voice is None else
                                                        guard.warning(score, ms.voice)
                                                        is not None),
                             "vtln warp": warp})
    table = pd.DataFrame(rows)
    real = {k: corpus_stats.REAL_SPEECH[k] for k in STATS}
    print("real lips (mean, low, high): " + "; ".join(
        f"{k} {m:g} ({lo if lo is not None else '-'} to {hi if hi is not None else '-'})"
        for k, (m, lo, hi) in real.items()))
    print(table.round(3).to_string(index=False))
    print("\nmean over recordings:")
    print(table.groupby(["models", "method"], sort=False)[list(STATS)].mean().round(3)
          .to_string())


if __name__ == "__main__":
    with _record.recorded(Path(__file__).stem):
        main()
