"""Adaptation of a trained model set to a new speaker: to a face from a few takes of its lips,
or to a voice from its recordings alone.

The lips of each speaker move their own way: the opening follows the phones alike for
everyone, the upper lip and the corners do not (:mod:`avmap.evaluation.corpus_stats`,
cross-speaker statistics). A few takes of a new speaker's lips and voice (the corpus's
``adaptation`` split, or any takes in the corpus layout) adapt the parts of the model set that
map speech onto a face; the audio HMMs stay as trained (``adaptation.audio`` may add the
voice's audio transform, below):

- the window regression's output layer (the hybrid and expert methods' MLP or ridge,
  :class:`avmap.synthesis.hybrid.WindowRegression`) by MAP: a Gaussian prior centred on the
  trained layer whose weight is ``tau`` frames' worth of the hidden activations, a fixed
  relevance (the adaptation takes' share N / (N + tau) grows with their N frames); its
  residual variances move toward the held-out residuals (cross-validation over the
  adaptation takes; one take: its two halves) with the same weight;
- the Fused HMMs' visual and coupling means by relevance MAP
  (:func:`avmap.model.fhmm.map_adapt`, audio untouched), each subset from the adaptation
  windows whose audio selects it (the synthesis's best subset of the window);
- the ARKit calibration (:mod:`avmap.output.arkit`): the new face's rest pose and ranges.

A voice alone (recordings without lips) adapts the audio standardisation instead: a
feature-space MLLR transform (:mod:`avmap.synthesis.fmllr`), which every consumer applies.

Units: the frames are standardised with the model set's normalisation (FrameSet); ``tau`` in
frames (windows of the regression, frames of the subsets' Gaussians).
"""
from __future__ import annotations

import dataclasses
import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from avmap import corpus, settings
from avmap.frontend import features, frames, windows
from avmap.model import fhmm, network
from avmap.output import arkit
from avmap.synthesis import baselines, fmllr, hybrid as hybrid_mod, subsets

#: The model set's manifest key that records an adaptation.
KEY = "adaptation"
#: Audio adaptations: none, or feature-space MLLR.
AUDIO = ("none", "fmllr", "fmllr-diag")
#: The regression prior's default weight (frames' worth of the activations).
TAU = 300.0


@dataclass
class AdaptationConfig:
    """The ``adaptation`` section of config.yaml: settings of :func:`adapt` (``avmap adapt``).

    tau: the regression prior's weight (frames' worth of the activations);
    fhmm_tau: the subsets' relevance (frames; 0 leaves the Fused HMMs as trained);
    max_folds: folds of the held-out residuals and trust (one per take, at most this many);
    takes: the counts of adaptation takes the pipeline's curve measures
    (:mod:`avmap.report.adaptation`); audio: the audio transform (:data:`AUDIO`,
    :mod:`avmap.synthesis.fmllr`) estimated beside an adaptation to lips; voice: the one of an
    adaptation to a voice alone (no lips: ``avmap adapt --wav``); recalibrate: the hybrid's
    trust in the adapted FHMMs from held-out adaptation windows (:func:`held_out_trust`).
    """

    takes: tuple = (0, 1, 3, 10)
    audio: str = "none"
    voice: str = "fmllr-diag"
    recalibrate: bool = True
    tau: float = TAU
    fhmm_tau: float = 5.0
    max_folds: int = 5

    @classmethod
    def from_dict(cls, d: dict | None) -> "AdaptationConfig":
        cfg = settings.from_mapping(cls, d, "adaptation")
        if cfg.tau <= 0 or cfg.fhmm_tau < 0 or cfg.max_folds < 2 \
                or min(cfg.takes, default=0) < 0:
            raise ValueError(f"adaptation: tau {cfg.tau} must be > 0, fhmm_tau "
                             f"{cfg.fhmm_tau} >= 0, max_folds {cfg.max_folds} >= 2 and takes "
                             f"{cfg.takes} >= 0")
        for key in ("audio", "voice"):
            if getattr(cfg, key) not in AUDIO:
                raise ValueError(f"adaptation.{key}: {getattr(cfg, key)!r} is not one of "
                                 f"{AUDIO}")
        cfg.tau = float(cfg.tau)
        cfg.takes = tuple(int(n) for n in cfg.takes)
        return cfg


