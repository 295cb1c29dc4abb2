"""Training of one Fused HMM per subset, shard by shard (a shard = a set of visual classes)."""
from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd
from joblib import delayed

from avmap import parallel, settings
from avmap.frontend import windows
from avmap.model import fhmm, network
from avmap.model.bank import ModelBank

log = logging.getLogger(__name__)


@dataclass
class FhmmConfig:
    """The ``fhmm`` section of config.yaml: FusedHMM hyper-parameters and the shard size."""

    n_audio_states: int = 4
    n_visual_states: int = 3
    n_visual_mix: int = 2
    n_coupling_mix: int = 2
    covariance_type: str = "diag"
    n_iter: int = 20
    tol: float = 1e-2
    var_floor: float = 1e-2
    n_segmental: int = 5
    seed: int = 0
    shard_size: int = 10
    max_windows: int = 5000
    map_tau: float = 0.0

    @classmethod
    def from_dict(cls, d: dict | None) -> "FhmmConfig":
        return settings.from_mapping(cls, d, "fhmm")

    def estimator(self, subset: int) -> fhmm.FusedHMM:
        """An unfitted FusedHMM for ``subset``, seeded by the config seed and the subset id."""
        params = asdict(self)
        del params["shard_size"], params["max_windows"], params["map_tau"]
        return fhmm.FusedHMM(random_state=params.pop("seed") + subset, **params)


