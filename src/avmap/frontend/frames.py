"""One utterance: C3D + WAV -> aligned 100 fps frame table (FAPs + 39-dim audio) + QC row."""
from __future__ import annotations

import logging
import traceback
import warnings
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.interpolate import CubicSpline
from scipy.signal import butter, sosfiltfilt

from avmap import corpus, settings
from avmap.frontend import encoders, fap, features, mocap, phones, recognition, voice, whisper

log = logging.getLogger(__name__)

HEAD_FDPS = ("11.1", "11.2", "11.3", "11.4", "11.5")
OPTIONAL_FDPS = ("8.5", "8.6", "8.7", "8.8", "2.2", "9.15")
REQUIRED_FDPS = ("8.1", "8.2", "8.3", "8.4")


@dataclass
class FrontEndConfig:
    """Front-end settings (the ``frontend`` section of config.yaml)."""

    labels: dict = field(default_factory=dict)
    required: tuple = REQUIRED_FDPS
    head_markers: tuple = HEAD_FDPS
    up_axis: str = "z"
    neutral_s: float = 0.25
    neutral: str = "start"
    max_gap_s: float = 0.2
    spike_threshold_mm: float = 5.0
    lowpass_hz: float = 15.0
    mns_mm: float | None = None
    av_offset_s: float = 0.0
    max_length_mismatch_s: float = 0.1
    deltas: str = "centred"
    audio: str = "mfcc"
    encoder_dir: str | None = None
    encoder_dims: int = whisper.DIMS
    audio_rate: int | None = 16000
    cmvn: str = "none"
    speaker_norm: str = "none"
    phone_features: str = "none"
    augment: int = 0         # the shipped config.yaml uses 2
    augment_seed: int = 0

    @classmethod
    def from_dict(cls, d: dict | None) -> "FrontEndConfig":
        cfg = settings.from_mapping(cls, d, "frontend")
        cfg.labels = dict(cfg.labels or {})
        features.feature_lookahead(cfg.deltas)          # a clear error for an unknown value
        if cfg.cmvn not in features.CMVN:
            raise ValueError(f"frontend.cmvn: {cfg.cmvn!r} is not one of {features.CMVN}")
        if cfg.speaker_norm not in features.SPEAKER_NORM:
            raise ValueError(f"frontend.speaker_norm: {cfg.speaker_norm!r} is not one of "
                             f"{features.SPEAKER_NORM}")
        features.audio_columns(cfg.phone_features, cfg.audio)   # a clear error for unknowns
        if not encoders.get(cfg.audio).mfcc and cfg.speaker_norm != "none":
            raise ValueError(f"frontend.speaker_norm: {cfg.speaker_norm!r} normalises MFCCs; "
                             f"the {cfg.audio} front end (frontend.audio) takes none")
        if cfg.neutral not in NEUTRAL_RULES:
            raise ValueError(f"frontend.neutral: {cfg.neutral!r} is not one of {NEUTRAL_RULES}")
        return cfg


#: Where the neutral face is measured: "start" (the first ``neutral_s`` of every take),
#: "silence" (the first ``neutral_s`` of the earliest stretch the audio says is silent, away
#: from speech by NEUTRAL_GUARD_S, falling back to the start when a take has none) or
#: "speaker" (one neutral for all takes of a speaker, :func:`speaker_neutrals`: the markers
#: stay where they were glued for a whole session, the lips at the start of a take do not).
NEUTRAL_RULES = ("start", "silence", "speaker")
#: Lips move before the sound starts and after it stops (real read speech: lip onsets lead
#: the audio by ~0.1 s): a silent stretch this close (s) to speech is not at rest.
NEUTRAL_GUARD_S = 0.2
#: The shortest silent stretch (s) the "silence" rule uses.
NEUTRAL_MIN_S = 0.1


