"""How much of the new speakers' gap is their face, on a finished demo run.

    python benchmarks/face_gap.py --results results [--record]

A model that hears nothing but audio can at best give what the faces it was trained on would
do. The demo generator renders every held-out take again with each training speaker's face
(:func:`avmap.demo.generator.face_swapped_faps`: the same audio, phoneme times and take-level
motion, another face's lip style), so two correlations split each method's ACC on a new
speaker (all against the noise-free truth, per FAP over the takes' frames):

- **voice**: the method's output against the training faces' rendering of the new speaker's
  takes (their mean): how well it hears the new voice, the face set aside;
- **face**: the new speaker's lips against that rendering, no model at all: the ceiling of
  any method that does not see the new speaker's lips.

Beside them the same for the training speakers' validation and test takes (the face
rendering there: the other training faces), and each method's ACC on its own speakers' takes.
Against the noise-free truth the figures do not depend on how the run measured its FAPs
(``frontend.neutral``), so runs with different front ends compare.
"""
import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _record  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from avmap import corpus  # noqa: E402
from avmap.demo import generator  # noqa: E402
from avmap.evaluation import scoring  # noqa: E402

SPLITS = ("validation", "test", "new_speaker")


def truth_table(faps: dict[str, dict[str, np.ndarray]], split_of: dict, columns) -> pd.DataFrame:
    """{utterance: {fap: (T,)}} as a truth table of :func:`scoring.metrics` (``split_of``:
    utterance -> split)."""
    return pd.concat([pd.DataFrame({c: f[c] for c in columns})
                      .assign(utterance=u, frame=np.arange(len(f[columns[0]])),
                              split=split_of[u], valid=True) for u, f in faps.items()],
                     ignore_index=True)


def mean_faps(renders: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """The frame-wise mean of several faces' renderings {fap: (T,)} of one take."""
    return {c: np.mean([r[c] for r in renders], axis=0) for c in renders[0]}


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--results", default="results")
    ap.add_argument("--processes", type=int, default=2)
    args = ap.parse_args()
    results = Path(args.results)
    info = json.loads((results / "corpus" / "corpus.json").read_text())
    cfg = generator.DemoConfig.from_dict(info["settings"])
    trained = [s.name for s in cfg.speaker_list() if s.role == "train"]
    rows = [r for r in corpus.read_manifest(results / "corpus" / "manifest.csv")
            if r.split in SPLITS]
    own = {r.utterance: dict(np.load(results / "corpus" / "truth" / f"{r.utterance}.npz"))
           for r in rows}
    columns = sorted(c for c in next(iter(own.values())) if c.startswith("fap"))
    faces = {name: generator.face_swapped_faps(cfg, [r.utterance for r in rows], name,
                                               args.processes) for name in trained}
    for r in rows:        # the rendering with the take's own face is the take's truth
        if r.speaker in faces:
            assert all(np.array_equal(faces[r.speaker][r.utterance][c], own[r.utterance][c])
                       for c in columns), r.utterance
    others = {r.utterance: mean_faps([faces[n][r.utterance] for n in trained if n != r.speaker])
              for r in rows}
    preds = pd.concat([pd.read_parquet(p) for p in (results / "synthesis").glob("*.parquet")],
                      ignore_index=True)
    preds = preds[preds["utterance"].isin(own)]
    split_of = {r.utterance: r.split for r in rows}
    own_t, others_t = truth_table(own, split_of, columns), truth_table(others, split_of, columns)
    rendered = (others_t.drop(columns=["split", "valid"])
                .assign(method="(training faces, no model)"))
    acc = pd.concat([scoring.metrics(preds, own_t, columns).assign(what="own lips"),
                     scoring.metrics(rendered, own_t, columns).assign(what="own lips"),
                     scoring.metrics(preds, others_t, columns).assign(what="training faces")])
    wide = acc.pivot_table(index=["split", "method"], columns=["what", "fap"], values="acc")
    print(f"demo run {results} (training faces {', '.join(trained)}); ACC per FAP against "
          "the noise-free truth: the take's own lips, and the training faces' rendering of the "
          "take (validation and test takes: the other training faces):")
    with pd.option_context("display.width", 250, "display.max_columns", 40):
        for what in ("own lips", "training faces"):
            print(f"\n{what}:")
            print(wide[what].round(3).to_string())
    mean = acc[acc["fap"] == "mean"].pivot_table(index="method", columns=["what", "split"],
                                                 values="acc")
    print("\nmean over FAPs:")
    print(mean.round(3).to_string())
    ceiling = mean.loc["(training faces, no model)", ("own lips", "new_speaker")]
    print(json.dumps({"face_ceiling_new_speaker": round(float(ceiling), 3),
                      "face_ceiling_fap52": round(float(
                          wide.loc[("new_speaker", "(training faces, no model)"),
                                   ("own lips", "fap52")]), 3)}))


if __name__ == "__main__":
    with _record.recorded(Path(__file__).stem):
        main()