def n_shards(n_classes: int, shard_size: int) -> int:
    """Number of training shards for ``n_classes`` visual classes."""
    return -(-n_classes // shard_size)


def class_shards(assignments: pd.DataFrame, n: int, max_windows: int) -> dict[int, int]:
    """Training shard (of ``n``) of every visual class of ``assignments``, balancing the
    shards' cost: a class costs the windows its subsets train on (each capped at
    ``max_windows``; training time follows them, r = 0.97 over the paper-scale subsets).
    Longest-first greedy: each class, costliest first, to the cheapest shard so far (ties:
    lower class id, lower shard). Every train_shard job computes the same map."""
    used = assignments.groupby("subset").agg(visual_class=("visual_class", "first"),
                                             windows=("visual_class", "size"))
    used["windows"] = used["windows"].clip(upper=max_windows)
    cost = used.groupby("visual_class")["windows"].sum()
    load = np.zeros(max(1, n))
    out = {}
    for vc, c in sorted(cost.items(), key=lambda kv: (-kv[1], kv[0])):
        out[int(vc)] = int(np.argmin(load))
        load[out[int(vc)]] += c
    return out


def subset_windows(fs: windows.FrameSet, rows: pd.DataFrame, length: int):
    """Paired windows of the assignment ``rows``: audio (N, length, Da), visual (N, length, Dv)."""
    index = fs.index()
    audio, visual = [], []
    for utt, grp in rows.groupby("utterance", sort=True):
        i = index[utt]
        centres = grp["frame"].to_numpy()
        audio.append(windows.stack(fs.audio[i], centres, length))
        visual.append(windows.stack(fs.visual[i], centres, length))
    return np.concatenate(audio), np.concatenate(visual)


def _sample(rows: pd.DataFrame, cfg: FhmmConfig, seed: int) -> pd.DataFrame:
    """At most ``cfg.max_windows`` of ``rows``: an even, seeded random sample."""
    if len(rows) <= cfg.max_windows:
        return rows
    pick = np.random.default_rng(cfg.seed + seed).choice(len(rows), cfg.max_windows,
                                                         replace=False)
    return rows.iloc[np.sort(pick)]


def train_shard(fs: windows.FrameSet, assignments: pd.DataFrame, shard: int,
                cfg: FhmmConfig, length: int = 13, n: int = 1):
    """Fit the Fused HMMs of every subset in one shard of ``n`` (the visual classes that
    :func:`class_shards` gives it).

    A subset with more than ``cfg.max_windows`` windows (the silence class holds tens of
    thousands) is trained on an even, seeded random sample of that many. With
    ``cfg.map_tau`` > 0 each visual class first gets a pooled model on all its windows, and
    its subsets are that model MAP-adapted to theirs (:func:`avmap.model.fhmm.map_adapt`, relevance
    ``map_tau`` frames) instead of trained alone.
    Returns (models {subset: FusedHMM}, qc DataFrame with one row per subset: windows,
    windows_used, per-frame log-likelihoods of both component HMMs, convergence, seconds,
    status).
    """
    classes = [vc for vc, s in class_shards(assignments, n, cfg.max_windows).items()
               if s == shard]
    mine = assignments[assignments["visual_class"].isin(classes)]
    pooled = {}
    if cfg.map_tau > 0:
        for vc, rows in mine.groupby("visual_class"):
            try:
                pooled[vc] = cfg.estimator(100000 + int(vc)).fit(
                    *subset_windows(fs, _sample(rows, cfg, 100000 + int(vc)), length))
            except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
                log.error("visual class %d: pooled model failed (%s): its subsets are "
                          "trained alone", vc, exc)
    models, qc = {}, []
    for subset, rows in mine.groupby("subset"):
        t0 = time.perf_counter()
        vc = int(rows["visual_class"].iloc[0])
        row = {"subset": int(subset), "visual_class": vc,
               "audio_class": int(rows["audio_class"].iloc[0]),
               "pass": int(rows["pass"].iloc[0]), "windows": len(rows), "shard": shard,
               "map_adapted": vc in pooled}
        rows = _sample(rows, cfg, int(subset))
        row["windows_used"] = len(rows)
        audio, visual = subset_windows(fs, rows, length)
        try:
            model = fhmm.map_adapt(pooled[vc], audio, visual, cfg.map_tau) if vc in pooled \
                else cfg.estimator(int(subset)).fit(audio, visual)
        except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
            log.error("subset %d: training failed: %s", subset, exc)
            row.update(status=f"failed: {exc}")
        else:
            finite = all(np.isfinite(a).all() for a in model.to_arrays().values())
            row.update(audio_loglik=model.audio_loglik_, visual_loglik=model.visual_loglik_,
                       audio_converged=model.audio_converged_,
                       visual_converged=model.visual_converged_,
                       status=("trained" if finite else "failed: non-finite parameters"))
            if finite:
                models[int(subset)] = model
        row["seconds"] = round(time.perf_counter() - t0, 3)
        qc.append(row)
        log.info("shard %d: subset %d (%d windows) %s%s in %.2f s", shard, subset, len(rows),
                 row["status"], " (MAP)" if vc in pooled else "", row["seconds"])
    return models, pd.DataFrame(qc)


def held_out_bank(fs: windows.FrameSet, assignments: pd.DataFrame, cfg: FhmmConfig,
                  length: int = 13, n_shards: int = 1, n_folds: int = 5, jobs: int = 1):
    """Subsets that have not heard one fold of the training takes: of ``n_folds`` folds by
    source take (:func:`avmap.model.network.folds` of
    :meth:`avmap.frontend.windows.FrameSet.source_ids`: a take with its augmented copies), the
    first is held out and every subset's Fused HMM trained as :func:`train_shard` trains it,
    on the other folds' windows alone. The subsets are the whole set's (its visual classes and
    audio sub-classes, not clustered again); a subset with fewer than 2 windows outside the
    fold is missing from the bank.

    Returns (the held-out utterances' indices into ``fs``, their ModelBank); ``jobs``
    processes train the shards.
    """
    held = np.flatnonzero(network.folds(fs.source_ids(), n_folds) == 0)
    rows = assignments[~assignments["utterance"].isin([fs.utterances[i] for i in held])]
    rows = rows[rows.groupby("subset")["subset"].transform("size") >= 2]
    models = {}
    for trained, _ in parallel.ordered((delayed(train_shard)(fs, rows, s, cfg, length, n_shards)
                                        for s in range(n_shards)), jobs):
        models.update(trained)
    return held, ModelBank.from_models(models)


def summarise(shard_qc: list[pd.DataFrame], cluster_qc: pd.DataFrame) -> pd.DataFrame:
    """Training QC of every subset: trained or failed (from the shards), merged or left out
    (from the clustering), so that every subset of the clustering is accounted for."""
    trained = pd.concat([q for q in shard_qc if not q.empty], ignore_index=True) \
        if any(not q.empty for q in shard_qc) else pd.DataFrame(columns=["subset"])
    other = cluster_qc[cluster_qc["status"] != "kept"].copy()
    return pd.concat([trained, other], ignore_index=True).sort_values(
        ["visual_class", "audio_class"], kind="stable").reset_index(drop=True)


def unconverged(training_qc: pd.DataFrame) -> str:
    """"A / V of N": trained subsets whose audio / visual component HMM did not converge."""
    if "audio_converged" not in training_qc:
        return "-"
    t = training_qc[training_qc["status"] == "trained"]
    no = lambda c: int((~t[c].astype(str).str.lower().eq("true")).sum())
    return f"{no('audio_converged')} / {no('visual_converged')} of {len(t)}"
