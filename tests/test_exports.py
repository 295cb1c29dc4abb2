"""Exports for animation tools: phone alignments and their Rhubarb shapes, Rhubarb's cue timing
and file formats, the shape classifier, ARKit weights and Live Link Face's CSV."""
import json
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from avmap.app import rhubarb_cli
from avmap.demo import generator
from avmap.frontend import phones, windows
from avmap.model import mouth_shapes
from avmap.output import arkit, rhubarb


# ---------------------------------------------------------------- phones


def test_phone_files_are_read_and_bad_ones_refused_naming_the_line(tmp_path):
    good = tmp_path / "good.tsv"
    good.write_text("0.000\t0.100\tsil\n0.100\t0.180\tHH\n0.180\t0.400\tAH1\n0.400\t0.5\tsp\n")
    assert phones.read_phones(good) == [(0.0, 0.1, "sil"), (0.1, 0.18, "HH"),
                                        (0.18, 0.4, "AH"), (0.4, 0.5, "sil")]
    for text, what in (("0.0\t0.1\n", "line 1: .* is not start<TAB>end<TAB>phone"),
                       ("0.0\tx\tAA\n", "line 1: times"),
                       ("0.2\t0.1\tAA\n", "line 1: the phone ends"),
                       ("0.0\t0.1\tAA\n0.1\t0.2\tQQ\n", "line 2: 'QQ' is not an ARPAbet"),
                       ("0.0\t0.3\tAA\n0.2\t0.4\tB\n", "line 2: starts at 0.2 s, before")):
        bad = tmp_path / "bad.tsv"
        bad.write_text(text)
        with pytest.raises(phones.PhoneFileError, match=f"bad.tsv, {what}"):
            phones.read_phones(bad)


@pytest.mark.parametrize("phone, duration, shapes", [
    ("P", 0.08, [("A", 1.0)]), ("M", 0.08, [("A", 1.0)]), ("AA", 0.15, [("D", 1.0)]),
    ("AE", 0.15, [("C", 1.0)]), ("AO", 0.15, [("E", 1.0)]), ("UW", 0.15, [("F", 1.0)]),
    ("W", 0.06, [("F", 1.0)]), ("F", 0.1, [("G", 1.0)]), ("V", 0.1, [("G", 1.0)]),
    ("L", 0.25, [("H", 1.0)]), ("L", 0.08, [("B", 1.0)]), ("S", 0.1, [("B", 1.0)]),
    ("AH", 0.1, [("C", 1.0)]), ("AH", 0.25, [("D", 1.0)]), ("ER", 0.05, [("B", 1.0)]),
    ("ER", 0.12, [("E", 1.0)]), ("OW", 0.2, [("E", 0.6), ("F", 0.4)]),
    ("AY", 0.3, [("D", 0.6), ("B", 0.4)]), ("sil", 0.3, [("X", 1.0)])])
def test_each_phone_takes_rhubarbs_shape(phone, duration, shapes):
    assert phones.phone_shapes(phone, duration) == shapes


def test_frame_shapes_follow_the_phone_times():
    t = np.arange(60) * 0.01 + 0.0125
    got = phones.frame_shapes([(0.1, 0.2, "M"), (0.2, 0.45, "OW")], t)
    assert set(got[t < 0.1]) == {"X"} and set(got[(t >= 0.1) & (t < 0.2)]) == {"A"}
    assert set(got[(t >= 0.2) & (t < 0.35)]) == {"E"} and set(got[(t >= 0.35) & (t < 0.45)]) \
        == {"F"} and set(got[t >= 0.45]) == {"X"}


def test_the_demo_writes_espeak_phonemes_as_arpabet():
    events = [("_", 0.0), ("h", 0.3), ("@", 0.35), ("l", 0.4), ("oU", 0.5), ("_", 0.7),
              ("_", 0.7)]
    assert generator.phone_alignment(events) == [
        (0.0, 0.3, "sil"), (0.3, 0.35, "HH"), (0.35, 0.4, "AX"), (0.4, 0.5, "L"),
        (0.5, 0.7, "OW")]
    assert phones.arpabet_of_espeak("aI@") == "AY" and phones.arpabet_of_espeak("t[") == "T"


# ---------------------------------------------------------------- Rhubarb's cue timing


def _frames(*runs):
    return np.concatenate([np.full(n, s) for s, n in runs])


def test_cues_cover_the_recording_and_short_shapes_merge():
    labels = _frames(("X", 30), ("B", 20), ("C", 3), ("B", 20), ("X", 27))
    cues = rhubarb.cues_from_frames(labels, 1.004)
    assert cues == [(0, 30, "X"), (30, 73, "B"), (73, 100, "X")]     # the 3-frame C merged
    assert cues[-1][1] == 100                    # ends at the duration (truncated to cs)


