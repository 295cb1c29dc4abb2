"""Front end: recovered FAPs against the generator's truth, features, and bad input."""
import json
import shutil
import struct
import warnings

import c3d
import numpy as np
import pytest
from python_speech_features import mfcc
from scipy.io import wavfile

from avmap import corpus
from avmap.demo import generator
from avmap.frontend import fap, features, frames, mocap, windows
from conftest import VENDOR, process_corpus


def _pooled_scores(results):
    """Per FAP: (correlation, RMSE / std of truth) over the valid frames of all utterances."""
    est, tru = {}, {}
    for row, table, qc, truth in results:
        assert qc["status"] == "ok", qc
        v = table["valid"].to_numpy()
        assert v.mean() > 0.8
        for col in (c for c in table.columns if c.startswith("fap")):
            est.setdefault(col, []).append(table[col].to_numpy()[v])
            tru.setdefault(col, []).append(truth[col][: len(table)][v])
    out = {}
    for col in est:
        a, b = np.concatenate(est[col]), np.concatenate(tru[col])
        out[col] = (np.corrcoef(a, b)[0, 1], np.sqrt(np.mean((a - b) ** 2)) / b.std())
    return out


def test_recovered_faps_match_truth_despite_head_motion_noise_gaps_spikes(small_corpus):
    results = process_corpus(small_corpus, frames.FrontEndConfig())
    qc = [r[2] for r in results]
    assert sum(q["gaps_filled"] for q in qc) > 0 and sum(q["spikes_repaired"] for q in qc) > 0
    assert sum(q["long_gaps"] for q in qc) > 0
    assert all(q["head_fit_rms_mm"] < 0.5 for q in qc)
    scores = _pooled_scores(results)
    assert sorted(scores) == [f.column for f in fap.GROUP8]
    for col, (r, e) in scores.items():
        assert r >= 0.99 and e <= 0.05, (col, r, e)


def test_long_gaps_are_not_invented(small_corpus):
    checked = 0
    for row, table, qc, truth in process_corpus(small_corpus, frames.FrontEndConfig()):
        meta = json.loads((small_corpus / "truth" / f"{row.utterance}.json").read_text())
        lip_long = [g for g in meta["gaps"] if g["length"] > 0.2 * 75 and g["marker"] in
                    ("8.1", "8.2", "8.3", "8.4", "8.5", "8.6", "8.7", "8.8")]
        if lip_long:
            g = lip_long[0]
            t0, t1 = g["start"] / 75, (g["start"] + g["length"] - 1) / 75
            inside = (table["time"] > t0) & (table["time"] < t1)
            assert inside.sum() > 10 and not table.loc[inside, "valid"].any()
            assert qc["frames_invalid"] >= inside.sum()
            checked += 1
    assert checked > 0


def test_configured_head_markers_and_labels_are_used(one_take):
    c, w = one_take
    renamed = {"11.1": "HEAD_F", "11.2": "HEAD_R", "11.3": "HEAD_L", "11.4": "HEAD_T"}
    m = mocap.read_c3d(c)
    generator.write_c3d(c, [renamed.get(lab, lab) for lab in m.labels], np.nan_to_num(m.points),
                     m.valid, m.rate)
    _, qc = _run(c, w, labels=renamed, head_markers=("11.1", "11.2", "11.3", "11.4"))
    assert qc["status"] == "ok" and qc["head_compensation"] == "rigid"
    assert qc["head_fit_rms_mm"] < 0.5
    # rigid markers other than the default head set (eye corners, nose tip) serve as well
    _, qc = _run(c, w, head_markers=("3.7", "3.8", "3.11", "3.12", "9.3"))
    assert qc["head_compensation"] == "rigid" and qc["head_fit_rms_mm"] < 0.5