def neutral_frames(speech_times: np.ndarray, n_frames: int, rate: float,
                   cfg: FrontEndConfig) -> tuple[np.ndarray, str]:
    """Motion-capture frames (indices) that show the neutral face, and where they came from.

    speech_times: times (s, mocap clock) of the audio frames that hold speech
    (:func:`avmap.frontend.features.speech_frames`); n_frames, rate: the take's mocap frames and Hz.
    Returns (indices, source), source "start", "silence" or "start (no silent stretch)".
    """
    n_ref = max(1, min(n_frames, int(round(cfg.neutral_s * rate))))
    start = np.arange(n_ref)
    if cfg.neutral in ("start", "speaker"):     # speaker: the head's reference pose
        return start, "start"
    t = np.arange(n_frames) / rate
    speech = np.sort(np.asarray(speech_times, np.float64))
    if len(speech):
        i = np.clip(np.searchsorted(speech, t), 1, len(speech)) - 1
        j = np.clip(i + 1, 0, len(speech) - 1)
        nearest = np.minimum(np.abs(t - speech[i]), np.abs(t - speech[j]))
    else:
        nearest = np.full(n_frames, np.inf)
    need = max(1, int(round(min(cfg.neutral_s, NEUTRAL_MIN_S) * rate)))
    for a, n in mocap.runs(nearest > NEUTRAL_GUARD_S):
        if n >= need:
            return np.arange(a, a + min(n, n_ref)), "silence"
    return start, "start (no silent stretch)"


def corpus_rate(rows, root) -> int | None:
    """The corpus's audio rate (Hz): the most common sample rate of the training takes' WAV
    headers (ties: the higher rate), None when no training WAV is readable.

    rows: manifest rows (:class:`avmap.corpus.Utterance`), paths relative to ``root``. Takes at
    another rate are resampled to it by the front end (MFCCs depend on the rate: the mel
    bands reach half of it), so one model set sees one rate.
    """
    rates = [features.wav_rate(Path(root) / r.wav) for r in rows if r.split == "train"]
    counts = pd.Series([r for r in rates if r is not None], dtype="int64").value_counts()
    if counts.empty:
        return None
    return int(max(counts.index, key=lambda r: (counts[r], r)))


def resample_track(values: np.ndarray, ok: np.ndarray, rate: float, times: np.ndarray,
                   lowpass_hz: float):
    """Resample one track from ``rate`` Hz to arbitrary ``times`` (s).

    values, ok: (F,) samples at t = f / rate and their validity. Each valid run is low-passed
    at ``lowpass_hz`` (zero-phase 4th-order Butterworth; also the anti-alias filter when the
    target rate is lower) and interpolated by a cubic spline. Returns (out (len(times),),
    out_ok) with out_ok False at times outside a valid run.
    """
    out = np.full(len(times), np.nan)
    out_ok = np.zeros(len(times), bool)
    nyq = 0.5 * rate
    sos = butter(4, lowpass_hz / nyq, output="sos") if lowpass_hz < 0.95 * nyq else None
    for s, n in mocap.runs(ok):
        if n < 4:
            continue
        seg = values[s:s + n]
        if sos is not None and n > 27:  # sosfiltfilt's default padding needs 3 * (2 * 4 + 1)
            seg = sosfiltfilt(sos, seg)
        t0, t1 = s / rate, (s + n - 1) / rate
        inside = (times >= t0) & (times <= t1)
        out[inside] = CubicSpline(np.arange(s, s + n) / rate, seg)(times[inside])
        out_ok |= inside
    return out, out_ok


def _repaired_tracks(m: mocap.Mocap, cfg: FrontEndConfig, qc: dict, ref: np.ndarray):
    """FDP names, tracks (F, M, 3) mm with spikes repaired, gaps filled and head motion
    removed (the head held in its pose over the mocap frames ``ref``), and validity (F, M);
    counts of the repairs in ``qc``."""
    wanted = dict.fromkeys(list(cfg.required) + list(OPTIONAL_FDPS) + list(cfg.head_markers)
                           + list(cfg.labels))
    cols = mocap.map_labels(m, {f: cfg.labels.get(f, f) for f in wanted}, cfg.required)
    found = {fdp: cols[fdp] for fdp in wanted if fdp in cols}
    names = list(found)
    pts = m.points[:, [found[n] for n in names]]
    ok = m.valid[:, [found[n] for n in names]]
    keep = []
    for i, n in enumerate(names):
        if ok[:, i].any():
            keep.append(i)
        elif n in cfg.required:
            raise mocap.MocapError(f"{m.path}: required marker {n} "
                                   f"(label {m.labels[found[n]]!r}) is missing in every frame")
        else:
            log.warning("%s: marker %s missing in every frame; left out", m.path, n)
            qc["markers_dropped"] += 1
    names, pts, ok = [names[i] for i in keep], pts[:, keep], ok[:, keep]

    spikes = mocap.detect_spikes(pts, ok, m.rate, cfg.spike_threshold_mm)
    qc["spikes_repaired"] = sum(len(mocap.runs(spikes[:, i])) for i in range(len(names)))
    ok = ok & ~spikes
    qc["missing_samples"] = int((~ok).sum())
    pts, ok, gap_stats = mocap.fill_gaps(pts, ok, int(round(cfg.max_gap_s * m.rate)))
    qc.update(gap_stats)

    head = [names.index(h) for h in cfg.head_markers if h in names]
    if len(head) >= 3:
        try:
            pts, ok, rms = mocap.compensate_head(pts, ok, head, ref)
        except ValueError as exc:
            raise mocap.MocapError(f"{m.path}: {exc}") from None
        qc["head_fit_rms_mm"] = float(np.nanmean(rms))
        qc["head_fit_max_mm"] = float(np.nanmax(rms))
    else:
        log.info("%s: %d head markers, head-motion compensation skipped", m.path, len(head))
        qc["head_compensation"] = "skipped"
    return names, pts, ok


