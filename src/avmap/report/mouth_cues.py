"""How often avmap's Rhubarb cues show the shape the speech calls for.

The true shapes of a take are those of its phone alignment (Rhubarb's rules,
:mod:`avmap.frontend.phones`) through Rhubarb's timing steps
(:func:`avmap.output.rhubarb.cues_from_frames`): the cues Rhubarb itself would write if it
recognised every phone right. Each source's cues go through the same steps and are compared
frame by frame (100 fps) with them:

- ``classifier``: the model set's shape classifier on the take's audio
  (:mod:`avmap.model.mouth_shapes`), the cues ``avmap synthesize --format rhubarb`` and
  ``avmap rhubarb`` write;
- ``faps-synthesised``: the FAP prototype rule (:func:`avmap.output.rhubarb.prototype_shapes`)
  on the default method's synthesised FAPs, what a model set without a classifier writes;
- ``faps-recorded``: the same rule on the recorded FAPs, the rule's own ceiling;
- ``speech-b``: B on every frame the audio's energy calls speech, X elsewhere: the floor any
  source must clear (B is the commonest shape of speech).

``agreement`` is dominated by B and X (on the demo's test takes 42 % and 30 % of the frames);
``balanced`` (the mean over the true shapes of the share of their frames that got them) is the
figure for the rarer shapes.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from avmap.frontend import features, windows
from avmap.frontend.phones import SHAPES
from avmap.output import rhubarb

SOURCES = ("classifier", "faps-synthesised", "faps-recorded", "speech-b")
COLUMNS = ("split", "source", "takes", "frames", "agreement", "balanced", "raw")


def cue_frames(labels: np.ndarray, extended: str = "GHX") -> np.ndarray:
    """Per-frame labels (T,) through Rhubarb's timing steps and back to frames (T,)."""
    n = len(labels)
    return rhubarb.frames_of_cues(rhubarb.cues_from_frames(labels, n * features.STEP_S,
                                                           extended), n)


def evaluate(fs: windows.FrameSet, preds: pd.DataFrame, method: str, classifier, window: int,
             extended: str = "GHX") -> tuple[pd.DataFrame, pd.DataFrame]:
    """(agreement table, confusion table) over the takes of ``fs`` that have mouth shapes.

    preds: synthesised FAPs (utterance, frame, method, fap columns in FAPU) holding
    ``method``; classifier: a :class:`avmap.model.mouth_shapes.ShapeClassifier` or None.
    Agreement rows: split, source, takes, frames, agreement (share of frames whose cue shape
    equals the true cue's), balanced (its mean over the true shapes), raw (agreement before
    the timing steps). Confusion rows: split, source, true shape, cue shape, frames.
    """
    wanted = preds[preds["method"] == method]
    by_take = {u: t.sort_values("frame") for u, t in wanted.groupby("utterance")}
    rows, pairs = [], []
    for i, utt in enumerate(fs.utterances):
        shapes = fs.mouth_shapes[i]
        if shapes is None:
            continue
        truth = cue_frames(shapes, extended)
        recorded = fs.visual[i] * fs.visual_std + fs.visual_mean
        speech = features.speech_frames(fs.audio[i][:, 0])
        raw = {"faps-recorded": rhubarb.prototype_shapes(dict(zip(fs.visual_columns,
                                                                  recorded.T)), speech),
               "speech-b": np.where(speech, "B", "X")}
        if classifier is not None:
            raw["classifier"] = rhubarb.classified_shapes(classifier, fs.audio[i], window)
        if utt in by_take:
            synth = by_take[utt]
            raw["faps-synthesised"] = rhubarb.prototype_shapes(
                {c: synth[c].to_numpy() for c in fs.visual_columns if c in synth}, speech)
        for source, labels in raw.items():
            got = cue_frames(labels, extended)
            rows.append({"split": fs.splits[i], "source": source, "utterance": utt,
                         "frames": len(truth), "same": int((got == truth).sum()),
                         "same_raw": int((labels == shapes).sum())})
            pairs.append(pd.DataFrame({"split": fs.splits[i], "source": source,
                                       "truth": truth, "cue": got}))
    if not rows:
        return pd.DataFrame(columns=COLUMNS), pd.DataFrame(columns=["split", "source", "truth",
                                                                   "cue", "frames"])
    per = pd.DataFrame(rows)
    table = (per.groupby(["split", "source"], sort=False)
             .agg(takes=("utterance", "size"), frames=("frames", "sum"),
                  same=("same", "sum"), same_raw=("same_raw", "sum")).reset_index())
    table["agreement"] = (table["same"] / table["frames"]).round(4)
    table["raw"] = (table["same_raw"] / table["frames"]).round(4)
    confusion = (pd.concat(pairs).groupby(["split", "source", "truth", "cue"]).size()
                 .rename("frames").reset_index())
    hit = confusion.assign(hit=np.where(confusion["truth"] == confusion["cue"],
                                        confusion["frames"], 0))
    per_shape = hit.groupby(["split", "source", "truth"])[["hit", "frames"]].sum()
    balanced = (per_shape["hit"] / per_shape["frames"]).groupby(["split", "source"]).mean()
    table["balanced"] = [round(float(balanced[(r.split, r.source)]), 4)
                         for r in table.itertuples()]
    table["order"] = table["source"].map(SOURCES.index)
    table = table.sort_values(["order"], kind="stable").sort_values(
        "split", key=lambda c: c.map({s: k for k, s in enumerate(dict.fromkeys(fs.splits))}),
        kind="stable")
    return table[list(COLUMNS)].reset_index(drop=True), confusion


def confusion_matrix(confusion: pd.DataFrame, split: str, source: str) -> pd.DataFrame:
    """The confusion of one split and source as a matrix: rows the true shapes, columns the
    cue shapes, each row's frames as percentages of that row (the shapes that occur)."""
    sub = confusion[(confusion["split"] == split) & (confusion["source"] == source)]
    m = sub.pivot_table(index="truth", columns="cue", values="frames", aggfunc="sum",
                        fill_value=0)
    order = [s for s in SHAPES if s in set(m.index) | set(m.columns)]
    m = m.reindex(index=[s for s in order if s in m.index], columns=order, fill_value=0)
    return (100 * m.div(m.sum(axis=1), axis=0)).round(1)