def test_pauses_hold_relax_or_close_as_rhubarbs():
    hold = rhubarb.cues_from_frames(_frames(("B", 20), ("X", 10), ("C", 20)), 0.5)
    assert hold == [(0, 30, "B"), (30, 50, "C")]                   # < 12 cs: B held
    relax = rhubarb.cues_from_frames(_frames(("E", 20), ("X", 20), ("B", 20)), 0.6)
    assert relax == [(0, 20, "E"), (20, 40, "C"), (40, 60, "B")]   # E relaxes to C
    close = rhubarb.cues_from_frames(_frames(("E", 20), ("X", 40), ("B", 20)), 0.8)
    assert [c[2] for c in close] == ["E", "X", "B"]


def test_tweens_are_inserted_between_rhubarbs_pairs():
    early = rhubarb.cues_from_frames(_frames(("D", 30), ("A", 30)), 0.6)
    assert early == [(0, 22, "D"), (22, 30, "C"), (30, 60, "A")]   # D->A: C, early, 8 cs
    late = rhubarb.cues_from_frames(_frames(("B", 10), ("D", 12), ("X", 60)), 0.82)
    assert late == [(0, 10, "B"), (10, 22, "D"), (22, 30, "C"), (30, 82, "X")]


def test_shapes_outside_the_extended_set_become_basic_ones():
    labels = _frames(("X", 20), ("G", 20), ("H", 20), ("X", 20))
    assert rhubarb.cues_from_frames(labels, 0.8, "GHX") == [(0, 20, "X"), (20, 40, "G"),
                                                            (40, 60, "H"), (60, 80, "X")]
    assert rhubarb.cues_from_frames(labels, 0.8, "") == [(0, 40, "A"), (40, 60, "C"),
                                                         (60, 80, "A")]
    with pytest.raises(ValueError, match="Q is not a shape"):
        rhubarb.cues_from_frames(labels, 0.8, "GQ")


# ---------------------------------------------------------------- Rhubarb's formats

CUES = [(0, 5, "X"), (5, 27, "D"), (27, 43, "B"), (43, 47, "X")]


def test_tsv_json_xml_and_dat_are_written_as_rhubarbs_exporters(tmp_path):
    wav = tmp_path / 'say "hi".wav'
    path = os.path.abspath(wav)
    tsv = rhubarb.write_cues(tmp_path / "a.tsv", CUES, "tsv", wav)
    assert tsv == "0.00\tX\n0.05\tD\n0.27\tB\n0.43\tX\n0.47\tX\n"
    text = rhubarb.write_cues(tmp_path / "a.json", CUES, "json", wav)
    assert text == ('{\n  "metadata": {\n    "soundFile": ' + json.dumps(path) + ',\n'
                    '    "duration": 0.47\n  },\n  "mouthCues": [\n'
                    '    { "start": 0.00, "end": 0.05, "value": "X" },\n'
                    '    { "start": 0.05, "end": 0.27, "value": "D" },\n'
                    '    { "start": 0.27, "end": 0.43, "value": "B" },\n'
                    '    { "start": 0.43, "end": 0.47, "value": "X" }\n  ]\n}\n')
    xml = rhubarb.write_cues(tmp_path / "a.xml", CUES, "xml", wav)
    escaped = path.replace('"', "&quot;")
    assert xml.splitlines()[:5] == ['<?xml version="1.0" encoding="utf-8"?>', "<rhubarbResult>",
                                    "  <metadata>", f"    <soundFile>{escaped}</soundFile>",
                                    "    <duration>0.47</duration>"]
    assert '    <mouthCue start="0.05" end="0.27">D</mouthCue>' in xml.splitlines()
    for fmt in ("tsv", "json", "xml"):
        assert rhubarb.read_cues(tmp_path / f"a.{fmt}") == [(a / 100, b / 100, s)
                                                            for a, b, s in CUES]
    # Moho: frame 1 + int(fps x start), a cue on the frame of the last skipped, the end
    assert rhubarb.write_cues(None, CUES, "dat", wav) == "MohoSwitch1\n1 X\n2 D\n7 B\n11 X\n12 X\n"
    assert rhubarb.write_cues(None, CUES, "dat", wav, dat_frame_rate=30,
                              dat_preston_blair=True) == \
        "MohoSwitch1\n1 rest\n2 AI\n9 etc\n13 rest\n15 rest\n"
    with pytest.raises(ValueError, match="between 24 and 100"):
        rhubarb.write_cues(None, CUES, "dat", wav, dat_frame_rate=12)