def _fdp_tracks(m: mocap.Mocap, cfg: FrontEndConfig, qc: dict, ref: np.ndarray,
                speaker_neutral: dict | None = None):
    """Repaired, head-compensated FDP tracks in the MPEG-4 frame, and their neutral: measured
    over the mocap frames ``ref`` (indices, :func:`neutral_frames`), or the speaker's
    (``speaker_neutral``: FDP -> (3,) mm, :func:`speaker_neutrals`) fitted onto it by the
    head markers."""
    names, pts, ok = _repaired_tracks(m, cfg, qc, ref)
    neutral = mocap.neutral_positions(pts, ok, ref)
    if speaker_neutral is not None:
        placed = moved_onto(speaker_neutral, {n: neutral[i] for i, n in enumerate(names)},
                            cfg.head_markers)
        neutral = np.array([placed.get(n, np.full(3, np.nan)) for n in names], float)
    for req in cfg.required:
        if not np.isfinite(neutral[names.index(req)]).all():
            raise mocap.MocapError(f"{m.path}: marker {req} has no valid sample in the neutral "
                                   f"frames {ref[0] / m.rate:.2f}-{(ref[-1] + 1) / m.rate:.2f} s"
                                   f" ({qc['neutral_source']})")
    rot = mocap.face_frame({n: neutral[i] for i, n in enumerate(names)}, cfg.up_axis)
    face = pts @ rot.T
    face_neutral = neutral @ rot.T
    origin = np.nanmin(face_neutral, axis=0) - 10.0  # positive XYZ, as the MPEG-4 neutral face
    face -= origin
    face_neutral -= origin
    return names, face, ok, face_neutral


def process_utterance(utt: str, split: str, c3d_path, wav_path, cfg: FrontEndConfig,
                      offset_s: float = 0.0, speaker: str = corpus.DEFAULT_SPEAKER,
                      phones_path=None, speaker_neutral: dict | None = None,
                      basis: dict | None = None):
    """Frame table and QC row of one utterance.

    speaker_neutral: with ``neutral: speaker``, the speaker's neutral face (FDP -> (3,) mm,
    :func:`speaker_neutrals`), which every FAP and FAPU of the take is measured from.
    basis: with an encoder front end (``frontend.audio``), the basis of its states
    (:func:`encoder_basis`).

    Returns (table, qc). The table has columns utterance, split, speaker, frame, time (s), valid,
    the FAP columns the markers allow (FAPU), the audio columns
    (:func:`avmap.frontend.features.audio_columns`), and with a phone alignment
    (``phones_path``, :mod:`avmap.frontend.phones`) mouth_shape: each frame's Rhubarb shape
    (qc["phones"]: the phones read); empty when the utterance failed, in which case
    qc["status"] is "failed" and qc["error"] says why.
    """
    qc = {"utterance": utt, "split": split, "speaker": speaker, "status": "ok", "error": "", "deltas": cfg.deltas,
          "audio": cfg.audio,
          "cmvn": cfg.cmvn, "speaker_norm": cfg.speaker_norm,
          "phone_features": cfg.phone_features, "augmented": 0,
          "mocap_rate": np.nan,
          "mocap_frames": 0, "c3d_frames_missing": 0, "frames": 0, "frames_invalid": 0,
          "markers_dropped": 0, "nan_samples": 0, "spikes_repaired": 0, "missing_samples": 0,
          "gaps_filled": 0,
          "longest_gap_frames": 0, "long_gaps": 0, "frames_left_missing": 0,
          "head_compensation": "rigid", "head_fit_rms_mm": np.nan, "head_fit_max_mm": np.nan,
          "length_mismatch_s": np.nan, "mns_source": "", "faps": "",
          "neutral_source": "", "neutral_from_s": np.nan, "neutral_to_s": np.nan,
          "neutral_speech_s": np.nan, "neutral_motion": np.nan, "neutral_flag": "",
          "wav_rate": np.nan, "audio_rate": np.nan, "wav_notes": "", "phones": 0}
    try:
        if cfg.neutral == "speaker" and speaker_neutral is None:
            raise ValueError(f"{c3d_path}: no neutral face of speaker {speaker!r} (none of its "
                             "takes could be read)")
        table = _process(utt, split, Path(c3d_path), Path(wav_path), cfg, offset_s, qc,
                         speaker_neutral, basis)
        if phones_path:
            alignment = phones.read_phones(phones_path)
            qc["phones"] = sum(p != "sil" for _, _, p in alignment)
            table["mouth_shape"] = phones.frame_shapes(alignment, table["time"].to_numpy())
    except (mocap.MocapError, features.AudioError, ValueError) as exc:
        log.error("%s failed: %s", utt, exc)
        log.debug("%s", traceback.format_exc())
        qc["status"], qc["error"] = "failed", str(exc)
        table = pd.DataFrame({"utterance": pd.Series(dtype=str)})
    return table, qc


