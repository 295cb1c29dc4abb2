"""How adaptation to a new face pays: ACC and MSE on a new speaker's held-out takes against
the number of that speaker's takes the model set was adapted with
(:mod:`avmap.app.adaptation`).

For every speaker with both ``adaptation`` and ``new_speaker`` takes, and every count n of
adaptation takes (0: the model set as trained), the model set adapted to that speaker's first
n adaptation takes (in utterance order) synthesises the speaker's new_speaker takes with each
method of ``which``: adapted to the face (``adaptation`` "lips": the takes' lips and audio) and
to the voice alone (``adaptation`` "voice": the takes' audio only, no lips). The table has the
columns of :func:`avmap.evaluation.scoring.metrics` plus ``adaptation`` ("none" for n = 0),
``speaker``, ``takes`` (n), ``seconds`` (the valid frames of the n takes), ``tau`` (the
regression prior's weight the cross-validation chose), and on the rows of the mean over FAPs
95 % bootstrap intervals over the speaker's held-out takes (``acc_lo`` ... ``mse_hi``).
"""
from __future__ import annotations

import numpy as np
import pandas as pd
from joblib import delayed

from avmap import parallel
from avmap.app import adaptation
from avmap.evaluation import scoring
from avmap.frontend import features, windows
from avmap.model.bank import ModelBank
from avmap.synthesis import methods, synthesize

#: The curve's columns (those of scoring.metrics, then these).
EXTRA = ["acc_lo", "acc_hi", "mse_lo", "mse_hi", "adaptation", "speaker", "takes",
         "seconds", "tau"]
#: The bootstrap intervals of the mean rows.
BOUNDS = ["acc_lo", "acc_hi", "mse_lo", "mse_hi"]
#: The kinds of adaptation the curve measures: {name: adapt's ``lips``}.
KINDS = {"lips": True, "voice": False}

def predictions(ms, fs: windows.FrameSet, which,
                adapted: adaptation.Adapted | None = None) -> pd.DataFrame:
    """The methods ``which`` of the opened model set ``ms`` on every take of ``fs``: a table
    utterance, frame, method, FAPs (FAPU). With ``adapted`` (:func:`avmap.app.adaptation.adapt`
    of ``ms``), those of the adapted set as :func:`avmap.app.adaptation.save` writes it (its
    subsets and hybrid in place of the trained ones, ``fs`` in its audio transform), without
    the round trip through files."""
    bank, hybrid = ms.bank, ms.hybrid()
    if adapted is not None:
        fs = fs.transformed(adapted.audio_transform)
    if adapted is not None and adapted.models:
        bank = ModelBank.from_models({**ms.models, **adapted.models})
    if adapted is not None and adapted.hybrid is not None:
        hybrid = adapted.hybrid
    parts, dynamics = [], ms.dynamics()
    for i, audio in enumerate(fs.audio):
        out = synthesize.synthesize_all(bank, audio, ms.synthesis, ms.window,
                                        dynamics=dynamics, hybrid=hybrid, which=which)
        parts += [fs.prediction_table(i, m, z) for m, z in out.items()]
    return pd.concat(parts, ignore_index=True)


def adapted_methods(which: str = "core") -> list[str]:
    """The methods of a set that a model set synthesises from any audio, those adaptation
    changes: the FHMM, hybrid and expert ones (the blockwise methods; not the baselines,
    which are no part of a model set)."""
    return methods.names(m for m in methods.selected(which) if m.blockwise)


def by_kind(curve: pd.DataFrame) -> pd.DataFrame:
    """The curve with its rows of the model set as trained (``adaptation`` "none", 0 takes)
    repeated under each kind of adaptation it has, the start of each kind's curve."""
    none = curve[curve["adaptation"] == "none"]
    kinds = [k for k in KINDS if k in set(curve["adaptation"])]
    return pd.concat([curve[curve["adaptation"] != "none"]]
                     + [none.assign(adaptation=k) for k in kinds], ignore_index=True)


def scores(preds: pd.DataFrame, truth: pd.DataFrame, faps) -> pd.DataFrame:
    """:func:`avmap.evaluation.scoring.metrics` of ``preds``, the rows of the mean over FAPs
    with 95 % bootstrap intervals over the takes (acc_lo, acc_hi, mse_lo, mse_hi)."""
    table = scoring.metrics(preds, truth, faps)
    ci = scoring.bootstrap(preds, truth, faps)[["method", "split"] + BOUNDS]
    return table.merge(ci.assign(fap="mean"), on=["method", "split", "fap"], how="left")


def _adapted_scores(ms, takes, held, truth, which, cfg, lips: bool, n: int):
    """:func:`scores` of ``which`` on the takes ``held`` after adapting ``ms`` to ``takes``
    (none for n = 0), and the regression prior's tau (NaN: none)."""
    if not n:
        return scores(predictions(ms, held, which), truth, held.visual_columns), np.nan
    adapted = adaptation.adapt(ms, takes, cfg, lips=lips)
    tau = adapted.report["regression"]["tau"] if lips else np.nan
    return scores(predictions(ms, held, which, adapted), truth, held.visual_columns), tau


def curve(ms, adapt_fs: windows.FrameSet, eval_fs: windows.FrameSet, truth: pd.DataFrame,
          which, cfg: adaptation.AdaptationConfig | None = None, log=None,
          jobs: int = 1) -> pd.DataFrame:
    """The adaptation curve (module docstring) of the opened model set ``ms`` over the
    counts ``cfg.takes``: adaptation takes ``adapt_fs``, evaluated takes ``eval_fs`` (both
    standardised with ``ms``'s normalisation), ``truth`` the frame tables of the evaluated
    takes. Counts above a speaker's number of adaptation takes are left out (and logged);
    no speaker with both kinds of takes gives an empty table (logged). ``jobs`` threads
    adapt and score at once (the same table)."""
    cfg = cfg or adaptation.AdaptationConfig()
    rows = []
    speakers = sorted(set(adapt_fs.speakers) & set(eval_fs.speakers))
    if not speakers:
        if log:
            log("no speaker has both adaptation and new_speaker takes: no adaptation curve")
        return pd.DataFrame(columns=scoring.COLUMNS + EXTRA)
    plan = []
    for speaker in speakers:
        own = sorted((u, i) for i, (u, s) in enumerate(zip(adapt_fs.utterances,
                                                          adapt_fs.speakers)) if s == speaker)
        held = eval_fs.select(i for i, s in enumerate(eval_fs.speakers) if s == speaker)
        for n in cfg.takes:
            if n > len(own):
                if log:
                    log(f"{speaker}: {n} adaptation takes asked, {len(own)} exist: left out")
                continue
            takes = adapt_fs.select(i for _, i in own[:n])
            for kind, lips in (KINDS.items() if n else [("none", True)]):
                plan.append((speaker, kind, n, sum(map(len, takes.valid)) * features.STEP_S,
                             delayed(_adapted_scores)(ms, takes, held, truth, which, cfg,
                                                      lips, n)))
    done = parallel.ordered((task for *_, task in plan), jobs, threads=True)
    for (speaker, kind, n, seconds, _), (table, tau) in zip(plan, done):
        rows.append(table.assign(adaptation=kind, speaker=speaker, takes=n, seconds=seconds,
                                 tau=tau))
        if log:
            mean = table[table["fap"] == "mean"].set_index("method")["acc"]
            log(f"{speaker}: {kind}, {n} takes ({seconds:.1f} s), tau {tau}: "
                + ", ".join(f"{m} {v:.3f}" for m, v in mean.items()))
    return pd.concat(rows, ignore_index=True)