# ---------------------------------------------------------------- the shape classifier


def test_the_shape_classifier_learns_shapes_from_windows_and_round_trips(tmp_path):
    rng = np.random.default_rng(0)
    takes, shapes = [], []
    for k in range(10):
        labels = rng.choice(list("ABDX"), size=20).repeat(15)
        centre = {"A": 0.0, "B": 1.0, "D": 2.0, "X": -1.5}
        audio = np.array([[centre[s]] * 4 for s in labels]) + 0.3 * rng.normal(size=(300, 4))
        takes.append(audio)
        shapes.append(labels)
    fs = windows.FrameSet([f"u{k}" for k in range(10)], ["train"] * 10, [np.zeros((300, 1))] * 10,
                          takes, [np.ones(300, bool)] * 10, ["fap52"], ["a00"] * 4,
                          np.zeros(1), np.ones(1), mouth_shapes=shapes)
    est, n = mouth_shapes.train(fs, 5, mouth_shapes.ShapeConfig(hidden=32, alpha=0.1))
    assert n == 10 and est.held_out_accuracy_ > 0.9
    mouth_shapes.save(tmp_path, est, n)
    back = mouth_shapes.load(tmp_path)
    x = mouth_shapes.frame_windows(takes[0], 5)
    assert np.array_equal(back.predict(x), est.predict(x))
    assert (est.predict(x) == shapes[0]).mean() > 0.9
    assert "held-out frame accuracy" in mouth_shapes.describe(tmp_path)
    # without phone alignments: no classifier, and an earlier one is removed
    mouth_shapes.save(tmp_path, None, 0)
    assert mouth_shapes.load(tmp_path) is None and "no classifier" in \
        mouth_shapes.describe(tmp_path)


# ---------------------------------------------------------------- ARKit

CAL = {"rest": {c: 5.0 for c in arkit.FAP_COLUMNS}, "range": {"V": 300.0, "W": 200.0,
                                                              "C": 100.0}}


def _pose(n=1, **d):
    return {c: np.full(n, 5.0 + d.get(c, 0.0)) for c in arkit.FAP_COLUMNS}


def test_the_rest_pose_maps_to_zero_and_a_jaw_opening_to_jaw_open_only():
    rest = arkit.arkit_weights(_pose(), CAL)
    assert max(v.max() for v in rest.values()) < 0.05
    opened = arkit.arkit_weights(_pose(fap52=-150.0, fap57=-130.0, fap58=-130.0), CAL)
    assert opened["JawOpen"][0] == pytest.approx(0.5)
    assert opened["MouthClose"][0] == 0 and opened["MouthPressLeft"][0] == 0
    assert max(v[0] for k, v in opened.items() if k != "JawOpen") < 0.05


def test_mouth_close_needs_an_open_jaw_and_presses_a_closing_of_the_lips():
    closed = arkit.arkit_weights(_pose(fap52=-90.0, fap51=90.0), CAL)   # lips meet, jaw open
    assert closed["JawOpen"][0] == pytest.approx(0.3) and closed["MouthClose"][0] == \
        pytest.approx(0.3)
    pressed = arkit.arkit_weights(_pose(fap55=20.0, fap57=10.0, fap56=20.0, fap58=10.0), CAL)
    assert pressed["MouthPressLeft"][0] == pytest.approx(0.1) and pressed["JawOpen"][0] == 0
    rng = np.random.default_rng(1)
    noisy = arkit.arkit_weights({c: 5.0 + rng.normal(0, 150, 500) for c in arkit.FAP_COLUMNS},
                                CAL)
    assert (noisy["MouthClose"] <= noisy["JawOpen"]).all()
    assert all(((v >= 0) & (v <= 1)).all() for v in noisy.values())
    smile = arkit.arkit_weights(_pose(fap59=50.0, fap53=40.0), CAL)
    assert smile["MouthSmileLeft"][0] == pytest.approx(0.5) and smile["MouthSmileRight"][0] == 0