def _process(utt, split, c3d_path, wav_path, cfg, offset_s, qc, speaker_neutral=None,
             basis=None):
    m = mocap.read_c3d(c3d_path)
    qc.update(mocap_rate=m.rate, mocap_frames=m.points.shape[0], nan_samples=m.nan_samples,
              c3d_frames_missing=m.frames_missing)
    notes: list[str] = []
    signal, qc["wav_rate"] = features.read_wav(wav_path, notes=notes)
    signal, rate = features.to_rate(signal, qc["wav_rate"], cfg.audio_rate)
    if rate != qc["wav_rate"]:
        notes.append(f"resampled from {qc['wav_rate']} Hz to the corpus rate {rate} Hz")
        log.warning("%s: %s", wav_path, notes[-1])
    qc["audio_rate"], qc["wav_notes"] = rate, "; ".join(notes)
    feats = features.utterance_features(signal, rate, cfg.deltas, cfg.cmvn,
                                        phone_features=cfg.phone_features, audio=cfg.audio,
                                        basis=basis, encoder_dir=cfg.encoder_dir)
    offset = cfg.av_offset_s + offset_s
    audio_dur = len(signal) / rate
    mocap_dur = m.points.shape[0] / m.rate
    mismatch = audio_dur + offset - mocap_dur
    qc["length_mismatch_s"] = round(float(mismatch), 4)
    if abs(mismatch) > cfg.max_length_mismatch_s:
        raise ValueError(f"{wav_path} lasts {audio_dur:.3f} s but {c3d_path} lasts "
                         f"{mocap_dur:.3f} s (offset {offset:+.3f} s): mismatch {mismatch:+.3f} s "
                         f"exceeds max_length_mismatch_s = {cfg.max_length_mismatch_s}"
                         + (f"; the C3D file is truncated: its header announces "
                            f"{m.frames_announced} frames, it holds {m.points.shape[0]}"
                            if m.frames_missing else ""))
    speech = features.frame_times(len(feats))[features.speech_frames(feats[:, 0])] + offset
    ref, qc["neutral_source"] = neutral_frames(speech, m.points.shape[0], m.rate, cfg)
    qc["neutral_from_s"] = round(ref[0] / m.rate, 3)
    qc["neutral_to_s"] = round((ref[-1] + 1) / m.rate, 3)
    names, face, ok, neutral = _fdp_tracks(m, cfg, qc, ref, speaker_neutral)
    if speaker_neutral is not None:
        qc["neutral_source"] = "speaker"
    neutral_d = {n: neutral[i] for i, n in enumerate(names)}
    units = fap.fapu(neutral_d, cfg.mns_mm)
    qc["mns_source"] = units["mns_source"]
    faps = fap.faps_from_positions({n: face[:, i] for i, n in enumerate(names)}, neutral_d, units)
    fap_ok = {f.column: ok[:, names.index(f.fdp)] for f in fap.available_faps(names)}
    qc["faps"] = " ".join(faps)

    times = features.frame_times(len(feats))
    mocap_times = times + offset
    keep = (mocap_times >= 0) & (mocap_times <= (m.points.shape[0] - 1) / m.rate)
    times, mocap_times, feats = times[keep], mocap_times[keep], feats[keep]
    valid = np.ones(len(times), bool)
    cols = {}
    for col, track in faps.items():
        cols[col], good = resample_track(track, fap_ok[col], m.rate, mocap_times, cfg.lowpass_hz)
        valid &= good
    table = pd.DataFrame({"utterance": utt, "split": split, "speaker": qc["speaker"],
                          "frame": np.arange(len(times), dtype=np.int32),
                          "time": times, "valid": valid})
    for col, v in cols.items():
        table[col] = v.astype(np.float32)
    table = pd.concat([table, pd.DataFrame(feats.astype(np.float32),
                                           columns=features.audio_columns(
                                               cfg.phone_features, cfg.audio,
                                               cfg.encoder_dims))], axis=1)
    qc["frames"] = len(table)
    qc["frames_invalid"] = int((~valid).sum())
    table["source"] = utt
    if split == "train" and cfg.augment > 0:
        copies = [_augmented_copy(table, signal, rate, keep, cfg, k, basis)
                  for k in range(1, cfg.augment + 1)]
        qc["augmented"] = len(copies)
        table = pd.concat([table] + copies, ignore_index=True)
    qc.update(neutral_check(feats[:, 0], np.column_stack(list(cols.values())),
                            (mocap_times >= ref[0] / m.rate)
                            & (mocap_times < (ref[-1] + 1) / m.rate)))
    return table