@dataclass
class Adapted:
    """What :func:`adapt` changed: the hybrid (its regression adapted; None: as trained),
    the adapted subsets {subset id: FusedHMM}, a record of the choices (``report``,
    JSON-ready), the audio transform (A, b) (None: none) and the new face's ARKit calibration
    (:func:`avmap.output.arkit.calibrate` of the takes; None without lips)."""

    hybrid: hybrid_mod.Hybrid | None
    models: dict
    report: dict = field(default_factory=dict)
    audio_transform: tuple | None = None
    arkit: dict | None = None


def corpus_takes(ms, manifest, speaker: str | None = None, takes: int | None = None,
                 frontend: frames.FrontEndConfig | None = None):
    """The adaptation takes of a corpus (manifest rows of split ``adaptation``, of ``speaker``;
    the first ``takes`` in utterance order) through the front end, standardised with the
    model set ``ms``'s normalisation: (FrameSet, QC table of the takes). The front end's
    mocap settings are ``frontend``'s (the corpus's config.yaml section); its audio settings
    (deltas, cmvn, speaker normalisation, sample rate) the model set's. A take that fails is
    in the QC table with its error; none processed is an error naming the manifest."""
    manifest = Path(manifest)
    rows = [r for r in corpus.read_manifest(manifest) if r.split == "adaptation"]
    who = sorted({r.speaker for r in rows})
    if speaker is None and len(who) > 1:
        raise ValueError(f"{manifest}: adaptation takes of {len(who)} speakers ({', '.join(who)}):"
                         " say which with --speaker")
    rows = sorted((r for r in rows if speaker is None or r.speaker == speaker),
                  key=lambda r: r.utterance)[:takes]
    if not rows:
        raise ValueError(f"{manifest}: no adaptation take" + (f" of speaker {speaker!r}"
                                                              if speaker else ""))
    norm = ms.norm
    cfg = dataclasses.replace(frontend or frames.FrontEndConfig(), deltas=norm["deltas"],
                              cmvn=norm.get("cmvn", "none"), augment=0,
                              speaker_norm=norm.get("speaker_norm", "none"),
                              phone_features=norm.get("phone_features", "none"),
                              audio_rate=norm.get("audio_rate"))
    table, qc = frames.process_batch(rows, manifest.parent, cfg)
    if not (qc["status"] == "ok").any():
        raise ValueError(f"{manifest}: none of the {len(rows)} adaptation takes could be "
                         f"processed: " + "; ".join(f"{u}: {e}" for u, e in
                                                      zip(qc["utterance"], qc["error"])))
    if norm.get("speaker_norm", "none") != "none":      # the new voice's own statistics
        norm = {**norm, "speakers": {**norm.get("speakers", {}), **{
            str(s): features.speaker_statistics(g[list(features.FEATURE_COLUMNS)].to_numpy())
            for s, g in table.groupby("speaker")}}}
    return windows.frames_of_tables([table], norm, ("adaptation",)), qc


def voice_takes(ms, wavs) -> windows.FrameSet:
    """Recordings of a new voice (WAV paths) as the takes of a voice-only adaptation: their
    features standardised as ``ms`` reads them (:func:`avmap.synthesis.vtln.standardised_features`),
    no lips (zero FAPs)."""
    from avmap.synthesis import vtln
    st = ms.standardiser
    audio = []
    for wav in wavs:
        x, rate = features.read_wav(wav)
        audio.append(vtln.standardised_features(ms, *features.to_rate(
            x, rate, ms.norm.get("audio_rate"))))
    return windows.FrameSet([Path(w).stem for w in wavs], ["adaptation"] * len(wavs),
                            [np.zeros((len(z), len(st.visual_columns))) for z in audio], audio,
                            [np.ones(len(z), bool) for z in audio], st.visual_columns,
                            st.audio_columns, st.visual_mean, st.visual_std,
                            speakers=["voice"] * len(wavs))