def test_calibration_takes_each_speakers_rest_and_range():
    rng = np.random.default_rng(2)
    n = 400
    speech = np.r_[np.zeros(100, bool), np.ones(300, bool)]
    vis = np.zeros((n, 2))
    vis[:, 0] = np.where(speech, -rng.uniform(0, 200, n), 0) + 10.0     # fap52 drops in speech
    vis[:, 1] = rng.normal(0, 1, n)
    audio = np.where(speech, 5.0, -5.0)[:, None] + rng.normal(0, 0.1, (n, 1))
    fs = windows.FrameSet(["u1", "u1.aug1"], ["train"] * 2, [vis, vis + 100], [audio, audio],
                          [np.ones(n, bool)] * 2, ["fap52", "fap53"], ["a00"], np.zeros(2),
                          np.ones(2), speakers=["s", "s.aug1"], sources=["u1", "u1"])
    cal = arkit.calibrate(fs)
    assert list(cal["speakers"]) == ["s"]                  # the augmented copy left out
    assert cal["pooled"]["rest"]["fap52"] == pytest.approx(10.0)   # the frames without speech
    assert cal["pooled"]["range"]["V"] == pytest.approx(200, rel=0.02)


def test_live_link_face_csv_loads_as_a_real_captures_loader_reads_it(tmp_path):
    weights = arkit.arkit_weights(_pose(130, fap52=-150.0), CAL)
    assert arkit.write_live_link_csv(tmp_path / "take.csv", weights, 60) == 130
    f = tmp_path / "take.csv"
    curves = pd.read_csv(f).drop(columns=["Timecode", "BlendshapeCount"])    # the loader line
    assert list(curves.columns) == list(arkit.LIVE_LINK_COLUMNS) and len(curves) == 130
    assert curves["JawOpen"].iloc[0] == pytest.approx(0.5) and curves["EyeBlinkLeft"].eq(0).all()
    line = f.read_text().splitlines()[1].split(",")
    assert line[:2] == ["00:00:00:00.000", "61"] and line[2] == "0.0000000000"
    table = pd.read_csv(f, dtype={"Timecode": str})
    assert list(table["Timecode"][[0, 59, 60, 129]]) == ["00:00:00:00.000", "00:00:00:59.000",
                                                        "00:00:01:00.000", "00:00:02:09.000"]


# ---------------------------------------------------------------- the rhubarb command line


def test_rhubarb_command_line_answers_version_and_fails_as_rhubarb_does(tmp_path):
    exe = [sys.executable, "-m", "avmap.app.rhubarb_cli"]
    out = subprocess.run(exe + ["--version"], capture_output=True, text=True)
    assert out.returncode == 0 and f"Rhubarb Lip Sync version {rhubarb.RHUBARB_VERSION}" \
        in out.stdout
    env = {k: v for k, v in os.environ.items() if k != rhubarb_cli.MODELS_ENV}
    res = subprocess.run(exe + ["-f", "json", "--machineReadable", "--extendedShapes", "GHX",
                                "-r", "pocketSphinx", str(tmp_path / "a.wav")],
                         capture_output=True, text=True, env=env)
    lines = [json.loads(line) for line in res.stderr.splitlines()]
    assert res.returncode == 1 and res.stdout == ""
    assert lines[0]["type"] == "start" and lines[-1]["type"] == "failure"
    assert "no model set" in lines[-1]["reason"]


def test_cue_agreement_is_measured_against_the_phone_shapes():
    from avmap.report import mouth_cues

    n = 200
    speech = np.r_[np.zeros(50, bool), np.ones(100, bool), np.zeros(50, bool)]
    truth = np.where(speech, "B", "X")
    audio = np.where(speech, 3.0, -3.0)[:, None] + np.zeros((n, 2))
    fs = windows.FrameSet(["t1"], ["test"], [np.zeros((n, 1))], [audio], [np.ones(n, bool)],
                          ["fap52"], ["a00", "a01"], np.zeros(1), np.ones(1), speakers=["s"],
                          mouth_shapes=[truth])
    preds = pd.DataFrame({"utterance": "t1", "frame": np.arange(n), "method": "m",
                          "fap52": np.where(speech, rhubarb.PROTOTYPES["D"][1], 0.0)})
    table, confusion = mouth_cues.evaluate(fs, preds, "m", None, 5)
    got = table.set_index("source")
    assert list(got.index) == ["faps-synthesised", "faps-recorded", "speech-b"]
    assert got.loc["speech-b", "agreement"] == 1.0 and got.loc["speech-b", "balanced"] == 1.0
    # the synthesised FAPs hold an open mouth where the truth is B: only X agrees
    assert got.loc["faps-synthesised", "agreement"] == pytest.approx(0.5, abs=0.05)
    assert got.loc["faps-synthesised", "balanced"] == pytest.approx(0.5, abs=0.05)
    m = mouth_cues.confusion_matrix(confusion, "test", "faps-synthesised")
    assert m.loc["X", "X"] > 90 and m.loc["B"].sum() == pytest.approx(100.0)   # less a tween