def test_reduced_marker_set_250hz_48khz(reduced_corpus):
    info = json.loads((reduced_corpus / "corpus.json").read_text())
    results = []       # each speaker's face has its own mouth-nose separation
    for speaker, face in info["speakers"].items():
        cfg = frames.FrontEndConfig(mns_mm=face["mns_mm"])
        results += [r for r in process_corpus(reduced_corpus, cfg) if r[0].speaker == speaker]
    assert all(q["head_compensation"] == "skipped" for _, _, q, _ in results)
    assert all(q["mns_source"] == "configured mns_mm" for _, _, q, _ in results)
    scores = _pooled_scores(results)
    assert sorted(scores) == ["fap51", "fap52", "fap53", "fap54", "fap59", "fap60"]
    for col, (r, e) in scores.items():
        assert r >= 0.99 and e <= 0.05, (col, r, e)


def test_mfcc_39_dims_every_10ms_without_truncation():
    rate = 44100
    t = np.arange(int(1.0 * rate)) / rate
    x = 0.3 * np.sin(2 * np.pi * 220 * t) + 0.01 * np.random.default_rng(0).normal(size=len(t))
    assert features.nfft_for(44100) == 2048 and features.nfft_for(16000) == 512
    f = features.mfcc39(x, rate)
    assert f.shape == (features.frame_count(len(x), rate), 39)
    ref = mfcc(features.DCBlocker(rate)(x), rate, numcep=13, nfft=2048, appendEnergy=True,
               winfunc=np.hamming)
    np.testing.assert_allclose(f[:, :13], ref)
    assert np.isfinite(f).all()