def augmented_audio(signal: np.ndarray, rate: int, utterance: str, cfg: FrontEndConfig,
                    k: int) -> tuple[np.ndarray, dict]:
    """The samples (N,) of augmented copy ``k`` of the take ``utterance`` and its voice
    (:func:`avmap.frontend.voice.random_voice`, seeded by augment_seed, the take and k; the
    voice's warp is the features' to apply)."""
    rng = np.random.default_rng([cfg.augment_seed, zlib.crc32(utterance.encode()), k])
    v = voice.random_voice(rng)
    return voice.augment(signal, rate, v, rng), v


def _augmented_copy(table: pd.DataFrame, signal: np.ndarray, rate: int, keep: np.ndarray,
                    cfg: FrontEndConfig, k: int, basis: dict | None = None) -> pd.DataFrame:
    """Copy ``k`` of a training take's frame table with the audio of another voice
    (:func:`avmap.frontend.voice.random_voice`, seeded by augment_seed, the take and k): the
    same lips, frames and validity; utterance "{take}.aug{k}", speaker "{speaker}.aug{k}" (a
    voice of its own for per-speaker normalisation), source the take. The voice's
    vocal-tract warp is a filter-bank option of the MFCCs: an encoder front end hears the
    copy's tilt, room and noise only."""
    utt = str(table["utterance"].iloc[0])
    copy, v = augmented_audio(signal, rate, utt, cfg, k)
    feats = features.utterance_features(copy, rate, cfg.deltas, cfg.cmvn,
                                        v["warp"] if encoders.get(cfg.audio).mfcc else 1.0,
                                        cfg.phone_features, audio=cfg.audio, basis=basis,
                                        encoder_dir=cfg.encoder_dir)[keep]
    out = table.copy()
    out[features.audio_columns(cfg.phone_features, cfg.audio, cfg.encoder_dims)] = \
        feats.astype(np.float32)
    out["utterance"], out["speaker"] = f"{utt}.aug{k}", f"{table['speaker'].iloc[0]}.aug{k}"
    return out


#: A neutral window whose FAPs move, on average over the FAPs, with more than this share of
#: their std in the take is flagged (the clean demo corpus: ~0.04; real read speech: 0.17
#: on average, see avmap.evaluation.corpus_stats start_motion).
NEUTRAL_MOTION_MAX = 0.25