def take_windows(fs: windows.FrameSet, length: int):
    """Every valid window of the takes of ``fs`` (:func:`avmap.synthesis.baselines.training_pairs`):
    audio (N, W, Da), visual (N, W, Dv), the take each comes from (N,) and its centre frame
    within that take (N,)."""
    xa, visual, centres, take = baselines.training_pairs(fs, length)
    if not len(take):
        raise ValueError("no valid window in the adaptation takes")
    starts = np.cumsum([0] + [len(v) for v in fs.visual])[take]
    da, dv = fs.audio[0].shape[1], visual.shape[1]
    return (xa.reshape(len(xa), length, da),
            baselines.visual_windows(visual, centres, length).reshape(len(xa), length, dv),
            take, centres - starts)


def cv_folds(take: np.ndarray, max_folds: int) -> np.ndarray:
    """The fold (N,) of each window: by source take (:func:`avmap.model.network.folds`, ``take``
    (N,) its number); a single take is cut into its two halves."""
    if len(np.unique(take)) > 1:
        return network.folds(take, max_folds)
    return (np.arange(len(take)) >= len(take) // 2).astype(np.int64)


def hidden(regression: hybrid_mod.WindowRegression, x: np.ndarray) -> np.ndarray:
    """The input of the regression's output layer for flattened audio windows ``x`` (N, W Da):
    the MLP's hidden ReLU units (N, H), or the window itself for the ridge (one layer)."""
    h = x.astype(regression.layers[0][0].dtype, copy=False)
    for weights, bias in regression.layers[:-1]:
        h = np.maximum(h @ weights + bias, 0.0)
    return h.astype(np.float64, copy=False)


def map_layer(gram: np.ndarray, cross: np.ndarray, prior: np.ndarray, lam: float) -> np.ndarray:
    """The MAP layer [weights; bias] (H + 1, O) under a Gaussian prior centred on ``prior``
    (H + 1, O) of precision ``lam``: solves (G + lam I) theta = C + lam prior, with the
    statistics G = [h 1]' [h 1] (H + 1, H + 1) and C = [h 1]' y (H + 1, O)."""
    return np.linalg.solve(gram + lam * np.eye(len(gram)), cross + lam * prior)


def adapt_regression(regression: hybrid_mod.WindowRegression, x: np.ndarray, y: np.ndarray,
                     folds: np.ndarray, tau: float) -> tuple:
    """The regression with its output layer MAP-adapted to audio windows ``x`` (N, W Da) and
    visual windows ``y`` (N, W Dv), and a record {tau, cv_mse, trained_mse}. The prior's
    precision is ``tau`` x the mean of diag(G) / N (``tau`` frames' worth of the
    activations), a fixed relevance: the data's share grows with N whatever the takes are
    like; the residual variances become (tau v0 + N v_cv) / (tau + N), v0 the trained ones,
    v_cv the held-out residuals' (per window position and FAP: each of ``folds`` predicted
    by the layer adapted to the others)."""
    h = np.hstack([hidden(regression, x), np.ones((len(x), 1))])
    weights, bias = regression.layers[-1]
    prior = np.vstack([weights, bias[None]]).astype(np.float64)
    gram, cross = h.T @ h, h.T @ y
    lam = tau * np.trace(gram) / len(gram) / len(h)
    held = np.zeros(y.shape)
    for f in np.unique(folds):
        out = folds == f
        held[out] = h[out] @ map_layer(gram - h[out].T @ h[out], cross - h[out].T @ y[out],
                                       prior, lam)
    theta = map_layer(gram, cross, prior, lam)
    v0 = 1.0 / regression.precision.reshape(-1)
    v_cv = ((held - y) ** 2).mean(axis=0)
    var = (tau * v0 + len(y) * v_cv) / (tau + len(y))
    layers = regression.layers[:-1] + [(theta[:-1].astype(weights.dtype),
                                        theta[-1].astype(bias.dtype))]
    adapted = hybrid_mod.WindowRegression(layers, (1.0 / var).reshape(regression.precision.shape),
                                          regression.alpha)
    return adapted, {"tau": float(tau), "cv_mse": float(v_cv.mean()),
                     "trained_mse": float(((h @ prior - y) ** 2).mean())}


def selected_subsets(bank, fs: windows.FrameSet, length: int) -> np.ndarray:
    """The subset index (into ``bank``) each valid window of ``fs`` selects, in the order of
    :func:`take_windows`: the best audio Viterbi score, as synthesis picks (N,)."""
    out = []
    for audio, ok in zip(fs.audio, fs.valid):
        best = subsets.best_subsets(bank, subsets.frame_emissions(bank, audio), length)[0]
        out.append(best[windows.valid_centres(ok, length) - length // 2])
    return np.concatenate(out)


def adapt_fhmms(models: dict, bank, chosen: np.ndarray, audio: np.ndarray,
                visual: np.ndarray, tau: float) -> dict:
    """The subsets whose means the windows (audio (N, W, Da), visual (N, W, Dv)) adapt
    (:func:`avmap.model.fhmm.map_adapt`, audio untouched), each window that of the subset
    ``chosen`` (N,) (indices into ``bank``, :func:`selected_subsets`). {subset id: model}."""
    out = {}
    for s in np.unique(chosen):
        rows = chosen == s
        sid = int(bank.subsets[s])
        out[sid] = fhmm.map_adapt(models[sid], audio[rows], visual[rows], tau,
                                  adapt_audio=False)
    return out


def held_out_trust(ms, fs: windows.FrameSet, chosen: np.ndarray, audio: np.ndarray,
                   visual: np.ndarray, take: np.ndarray, centre: np.ndarray,
                   folds: np.ndarray, tau: float) -> np.ndarray:
    """The hybrid's calibration trust (Dv,) for the new face
    (:func:`avmap.synthesis.hybrid.calibration`, the rule training uses), from held-out
    windows: for each fold, the subsets adapted to the other folds' windows
    (:func:`adapt_fhmms`) soft-invert the fold's takes, and their precisions and errors at the
    fold's windows (take ``take``, centre ``centre``) are pooled."""
    from avmap.model.bank import ModelBank
    prec, err = [], []
    for f in np.unique(folds):
        fit = folds != f
        models = adapt_fhmms(ms.models, ms.bank, chosen[fit], audio[fit], visual[fit], tau)
        bank = ModelBank.from_models({**ms.models, **models})
        for i in np.unique(take[~fit]):
            rows = ~fit & (take == i)
            *_, p, e = hybrid_mod.soft_errors(bank, fs.audio[i], fs.visual[i], centre[rows],
                                              ms.synthesis, ms.window)
            prec.append(p)
            err.append(e)
    return hybrid_mod.calibration(np.concatenate(prec), np.concatenate(err))


def adapt_voice(ms, audio: list, kind: str = "fmllr-diag") -> tuple:
    """The audio transform (A (Da, Da), b (Da,)) of a new voice (:mod:`avmap.synthesis.fmllr`;
    ``kind`` "fmllr": a full A, "fmllr-diag": a diagonal one) from its standardised features
    ``audio`` [(T_i, Da)] under ``ms``'s audio models, and a record {frames, loglik_before,
    loglik_after} (mean log-likelihood per frame)."""
    a, b, before, after = fmllr.estimate(audio, ms.bank, diagonal=kind == "fmllr-diag")
    return (a, b), {"frames": int(sum(map(len, audio))), "loglik_before": before,
                    "loglik_after": after}


def adapt(ms, fs: windows.FrameSet, cfg: AdaptationConfig | None = None,
          lips: bool = True) -> Adapted:
    """Adapt the opened model set ``ms`` (:class:`avmap.app.modelset.ModelSet`) to the
    takes of ``fs`` (standardised with ``ms``'s normalisation). With ``lips`` (the takes'
    FAPs are the new face's): the audio transform ``cfg.audio`` from the takes' audio
    (:func:`adapt_voice`), then its hybrid's regression and, with ``cfg.fhmm_tau`` > 0, the
    subsets their audio selects, on the transformed audio; without (a voice alone, the FAPs
    unused): the audio transform ``cfg.voice`` only. The model set is not changed
    (:func:`save` writes the adapted one)."""
    cfg = cfg or AdaptationConfig()
    kind = cfg.audio if lips else cfg.voice
    report = {"takes": list(fs.utterances), "speakers": sorted(set(fs.speakers)),
              "audio": kind, "lips": bool(lips)}
    transform = None
    if kind != "none":
        transform, report["fmllr"] = adapt_voice(ms, fs.audio, kind)
        report["fmllr"]["kind"] = kind
        fs = fs.transformed(transform)
    if not lips:
        return Adapted(None, {}, report, transform)
    h = ms.hybrid()
    if h is None:
        raise ValueError(f"{ms.directory}: no {hybrid_mod.FILE}: nothing to adapt the "
                         "regression of (rerun the pipeline's hybrid rule)")
    audio, visual, take, centre = take_windows(fs, ms.window)
    folds = cv_folds(fs.source_ids()[take], cfg.max_folds)
    regression, record = adapt_regression(h.regression, audio.reshape(len(audio), -1),
                                          visual.reshape(len(visual), -1), folds, cfg.tau)
    models, trust = {}, h.trust
    if cfg.fhmm_tau > 0:
        chosen = selected_subsets(ms.bank, fs, ms.window)
        models = adapt_fhmms(ms.models, ms.bank, chosen, audio, visual, cfg.fhmm_tau)
        if cfg.recalibrate:
            trust = held_out_trust(ms, fs, chosen, audio, visual, take, centre, folds,
                                   cfg.fhmm_tau)
            report["trust"] = {"trained": h.trust.tolist(), "adapted": trust.tolist()}
    adapted = hybrid_mod.Hybrid(regression, trust, h.delta_precision,
                                h.expert_delta_precision)
    report.update({"windows": int(len(audio)), "folds": int(len(np.unique(folds))),
                   "regression": record, "fhmm_tau": cfg.fhmm_tau,
                   "subsets_adapted": len(models), "subsets": len(ms.models)})
    return Adapted(adapted, models, report, transform, arkit.calibrate(fs))


def composed(norm: dict, transform) -> dict:
    """``norm`` with ``transform`` (A, b) applied after its own audio transform, if any."""
    if transform is None:
        return norm
    a, b = transform
    old = norm.get("audio_transform")
    if old is not None:
        a0, b0 = np.asarray(old["A"]), np.asarray(old["b"])
        a, b = a @ a0, a @ b0 + b
    return {**norm, "audio_transform": {"A": a.tolist(), "b": b.tolist()}}


def save(ms, adapted: Adapted, out) -> Path:
    """Write the adapted model set to the folder ``out`` (a new one): ``ms``'s files, with
    the shards holding adapted subsets, hybrid.npz / .json and manifest.json (its
    ``adaptation`` record) rewritten, and checksums.json made anew."""
    from avmap.app import modelset
    src, out = Path(ms.directory), Path(out)
    if out.resolve() == src.resolve():
        raise ValueError(f"{out}: the adapted model set needs a folder of its own, not the "
                         "trained one's")
    out.mkdir(parents=True, exist_ok=True)
    for name in modelset.model_files(src):
        shutil.copyfile(src / name, out / name)
    for shard in ms.manifest["shards"]:
        ids = shard["subsets"]
        if any(i in adapted.models for i in ids):
            fhmm.save({i: adapted.models.get(i, ms.models[i]) for i in ids}, out / shard["file"])
    if adapted.hybrid is not None:
        adapted.hybrid.save(out)
    if adapted.arkit is not None and (src / arkit.FILE).exists():
        # the synthesised FAPs are the new face's now: its rest pose and ranges map them
        trained = modelset.read_json(src / arkit.FILE)
        arkit.save(out, {"speakers": {**trained["speakers"], **adapted.arkit["speakers"]},
                         "pooled": adapted.arkit["pooled"],
                         "adapted_to": sorted(adapted.arkit["speakers"])})
    manifest = {**ms.manifest, "norm": composed(ms.norm, adapted.audio_transform),
                KEY: adapted.report}
    (out / modelset.MANIFEST).write_text(json.dumps(manifest, indent=1))
    modelset.write_checksums(out)
    return out