def test_a_dc_offset_leaves_the_features_and_the_stream_as_they_were():
    """A 1 % DC offset on speech with digital-silence pauses: the features (offline and
    streamed in odd pieces) equal those without it; the high-pass leaves speech's band be."""
    rate = 16000
    rng = np.random.default_rng(5)
    t = np.arange(rate) / rate
    speech = (0.3 * np.sin(2 * np.pi * 150 * t) + 0.05 * rng.normal(size=rate)) * (t < 0.5)
    x = np.concatenate([np.zeros(rate // 2), speech, np.zeros(rate // 2)])
    clean, offset = features.mfcc39(x, rate), features.mfcc39(x + 0.01, rate)
    np.testing.assert_allclose(offset, clean, atol=1e-6 * np.abs(clean).max())
    pauses = features.log_energy(x + 0.01, rate)[:40]
    assert (pauses <= np.log(np.finfo(float).eps) + 1e-6).all()          # silence stays silent
    streamer = features.StreamingFeatures(rate)
    pieces = np.split(x + 0.01, [77, 1000, 1001, 9000, 20000])
    streamed = np.array([f for piece in pieces for f in streamer.push(piece)]
                        + streamer.flush())
    np.testing.assert_allclose(streamed, offset, atol=1e-8 * np.abs(clean).max())
    h = features.DCBlocker(rate)
    tone = np.sin(2 * np.pi * 100 * np.arange(2 * rate) / rate)
    assert abs(np.abs(h(tone)[rate:]).max() - 1) < 0.03                   # 100 Hz: -0.2 dB


def test_causal_deltas_need_no_later_audio_and_are_the_centred_ones_delayed():
    rng = np.random.default_rng(3)
    x = rng.normal(size=16000) * 0.1
    causal, centred = features.mfcc39(x, 16000, "causal"), features.mfcc39(x, 16000, "centred")
    np.testing.assert_allclose(causal[:, :13], centred[:, :13])
    np.testing.assert_allclose(causal[10:-10, 13:26], centred[8:-12, 13:26])   # 2 frames late
    np.testing.assert_allclose(causal[10:-10, 26:], centred[6:-14, 26:])       # 4 frames late
    y = x.copy()
    y[8000:] = rng.normal(size=8000)          # change the future of frame 47 (its window ends
    changed = features.mfcc39(y, 16000, "causal")      # at sample 7520 + 400 = 7920)
    np.testing.assert_array_equal(changed[:48], causal[:48])
    assert not np.allclose(changed[48:52], causal[48:52])
    with pytest.raises(ValueError, match="deltas"):
        features.mfcc39(x, 16000, "both")


def test_fap_units_and_signs():
    neutral = {"8.1": np.array([0.0, -28, 92]), "8.2": np.array([0.0, -40, 90]),
               "8.3": np.array([25.0, -34, 80]), "8.4": np.array([-25.0, -34, 80]),
               "9.15": np.array([0.0, -12, 92]), "2.2": np.array([0.0, -33, 89])}
    units = fap.fapu(neutral)
    assert units["MW"] * 1024 == pytest.approx(50) and units["MNS"] * 1024 == pytest.approx(21)
    pos = {k: v[None, :].copy() for k, v in neutral.items()}
    pos["8.1"][0, 1] -= 21 / 1024 * 100   # top lip 100 MNS units down
    pos["8.4"][0, 0] -= 50 / 1024 * 30    # right corner 30 MW units to the subject's right
    pos["8.3"][0, 1] += 21 / 1024 * 10    # left corner up
    f = fap.faps_from_positions(pos, neutral, units)
    assert f["fap51"][0] == pytest.approx(100) and f["fap54"][0] == pytest.approx(30)
    assert f["fap59"][0] == pytest.approx(10) and f["fap52"][0] == pytest.approx(0)
    back = fap.positions_from_faps(f, neutral, units)
    for k in ("8.1", "8.3", "8.4"):
        np.testing.assert_allclose(back[k], pos[k])


# ------------------------------------------------------------------ bad input

@pytest.fixture()
def one_take(small_corpus, tmp_path):
    """A copy of one utterance's C3D and WAV that a test may damage."""
    c, w = tmp_path / "take.c3d", tmp_path / "take.wav"
    shutil.copy(small_corpus / "c3d" / "s001_r1.c3d", c)
    shutil.copy(small_corpus / "wav" / "s001_r1.wav", w)
    return c, w


def _run(c, w, **cfg):
    return frames.process_utterance("u", "train", c, w, frames.FrontEndConfig(**cfg))


def test_truncated_c3d_is_named(one_take):
    c, w = one_take
    c.write_bytes(c.read_bytes()[: 512 * 6 + 1000])
    table, qc = _run(c, w)
    assert qc["status"] == "failed" and str(c) in qc["error"] and "truncated" in qc["error"]


def _analog_only(c):
    writer = c3d.Writer(point_rate=100.0, analog_rate=1000.0)
    writer.add_frames([(np.zeros((0, 5), np.float32), np.zeros((1, 10), np.float32))] * 5)
    with open(c, "wb") as h, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        writer.write(h)


@pytest.mark.parametrize("damage, message", [
    (lambda c: c.write_bytes(b""), "the file is empty (0 bytes)"),
    (lambda c: c.write_bytes(b"C3D"), "only 3 bytes, shorter than the 512-byte C3D header"),
    (lambda c: c.write_text("frame,x,y,z\n" * 100), "it is a text file without the C3D"),
    (lambda c: c.write_bytes(bytes(range(256)) * 4), "it is binary data without the C3D"),
    (_analog_only, "holds no marker data (POINT:USED is 0"),
])
def test_files_that_are_not_usable_c3d_say_why(one_take, damage, message):
    c, w = one_take
    damage(c)
    table, qc = _run(c, w)
    assert qc["status"] == "failed" and str(c) in qc["error"] and message in qc["error"]
    assert table.empty


@pytest.mark.parametrize("header_frames", [20, 1149])
def test_c3d_parameters_win_over_a_disagreeing_header(one_take, header_frames, caplog):
    """The header's 16-bit frame count disagrees with the parameter section (as in some
    vendors' files): the parameters are right, no false truncation warning."""
    c, w = one_take
    n = mocap.read_c3d(c).points.shape[0]
    raw = bytearray(c.read_bytes())
    raw[8:10] = struct.pack("<H", header_frames)              # header word 5: last frame
    c.write_bytes(bytes(raw))
    m = mocap.read_c3d(c)
    assert m.points.shape[0] == n and m.frames_announced == n and m.frames_missing == 0
    assert not [r for r in caplog.records if r.levelname == "WARNING"]


def _rewrite(c, fn):
    m = mocap.read_c3d(c)
    labels, pts, ok = fn(list(m.labels), m.points.copy(), m.valid.copy())
    generator.write_c3d(c, labels, np.nan_to_num(pts), ok, m.rate)
    return m


def test_required_marker_missing_lists_missing_and_present(one_take):
    c, w = one_take
    def drop(labels, pts, ok):
        j = labels.index("8.3")
        keep = [i for i in range(len(labels)) if i != j]
        return [labels[i] for i in keep], pts[:, keep], ok[:, keep]
    _rewrite(c, drop)
    _, qc = _run(c, w)
    assert qc["status"] == "failed"
    assert "8.3" in qc["error"] and "8.4" in qc["error"] and "11.1" in qc["error"]


def test_marker_missing_for_the_whole_file(one_take):
    c, w = one_take
    def blank(name):
        def fn(labels, pts, ok):
            ok[:, labels.index(name)] = False
            return labels, pts, ok
        return fn
    _rewrite(c, blank("11.2"))                      # one head marker of 5: dropped, counted
    table, qc = _run(c, w)
    assert qc["status"] == "ok" and qc["markers_dropped"] == 1 and qc["head_fit_rms_mm"] < 0.5
    _rewrite(c, blank("8.2"))                       # needed: a clear error
    _, qc = _run(c, w)
    assert qc["status"] == "failed" and "8.2" in qc["error"] and "every frame" in qc["error"]


def test_nan_coordinates_are_masked_counted_and_repaired(one_take):
    c, w = one_take
    _, qc_before = _run(c, w)
    j = mocap.read_c3d(c).labels.index("8.1")
    m = mocap.read_c3d(c)  # NaN bytes go into the file with residual >= 0
    block = m.points.copy()
    block[100:103, j] = np.nan
    generator.write_c3d(c, m.labels, np.where(np.isnan(block), np.nan, np.nan_to_num(block)),
                     m.valid | np.isnan(block).any(axis=2), m.rate)
    raw = np.fromfile(c, dtype=np.float32)
    assert np.isnan(raw).sum() >= 9
    back = mocap.read_c3d(c)
    assert not back.valid[100:103, j].any() and np.isfinite(back.points[back.valid]).all()
    table, qc = _run(c, w)
    assert qc["status"] == "ok"
    assert qc["missing_samples"] == qc_before["missing_samples"] + 3
    assert qc["gaps_filled"] == qc_before["gaps_filled"] + 1
    assert np.isfinite(table.loc[table["valid"], "fap51"]).all()


@pytest.mark.parametrize("damage, message", [
    (lambda w: w.write_bytes(b"RIFF\x00\x00garbage"), "not a readable WAV"),
    (lambda w: wavfile.write(w, 44100, np.zeros(0, np.int16)), "no samples"),
    (lambda w: wavfile.write(w, 44100, np.ones(2000, np.int16)), "ms of audio"),
    (lambda w: wavfile.write(w, 4000, np.ones(40000, np.int16)), "below 8000 Hz"),
    (lambda w: w.unlink(), "not found"),
])
def test_bad_wavs_are_named(one_take, damage, message):
    c, w = one_take
    damage(w)
    _, qc = _run(c, w)
    assert qc["status"] == "failed" and str(w) in qc["error"] and message in qc["error"]


def test_unusual_rate_bit_depth_and_stereo_are_handled(one_take):
    c, w = one_take
    rate, x = wavfile.read(w)
    ref, qc_ref = _run(c, w)
    y = np.stack([x, x], axis=1).astype(np.int32) * 65536    # stereo, 32 bit
    wavfile.write(w, rate, y)
    table, qc = _run(c, w)
    assert qc["status"] == "ok"
    np.testing.assert_allclose(table["a00"], ref["a00"], atol=1e-3)
    from scipy.signal import resample_poly
    wavfile.write(w, 22050, resample_poly(x.astype(float), 1, 2).astype(np.int16))
    table, qc = _run(c, w)
    assert qc["status"] == "ok" and abs(len(table) - len(ref)) <= 1


def test_take_at_another_rate_is_resampled_to_the_corpus_rate(one_take):
    """A 48 kHz take in a 44.1 kHz corpus: resampled back, its MFCCs match the 44.1 kHz take's
    (used at 48 kHz they do not: the mel bands reach half the rate), and the QC row says so."""
    from scipy.signal import resample_poly
    c, w = one_take
    rate, x = wavfile.read(w)
    ref, _ = _run(c, w, audio_rate=None)
    wavfile.write(w, 48000, resample_poly(x.astype(float), 160, 147).astype(np.int16))
    used_as_is, qc_as_is = _run(c, w, audio_rate=None)
    table, qc = _run(c, w, audio_rate=rate)
    assert qc["status"] == "ok" and qc["wav_rate"] == 48000 and qc["audio_rate"] == rate
    assert "resampled from 48000 Hz to the corpus rate 44100 Hz" in qc["wav_notes"]
    assert qc_as_is["audio_rate"] == 48000 and qc_as_is["wav_notes"] == ""
    cols = [f"a{i:02d}" for i in range(13)]
    std = ref[cols].std().to_numpy()
    n = min(len(ref), len(table), len(used_as_is))
    err = lambda t: np.abs(t[cols].to_numpy()[:n] - ref[cols].to_numpy()[:n]).mean(0) / std
    assert err(table).max() < 0.05 < err(used_as_is).max()


def test_corpus_rate_is_the_training_takes_usual_rate(tmp_path):
    from avmap.corpus import Utterance
    rows = []
    for i, (rate, split) in enumerate([(16000, "train"), (44100, "train"), (44100, "train"),
                                       (22050, "test"), (22050, "test"), (22050, "test")]):
        wavfile.write(tmp_path / f"{i}.wav", rate, np.ones(rate // 2, np.int16))
        rows.append(Utterance(f"u{i}", "1", 1, split, f"{i}.c3d", f"{i}.wav", ""))
    rows.append(Utterance("gone", "1", 1, "train", "x.c3d", "missing.wav", ""))
    assert frames.corpus_rate(rows, tmp_path) == 44100
    assert frames.corpus_rate(rows[3:], tmp_path) is None


@pytest.mark.parametrize("damage, note", [
    (lambda w: w.write_bytes(w.read_bytes()[:-2000]), "truncated WAV"),
    (lambda w: wavfile.write(w, 44100, wavfile.read(w)[1].astype(np.float32) / 3000.0),
     "beyond +/-1"),
])
def test_truncated_and_out_of_range_wavs_are_used_and_noted(one_take, damage, note, caplog):
    c, w = one_take
    damage(w)
    _, qc = _run(c, w)
    assert qc["status"] == "ok" and note in qc["wav_notes"]
    assert any(str(w) in r.getMessage() and note in r.getMessage() for r in caplog.records)


def test_audio_and_mocap_lengths_that_disagree(one_take):
    c, w = one_take
    rate, x = wavfile.read(w)
    wavfile.write(w, rate, x[: len(x) - rate // 2])   # half a second short
    _, qc = _run(c, w)
    assert qc["status"] == "failed" and "mismatch" in qc["error"] and str(w) in qc["error"]
    assert abs(qc["length_mismatch_s"] + 0.5) < 0.02
    _, qc = _run(c, w, max_length_mismatch_s=1.0)
    assert qc["status"] == "ok"


@pytest.mark.parametrize("name, n_labels, rate, n_frames", [
    # Optotrak.c3d's header announces 1149 frames but the file holds 29 (ezc3d reads 29 too)
    ("Optotrak.c3d", 54, 30.0, 29), ("Vicon.c3d", 51, 100.0, 580)])
def test_vendor_c3d_is_read_and_label_error_lists_labels(name, n_labels, rate, n_frames):
    path = VENDOR / name
    if not path.exists():
        pytest.skip(f"vendor fixture {path} not available")
    m = mocap.read_c3d(path)
    assert len(m.labels) == n_labels and m.rate == rate and m.points.shape[0] == n_frames
    assert np.isfinite(m.points[m.valid]).all()
    with pytest.raises(mocap.MocapError) as err:
        mocap.map_labels(m, {}, frames.REQUIRED_FDPS)
    msg = str(err.value)
    assert str(path) in msg and "8.1" in msg and m.labels[0] in msg and m.labels[-1] in msg


def test_neutral_window_with_speech_or_lip_motion_is_flagged():
    t = np.arange(300)
    energy = np.where((t > 60) & (t < 250), 5.0, -5.0)          # speech from 0.6 s
    faps = np.column_stack([np.where(t > 60, np.sin(t / 5.0), 0.0)] * 2)
    window = t < 25
    assert frames.neutral_check(energy, faps, window)["neutral_flag"] == ""
    early = np.where((t > 10) & (t < 250), 5.0, -5.0)           # speech from 0.1 s
    got = frames.neutral_check(early, faps, window)
    assert got["neutral_flag"] == "speech" and got["neutral_speech_s"] == pytest.approx(0.14)
    moving = faps.copy()
    moving[:25] = np.sin(t[:25] / 2.0)[:, None]                  # lips busy at the start
    assert frames.neutral_check(energy, moving, window)["neutral_flag"] == "motion"
    faps_nan = faps.copy()
    faps_nan[:25, 0] = np.nan                                    # a FAP missing there
    assert frames.neutral_check(energy, faps_nan, window)["neutral_flag"] == ""


def test_neutral_frames_are_found_in_silence_when_speech_starts_at_once():
    """Speech from 0.1 s to 3.0 s of a 3.6 s take at 100 Hz: the "silence" rule measures the
    neutral face in the silence after it (0.2 s away from speech); "start" keeps 0-0.25 s."""
    speech = np.arange(0.1, 3.0, 0.01)
    silence = frames.FrontEndConfig(neutral="silence")
    idx, source = frames.neutral_frames(speech, 360, 100.0, silence)
    assert source == "silence" and 319 <= idx[0] <= 320 and len(idx) == 25
    assert np.min(np.abs(idx[:, None] / 100.0 - speech[None])) > frames.NEUTRAL_GUARD_S
    idx, source = frames.neutral_frames(speech, 360, 100.0, frames.FrontEndConfig())
    assert source == "start" and list(idx) == list(range(25))
    idx, source = frames.neutral_frames(np.arange(0.0, 3.6, 0.01), 360, 100.0, silence)
    assert source == "start (no silent stretch)" and len(idx) == 25
    # a take that starts silent keeps its start
    idx, source = frames.neutral_frames(np.arange(0.6, 3.0, 0.01), 360, 100.0, silence)
    assert source == "silence" and idx[0] == 0


def test_take_speaking_at_once_gets_its_neutral_from_silence(one_take):
    """A generated take cut so that its speech starts at ~0.1 s: the start window is flagged
    for speech, the "silence" rule moves the neutral frames out of the speech."""
    c, w = one_take
    rate, x = wavfile.read(w)
    m = mocap.read_c3d(c)
    t = np.arange(len(x)) / rate
    energy = features.mfcc39(x / 32768.0, rate)[:, 0]
    first = features.frame_times(len(energy))[features.speech_frames(energy)][0]
    cut = first - 0.1                                 # speech then starts 0.1 s in
    wavfile.write(w, rate, x[t >= cut])
    keep = np.arange(m.points.shape[0]) / m.rate >= cut
    generator.write_c3d(c, m.labels, np.nan_to_num(m.points[keep]), m.valid[keep], m.rate)
    _, start = _run(c, w)
    assert "speech" in start["neutral_flag"] and start["neutral_source"] == "start"
    _, qc = _run(c, w, neutral="silence")
    assert qc["status"] == "ok" and qc["neutral_source"] == "silence"
    assert qc["neutral_from_s"] > 0.5 and qc["neutral_speech_s"] == 0


def test_one_neutral_per_speaker_measures_all_its_takes_from_the_same_face(tmp_path):
    """Realistic demo takes start with the lips apart or a breath: each take's own start
    offsets its FAPs; the speaker's neutral (the median start, takes aligned by the head)
    offsets them all alike. A damaged take is skipped by the neutral and fails on its own."""
    two = [{"name": "solo", "seed": 3}, {"name": "duo", "seed": 5}]
    generator.generate(tmp_path, generator.DemoConfig(seed=4, sentences=3, repetitions=3,
                                                      test_sentences=1, speakers=two))
    rows = corpus.read_manifest(tmp_path / "manifest.csv")

    def spread(neutral):
        """Per FAP: the std over a speaker's takes of the take's mean offset from the truth,
        over the std of the truth (mean over speakers)."""
        table, qc = frames.process_batch(rows, tmp_path, frames.FrontEndConfig(neutral=neutral))
        assert (qc["status"] == "ok").all(), qc["error"].tolist()
        assert set(qc["neutral_source"]) == {"speaker" if neutral == "speaker" else "start"}
        off, truth = [], []
        for r in rows:
            t = table[(table["utterance"] == r.utterance) & table["valid"]]
            z = np.load(tmp_path / "truth" / f"{r.utterance}.npz")
            cols = [c for c in z.files if c.startswith("fap")]
            off.append(t[cols].mean().to_numpy()
                       - np.array([z[c][t["frame"]].mean() for c in cols]))
            truth.append((r.speaker, np.array([z[c] for c in cols])))
        who = np.array([r.speaker for r in rows])
        off = np.array(off)
        return np.mean([off[who == s].std(axis=0)
                        / np.concatenate([x for w, x in truth if w == s], axis=1).std(axis=1)
                        for s in set(who)], axis=0)

    own, shared = spread("start"), spread("speaker")
    assert shared.max() < 0.02 and own.max() > 0.2, (own, shared)

    bad = next(r for r in rows if r.speaker == "duo")
    (tmp_path / bad.c3d).write_bytes(b"not a c3d file")
    cfg = frames.FrontEndConfig(neutral="speaker")
    neutrals = frames.speaker_neutrals(rows, tmp_path, cfg)
    assert list(neutrals["duo"]["skipped"]) == [bad.utterance]
    assert neutrals["duo"]["takes"] == sum(r.speaker == "duo" for r in rows) - 1
    _, qc = frames.process_batch(rows, tmp_path, cfg, neutrals)
    assert list(qc.loc[qc["status"] != "ok", "utterance"]) == [bad.utterance]
    _, qc = frames.process_batch([bad], tmp_path, cfg)        # its speaker's only take
    assert "no neutral face of speaker 'duo'" in qc["error"].iloc[0]


@pytest.mark.parametrize("suffix, fmt, subtype", [(".flac", "FLAC", "PCM_16"),
                                                  (".ogg", "OGG", "VORBIS")])
def test_flac_and_ogg_vorbis_are_read_like_the_wav(one_take, tmp_path, suffix, fmt, subtype):
    import soundfile

    _, w = one_take
    x, rate = features.read_wav(w)
    other = tmp_path / f"take{suffix}"
    soundfile.write(other, x, rate, format=fmt, subtype=subtype)
    y, rate2 = features.read_wav(other)
    assert rate2 == rate
    assert abs(len(y) - len(x)) <= (2048 if fmt == "OGG" else 0)     # Vorbis pads its blocks
    n = min(len(x), len(y))
    if fmt == "FLAC":                                  # lossless at 16 bits
        np.testing.assert_allclose(y, x, atol=2 / 32768)
    else:                                              # lossy: the same waveform
        assert np.corrcoef(x[:n], y[:n])[0, 1] > 0.95
    other.write_bytes(b"OggS not really")
    with pytest.raises(features.AudioError, match=rf"{other.name}: not a readable "
                                                  rf"{suffix[1:].upper()} file"):
        features.read_wav(other)
    with pytest.raises(features.AudioError, match="audio file not found"):
        features.read_wav(tmp_path / f"none{suffix}")


@pytest.mark.parametrize("rate, channels, subtype, target", [
    (44100, 2, "PCM_16", 16000), (16000, 1, "FLOAT", 16000), (22050, 1, "PCM_24", 16000),
    (16000, 1, "PCM_U8", None)])
def test_a_long_file_read_a_block_at_a_time_gives_the_whole_signals_features(
        tmp_path, monkeypatch, rate, channels, subtype, target):
    """File features read, resampled and analysed block by block (blocks of 2 s here; 30 s
    by default) equal those of the whole signal read at once, bit for bit, with the level,
    the length and the notes (samples beyond +/-1) the same."""
    import soundfile

    monkeypatch.setattr(features, "BLOCK_S", 2)
    rng = np.random.default_rng(2)
    n = int(5.3 * rate)
    x = 0.3 * np.sin(2 * np.pi * 170 * np.arange(n) / rate) * (np.arange(n) % rate < rate / 2)
    data = np.stack([x + 0.01 * rng.normal(size=n) for _ in range(channels)], axis=1)
    if subtype == "FLOAT":
        data[rate, 0] = 1.5                                  # one sample beyond +/-1
    path = tmp_path / "long.wav"
    soundfile.write(path, data if channels > 1 else data[:, 0], rate, subtype=subtype)
    whole_notes, block_notes = [], []
    y, r = features.to_rate(*features.read_wav(path, notes=whole_notes), target)
    whole = features.utterance_features(y, r, cmvn="mean")
    with features.AudioFile(path, notes=block_notes) as f:
        feats, count, level = features.file_features(f, target, cmvn="mean")
        f.finish()
    np.testing.assert_array_equal(feats, whole)
    assert count == len(y) and level == features.peak_dbfs(y, r)
    assert block_notes == whole_notes and len(whole_notes) == (subtype == "FLOAT")


@pytest.mark.parametrize("deltas", ["centred", "causal"])
def test_a_files_features_come_a_block_at_a_time(tmp_path, monkeypatch, deltas):
    """FileFeatures yields the features of consecutive frames in blocks of about a block's
    frames (1 s here): together those of the whole signal, bit for bit, the total known
    before the first block."""
    import soundfile

    monkeypatch.setattr(features, "BLOCK_S", 1)
    rate = 16000
    x = 0.2 * np.random.default_rng(4).normal(size=int(4.37 * rate))
    path = tmp_path / "x.wav"
    soundfile.write(path, x, rate, subtype="FLOAT")
    y, _ = features.read_wav(path)
    whole = features.utterance_features(y, rate, deltas)
    with features.AudioFile(path) as f:
        stream = features.FileFeatures(f, None, deltas)
        assert stream.frames == len(whole)
        blocks = list(stream)
    assert len(blocks) >= 4 and max(map(len, blocks)) <= 100
    np.testing.assert_array_equal(np.vstack(blocks), whole)
    assert stream.samples == len(y) and stream.dbfs() == features.peak_dbfs(y, rate)


def test_a_stream_of_frames_is_cut_into_spans_with_their_edges():
    """padded_spans gives every span's frames with ``half`` frames either side, edges
    repeated, whatever the blocks the stream comes in; a stream short of its total is an
    error."""
    rng = np.random.default_rng(5)
    x = rng.normal(size=(53, 2))
    cuts = np.sort(rng.choice(np.arange(1, 53), 7, replace=False))
    for size, half in ((10, 3), (4, 6), (60, 2), (1, 0)):
        spans = list(windows.padded_spans(np.split(x, cuts), len(x), size, half))
        assert [(a, b) for a, b, _ in spans] == [(a, min(53, a + size))
                                                 for a in range(0, 53, size)]
        for a, b, got in spans:
            np.testing.assert_array_equal(got, windows.edge_frames(x, a - half, b + half))
    with pytest.raises(ValueError, match="ended after 40 of its 53 frames"):
        list(windows.padded_spans([x[:40]], 53, 10, 3))