def neutral_check(log_energy: np.ndarray, faps: np.ndarray, neutral: np.ndarray) -> dict:
    """Does the neutral window (``neutral``, (T,) bool) of a take show a face at rest?

    log_energy (T,): the take's log frame energy; faps (T, F) with NaN where invalid.
    Speech: :func:`avmap.frontend.features.speech_frames` (the onset rule of
    :mod:`avmap.evaluation.corpus_stats` too). Motion: the std of each FAP inside the
    window over its std in the take, averaged over the FAPs. Returns the QC entries neutral_speech_s (s),
    neutral_motion and neutral_flag ("", "speech", "motion" or "speech+motion").
    """
    speech = float(features.speech_frames(log_energy)[neutral].sum() * features.STEP_S)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.nanstd(faps[neutral], 0) / np.nanstd(faps, 0)
    motion = float(np.nanmean(ratio)) if np.isfinite(ratio).any() else np.nan
    flag = "+".join(k for k, bad in (("speech", speech > 0),
                                     ("motion", motion > NEUTRAL_MOTION_MAX)) if bad)
    return {"neutral_speech_s": round(speech, 3), "neutral_motion": round(motion, 4),
            "neutral_flag": flag}


def take_neutral(c3d_path, cfg: FrontEndConfig) -> dict[str, np.ndarray]:
    """One take's neutral face: FDP -> (3,) mm, the median over its first ``neutral_s`` of
    the tracks with spikes repaired, gaps filled and head motion removed (lab frame of the
    head's pose in that window)."""
    m = mocap.read_c3d(c3d_path)
    ref, _ = neutral_frames(np.array([]), m.points.shape[0], m.rate, cfg)   # its start
    names, pts, ok = _repaired_tracks(m, cfg, {"markers_dropped": 0}, ref)
    neutral = mocap.neutral_positions(pts, ok, ref)
    return {n: neutral[i] for i, n in enumerate(names)}


def moved_onto(positions: dict, reference: dict, head) -> dict:
    """``positions`` (FDP -> (3,) mm) moved rigidly so that their head markers (FDPs ``head``)
    fit those of ``reference`` (least squares); unchanged when the two share fewer than 3
    head markers with finite positions (a set-up without head markers keeps the head still)."""
    shared = [h for h in head if h in positions and h in reference
              and np.isfinite(positions[h]).all() and np.isfinite(reference[h]).all()]
    if len(shared) < 3:
        return dict(positions)
    r, t = mocap.kabsch(np.array([positions[h] for h in shared])[None],
                        np.array([reference[h] for h in shared])[None],
                        np.ones((1, len(shared))))
    return {f: np.asarray(p, float) @ r[0].T + t[0] for f, p in positions.items()}


def speaker_neutrals(rows, root, cfg: FrontEndConfig) -> dict:
    """The neutral face of each speaker (``neutral: speaker``): per FDP, the median over the
    speaker's takes of each take's neutral (:func:`take_neutral`), every take first moved
    onto the speaker's first readable take by its head markers (:func:`moved_onto`).

    A take at rest at its start counts as much as any other, and the median keeps a take
    that starts with a breath or the lips apart from moving the whole speaker's neutral.
    rows: manifest rows (paths relative to ``root``). Returns {speaker: {"fdps": {FDP: [x, y,
    z] mm}, "takes": takes used, "skipped": {utterance: why}}}; a take that cannot be read is
    skipped here and fails in its own front-end job (the QC table counts it).
    """
    by_speaker: dict[str, list] = {}
    for row in rows:
        by_speaker.setdefault(row.speaker, []).append(row)
    out = {}
    for who, takes in by_speaker.items():
        aligned, skipped = [], {}
        for row in takes:
            try:
                n = take_neutral(Path(root) / row.c3d, cfg)
            except (mocap.MocapError, ValueError, OSError) as exc:
                skipped[row.utterance] = str(exc)
                continue
            aligned.append(moved_onto(n, aligned[0], cfg.head_markers) if aligned else n)
        if not aligned:
            log.error("speaker %s: no take gives a neutral face (%d skipped)", who, len(skipped))
            continue
        fdps = sorted({f for a in aligned for f in a})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)     # an FDP missing in some takes
            out[who] = {"fdps": {f: np.nanmedian([a.get(f, np.full(3, np.nan)) for a in aligned],
                                                 axis=0).tolist() for f in fdps},
                        "takes": len(aligned), "skipped": skipped}
        log.info("speaker %s: neutral face from %d takes (%d skipped)", who, len(aligned),
                 len(skipped))
    return out


