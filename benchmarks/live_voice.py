"""Adaptation to a voice while streaming: each new speaker's takes streamed one after another
in one stream (as a live session hears a voice), with and without ``--adapt-voice``
(avmap.synthesis.fmllr.RunningVoice), ACC of the streamed FAPs against the takes' lips; first
after the speaker's adaptation takes' audio (about 45 s heard before), then cold. With
``--split test``: the training speakers' test takes, cold (what adaptation does to a voice
the models know).

    python benchmarks/live_voice.py --results results [--split test] [--record]

Reads results/models, results/frames and the demo corpus the run generated.
"""
import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _record  # noqa: E402
import _run  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from avmap import corpus  # noqa: E402
from avmap.app import modelset  # noqa: E402
from avmap.evaluation import scoring  # noqa: E402
from avmap.frontend import features  # noqa: E402
from avmap.synthesis import stream  # noqa: E402


def streamed(ms, takes, manifest, adapt: bool) -> dict:
    """{utterance: FAP frames (T, Dv)} of ``takes`` streamed in one stream, in order; each
    take's samples padded to whole 10 ms hops so that its frames start on its own."""
    synth = stream.StreamingSynthesizer(ms.bank, ms.norm, int(ms.norm["audio_rate"]),
                                        ms.synthesis, ms.stream_method, ms.window, ms.hybrid(),
                                        adapt_voice=adapt)
    hop = synth.hop_samples
    counts, frames = {}, []
    for r in takes:
        x, rate = features.read_wav(manifest.parent / r.wav)
        x, _ = features.to_rate(x, rate, ms.norm["audio_rate"])
        x = np.r_[x, np.zeros(-len(x) % hop)]
        frames += [v for _, v in synth.push(x)]
        counts[r.utterance] = len(x) // hop
    frames += [v for _, v in synth.flush()]
    values, out, at = np.array(frames), {}, 0
    for u, n in counts.items():          # frames come in order, a take's after the last's
        out[u] = values[at:at + n]
        at += n
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--results", default="results")
    ap.add_argument("--split", choices=("new_speaker", "test"), default="new_speaker")
    args = ap.parse_args()
    results = Path(args.results)
    ms = modelset.open_model_set(results / "models")
    manifest = results / "corpus" / "manifest.csv"
    rows = corpus.read_manifest(manifest)
    truth = _run.tables(results)
    faps = ms.standardiser.visual_columns
    parts = []
    for speaker in sorted({r.speaker for r in rows if r.split == args.split}):
        held = sorted((r for r in rows if r.split == args.split and r.speaker == speaker),
                      key=lambda r: r.utterance)
        before = sorted((r for r in rows if r.split == "adaptation" and r.speaker == speaker),
                        key=lambda r: r.utterance)
        for heard, lead in ((("after its adaptation takes", before),) if before else ()) + (
                ("cold", []),):
            for adapt in (False, True):
                got = streamed(ms, lead + held, manifest, adapt)
                for r in held:
                    v = got[r.utterance]
                    t = pd.DataFrame(v, columns=faps).assign(
                        utterance=r.utterance, frame=np.arange(len(v)),
                        method=f"{speaker} {heard} {'adapted' if adapt else 'as trained'}")
                    parts.append(t)
    table = scoring.metrics(pd.concat(parts, ignore_index=True), truth, faps)
    mean = table[table["fap"] == "mean"].set_index("method")["acc"]
    print(f"model set {results / 'models'}, streaming method {ms.stream_method}; mean ACC over "
          f"FAPs on each speaker's {args.split} takes, streamed one after another:")
    print(mean.round(3).to_string())


if __name__ == "__main__":
    with _record.recorded(Path(__file__).stem):
        main()