def test_extended_shapes_are_case_insensitive_and_basic_ones_ignored():
    assert rhubarb.target_set("ghx") == rhubarb.target_set("GHX") == set("ABCDEFGHX")
    assert rhubarb.target_set("AGX") == set("ABCDEFGX")
    assert rhubarb.extended_shapes("xagh") == "GHX" and rhubarb.extended_shapes("") == ""
    with pytest.raises(ValueError, match=r"--extendedShapes 'GHZ': Z is not a shape"):
        rhubarb.target_set("GHZ")


def test_rhubarb_command_line_errors_are_failures_as_rhubarb_reports_them(tmp_path):
    """An invalid command line exits 1 with a failure entry (JSON lines with
    --machineReadable); a missing --dialogFile fails; --logFile starts afresh; with
    --machineReadable every stderr line is JSON, a warning of the front end too."""
    log = tmp_path / "rhubarb.log"
    log.write_text("an earlier run\n")
    code = rhubarb_cli.main(["--machineReadable", "--logFile", str(log), "--bogus",
                             str(tmp_path / "a.wav")])
    assert code == 1 and "an earlier run" not in log.read_text()
    missing = rhubarb_cli.main(["--machineReadable", "-d", str(tmp_path / "none.txt"),
                                str(tmp_path / "a.wav")])
    assert missing == 1
    exe = [sys.executable, "-m", "avmap.app.rhubarb_cli"]
    res = subprocess.run(exe + ["--machineReadable", "--bogus", "a.wav"], capture_output=True,
                         text=True)
    lines = [json.loads(line) for line in res.stderr.splitlines()]
    assert res.returncode == 1 and lines[-1]["type"] == "failure"
    assert "--bogus" in lines[-1]["reason"]
    res = subprocess.run(exe + ["-d", str(tmp_path / "none.txt"), "a.wav"],
                         capture_output=True, text=True)
    assert res.returncode == 1 and "none.txt" in res.stderr


def test_machine_readable_warnings_of_the_front_end_are_json(tmp_path, capsys):
    import logging

    args = rhubarb_cli.parser().parse_args(["--machineReadable", "a.wav"])
    sink = rhubarb_cli._Log(args)
    with sink.routing():
        logging.getLogger("avmap.frontend.features").warning("a.wav: truncated WAV")
    err = capsys.readouterr().err.splitlines()
    assert [json.loads(line)["log"] for line in err] == [
        {"level": "Warn", "message": "a.wav: truncated WAV"}]


def test_the_shapes_of_a_long_input_are_classified_a_block_at_a_time(monkeypatch):
    """The shape classifier reads a long input in blocks of frames (here 7): the same shapes
    as all frames at once."""
    rng = np.random.default_rng(1)
    takes = [rng.normal(size=(60, 4)) for _ in range(4)]
    shapes = [rng.choice(list("ABX"), size=60) for _ in range(4)]
    fs = windows.FrameSet([f"u{k}" for k in range(4)], ["train"] * 4, [np.zeros((60, 1))] * 4,
                          takes, [np.ones(60, bool)] * 4, ["fap52"], ["a00"] * 4,
                          np.zeros(1), np.ones(1), mouth_shapes=shapes)
    est, _ = mouth_shapes.train(fs, 5, mouth_shapes.ShapeConfig(hidden=8, alpha=0.1))
    z = rng.normal(size=(50, 4))
    whole = est.predict(mouth_shapes.frame_windows(z, 5))
    monkeypatch.setattr(rhubarb, "BLOCK_FRAMES", 7)
    np.testing.assert_array_equal(rhubarb.classified_shapes(est, z, 5), whole)


def test_rhubarb_reports_progress_as_the_blocks_advance(small_corpus, tmp_path, monkeypatch,
                                                        capsys):
    """Machine-readable progress comes after every block of audio read (1 s blocks here;
    30 s by default) and of frames synthesised, rising to 1."""
    from conftest import toy_model_set
    from avmap.app import modelset
    from avmap.frontend import features

    wav = small_corpus / "wav" / "s001_r1.wav"
    toy_model_set(wav, tmp_path)
    modelset.write_checksums(tmp_path)
    monkeypatch.setattr(features, "BLOCK_S", 1)
    seconds = features.read_wav(wav)[0].size / features.wav_rate(wav)
    assert rhubarb_cli.main(["--machineReadable", "--models", str(tmp_path), "-o",
                             str(tmp_path / "cues.tsv"), str(wav)]) == 0
    events = [json.loads(line) for line in capsys.readouterr().err.splitlines()]
    values = [e["value"] for e in events if e["type"] == "progress"]
    assert len(values) >= int(seconds) + 2 and values == sorted(set(values)), values
    assert values[-1] == 1.0