def process_batch(rows, root, cfg: FrontEndConfig, neutrals: dict | None = None,
                  basis: dict | None = None):
    """Front end of several utterances in one job (manifest rows, paths relative to ``root``).

    neutrals: with ``neutral: speaker``, :func:`speaker_neutrals` of the corpus (default:
    those of ``rows``); basis: with an encoder front end, :func:`encoder_basis`. Returns (table of all their frames, QC table with one row per
    utterance); an utterance that fails has a QC row with its error and no frames, the others
    go on.
    """
    if cfg.neutral == "speaker" and neutrals is None:
        neutrals = speaker_neutrals(rows, root, cfg)
    tables, qcs = [], []
    for row in rows:
        own = (neutrals or {}).get(row.speaker, {}).get("fdps")
        table, qc = process_utterance(row.utterance, row.split, Path(root) / row.c3d,
                                      Path(root) / row.wav, cfg, row.offset_s, row.speaker,
                                      Path(root) / row.phones if row.phones else None,
                                      own if cfg.neutral == "speaker" else None, basis)
        tables.append(table)
        qcs.append(qc)
        log.info("%s: %s (%d of %d in this job)", row.utterance, qc["status"], len(qcs),
                 len(rows))
    return pd.concat(tables, ignore_index=True), pd.DataFrame(qcs)


def encoder_basis(rows, root, cfg: FrontEndConfig) -> dict:
    """The basis that reduces the encoder's states (``frontend.audio``), fitted on the
    training takes' audio (:func:`avmap.frontend.whisper.fit_basis`; their augmented copies
    are not heard). rows: manifest rows, paths relative to ``root``; a take whose WAV cannot
    be read is left out here (its own front-end job reports it), counted in "skipped"."""
    front = encoders.get(cfg.audio)
    if front.encoder != whisper.NAME:
        raise ValueError(f"frontend.audio: {cfg.audio!r} has no basis to fit")
    states, skipped = [], {}
    for row in rows:
        if row.split != "train":
            continue
        try:
            x, rate = features.read_wav(Path(root) / row.wav)
        except features.AudioError as exc:
            skipped[row.utterance] = str(exc)
            continue
        states.append(whisper.CHUNKINGS[front.chunking](
            features.to_rate(x, rate, whisper.RATE)[0], cfg.encoder_dir)[0])
    if not states:
        raise ValueError("no training take's audio could be read: no encoder basis")
    _, digest = whisper.load(cfg.encoder_dir)
    out = whisper.fit_basis(states, cfg.encoder_dims, digest, front.chunking)
    out["takes"], out["skipped"] = len(states), skipped
    return out


def summarise(qc_paths, table_paths, basis: dict | None = None):
    """QC table of all utterances and feature normalisation statistics of the training split.

    qc_paths: QC tables (CSV) and table_paths: frame tables (Parquet) of the batches.
    Returns (qc DataFrame, stats) with stats = {"columns": [...], "mean": [...], "std": [...],
    "frames": n, "deltas": the front end's delta mode, "audio_rate": the training audio's
    (most common) sample rate in Hz} over the valid frames of training utterances that
    processed cleanly, and "audio": the front end (``frontend.audio``); with an encoder also
    "encoder": its ``basis`` (:func:`encoder_basis`). With ``speaker_norm: meanvar`` also "speakers": {speaker:
    :func:`avmap.frontend.features.speaker_statistics` over all frames of its takes that
    processed, any split (audio only)} and "speaker_prior" (their mean), and the audio
    columns' "mean" / "std" are those of the speaker-normalised features.
    """
    qc = pd.concat([pd.read_csv(p) for p in qc_paths], ignore_index=True)
    ok = qc["status"] == "ok"
    good = set(qc.loc[ok & (qc["split"] == "train"), "utterance"])
    tables = [t[_source(t).isin(set(qc.loc[ok, "utterance"]))]
              for t in map(pd.read_parquet, table_paths)]
    mode = str(qc["speaker_norm"].iloc[0]) if "speaker_norm" in qc else "none"
    phone_features = (str(qc["phone_features"].iloc[0]) if "phone_features" in qc
                      else "none")
    audio_name = str(qc["audio"].iloc[0]) if "audio" in qc else "mfcc"
    audio = features.audio_columns(phone_features, audio_name,
                                   len(basis["components"]) if basis else None)
    speakers = {}
    if mode == "meanvar":
        speakers = _speaker_statistics(tables)
        tables = [_speaker_normalised(t, speakers) for t in tables]
    train = [t[_source(t).isin(good)] for t in tables]
    if not any(len(t) for t in train):
        raise ValueError("no training utterance was processed cleanly; see the QC table")
    data = pd.concat(train, ignore_index=True)
    data = data[data["valid"]]
    cols = [c for c in data.columns if c.startswith("fap") or c in audio]
    std = data[cols].std(ddof=0).clip(lower=1e-6)
    shares = [c for c in cols if c in recognition.COLUMNS]   # a shape seldom heard in training
    std[shares] = std[shares].clip(lower=recognition.MIN_STD)
    stats = {"columns": cols, "mean": data[cols].mean().tolist(), "std": std.tolist(),
             "frames": int(len(data)), "deltas": str(qc["deltas"].iloc[0]),
             "cmvn": str(qc["cmvn"].iloc[0]) if "cmvn" in qc else "none",
             "speaker_norm": mode, "phone_features": phone_features, "audio": audio_name,
             "audio_rate": int(qc.loc[qc["utterance"].isin(good), "audio_rate"].mode().iloc[0]),
             "visual_dynamics": visual_dynamics(train, [c for c in cols if c.startswith("fap")])}
    if encoders.get(audio_name).encoder:
        if basis is None:
            raise ValueError(f"the frame tables hold {audio_name} features: the encoder's "
                             "basis is needed to summarise them")
        stats["encoder"] = {k: basis[k] for k in ("encoder", "sha256", "states", "mean",
                                                  "components", "explained")}
        stats["encoder"]["chunking"] = basis.get("chunking", "centred")
    if speakers:
        trained = sorted({str(s) for s in qc.loc[qc["utterance"].isin(good), "speaker"]})
        stats["speakers"] = speakers
        stats["speaker_prior"] = {k: np.mean([speakers[s][k] for s in trained], 0).tolist()
                                  for k in ("mean", "std")}
    return qc, stats


def _source(table: pd.DataFrame) -> pd.Series:
    """The take each frame comes from (an augmented copy's original; tables without the
    column: the utterance)."""
    return table["source"] if "source" in table else table["utterance"]


def _speaker_statistics(tables: list[pd.DataFrame]) -> dict:
    """{speaker: :func:`avmap.frontend.features.speaker_statistics`} over every frame of the
    frame ``tables``, accumulated table by table (two passes of per-speaker sums: the mean,
    then the squared deviations), so no table of the whole corpus is built."""
    audio = list(features.FEATURE_COLUMNS)
    n, total = {}, {}
    for t in tables:
        for s, g in t.groupby("speaker", sort=False):
            x = g[audio].to_numpy(np.float64)
            n[str(s)] = n.get(str(s), 0) + len(x)
            total[str(s)] = total.get(str(s), 0.0) + x.sum(0)
    mean = {s: total[s] / n[s] for s in n}
    sq = dict.fromkeys(n, 0.0)
    for t in tables:
        for s, g in t.groupby("speaker", sort=False):
            sq[str(s)] = sq[str(s)] + ((g[audio].to_numpy(np.float64) - mean[str(s)]) ** 2).sum(0)
    return {s: {"mean": mean[s].tolist(),
                "std": np.maximum(np.sqrt(sq[s] / n[s]), 1e-6).tolist()} for s in sorted(n)}


def _speaker_normalised(table: pd.DataFrame, speakers: dict) -> pd.DataFrame:
    """A frame table with its audio columns normalised by each take's speaker's statistics."""
    if table.empty:
        return table
    audio = list(features.FEATURE_COLUMNS)
    out = table.copy()
    for s, idx in table.groupby("speaker").groups.items():
        out.loc[idx, audio] = features.speaker_normalise(
            table.loc[idx, audio].to_numpy(np.float64), speakers[str(s)]).astype(np.float32)
    return out


def visual_dynamics(tables: list[pd.DataFrame], faps: list[str]) -> dict:
    """Variances (FAPU^2) of each FAP's delta (x[t+1] - x[t-1]) / 2 and delta-delta
    x[t+1] - 2 x[t] + x[t-1] over the frames whose neighbours are valid, pooled over the
    utterances of ``tables``: the smoothness of real lips, for trajectory generation."""
    d1, d2 = [], []
    for table in tables:
        for _, t in table.groupby("utterance", sort=False):
            x, ok = t[faps].to_numpy(np.float64), t["valid"].to_numpy(bool)
            inner = ok[1:-1] & ok[:-2] & ok[2:]
            d1.append(((x[2:] - x[:-2]) / 2)[inner])
            d2.append((x[2:] - 2 * x[1:-1] + x[:-2])[inner])
    v1, v2 = np.concatenate(d1).var(0), np.concatenate(d2).var(0)
    return {"delta_var": dict(zip(faps, v1.tolist())), "delta2_var": dict(zip(faps, v2.tolist()))}
