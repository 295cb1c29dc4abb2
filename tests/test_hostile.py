"""Hostile inputs: damaged model files, bad JSON and CSV, class counts the data cannot fill,
symbolic links in a corpus. Each gets a one-line error naming the file (or the setting), or
works as a user expects."""
import shutil

import numpy as np
import pandas as pd
import pytest

from avmap import corpus
from avmap.app import modelset
from avmap.frontend import frames, windows
from avmap.model import clustering
from avmap.output import render
from avmap.synthesis import hybrid

NORM = {"columns": ["fap51", "fap52", "a00", "a01", "a02"], "mean": [0.0] * 5,
        "std": [1.0] * 5}


def test_invalid_json_in_a_model_set_names_the_file_line_and_column(tmp_path):
    modelset.write_manifest(tmp_path, {}, {}, 13, NORM)
    text = (tmp_path / "manifest.json").read_text()
    (tmp_path / "manifest.json").write_text(text.replace(":", ";", 1))
    with pytest.raises(ValueError, match=r"manifest\.json: invalid JSON at line \d+, column \d+"):
        modelset.open_model_set(tmp_path, verify=False)


def test_an_unknown_default_method_is_an_error_naming_synthesis_json(tmp_path):
    modelset.write_manifest(tmp_path, {}, {}, 13, NORM)
    modelset.write_synthesis(tmp_path, {}, "fhmmi-bogus", "fhmmi-middle")
    with pytest.raises(ValueError, match=r"synthesis\.json: unknown method 'fhmmi-bogus'"):
        modelset.open_model_set(tmp_path, verify=False)


def test_checksums_catch_a_changed_truncated_or_missing_file(tmp_path):
    modelset.write_manifest(tmp_path, {}, {}, 13, NORM)
    modelset.write_synthesis(tmp_path, {}, "fhmmi-middle", "fhmmi-middle")
    hybrid.Hybrid.random(3, 2).save(tmp_path)
    modelset.write_checksums(tmp_path)
    modelset.verify_checksums(tmp_path)                  # intact: no error
    saved = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    for name in ("manifest.json", "synthesis.json", "hybrid.npz", "hybrid.json"):
        data = bytearray(saved[name])
        data[len(data) // 2] ^= 0x01                    # one bit of one byte
        (tmp_path / name).write_bytes(bytes(data))
        with pytest.raises(ValueError, match=rf"{name}: contents differ from checksums\.json"):
            modelset.open_model_set(tmp_path)
        (tmp_path / name).write_bytes(saved[name][:-1])
        with pytest.raises(ValueError, match=rf"{name}: \d+ bytes, checksums\.json says"):
            modelset.open_model_set(tmp_path)
        (tmp_path / name).unlink()
        with pytest.raises(ValueError, match=rf"{name}: missing"):
            modelset.open_model_set(tmp_path)
        (tmp_path / name).write_bytes(saved[name])
    (tmp_path / "checksums.json").unlink()
    with pytest.raises(ValueError, match=r"checksums\.json: missing"):
        modelset.open_model_set(tmp_path)


def test_a_nan_in_the_hybrid_is_refused_naming_file_and_array(tmp_path):
    path = hybrid.Hybrid.random(3, 2).save(tmp_path)
    assert hybrid.Hybrid.load(path, 13, 3, 2).trust.shape == (2,)
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["weights0"][3, 1] = np.nan
    np.savez(path, **arrays)
    with pytest.raises(ValueError, match=r"hybrid\.npz: weights0 holds NaN or infinite"):
        hybrid.Hybrid.load(path, 13, 3, 2)
    (tmp_path / "hybrid.npz").write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(ValueError, match=r"hybrid\.npz: not a readable \.npz file"):
        hybrid.Hybrid.load(path, 13, 3, 2)


def test_text_in_a_fap_column_names_the_file_column_and_row(tmp_path):
    path = tmp_path / "faps.csv"
    pd.DataFrame({"frame": [0, 1, 2], "time": [0.0125, 0.0225, 0.0325],
                  "fap51": ["1.0", "abc", "2.0"]}).to_csv(path, index=False)
    with pytest.raises(ValueError, match=r"faps\.csv: column fap51, data row 2: 'abc' is not a"):
        render.load_tracks(path)


def _frame_set(n_utterances: int, length: int, valid_run: int | None = None):
    rng = np.random.default_rng(0)
    valid = np.ones(length, bool)
    if valid_run is not None:
        valid[valid_run::valid_run + 1] = False          # runs of valid_run frames
    return windows.FrameSet([f"u{i}" for i in range(n_utterances)], ["train"] * n_utterances,
                            [rng.normal(size=(length, 2)) for _ in range(n_utterances)],
                            [rng.normal(size=(length, 3)) for _ in range(n_utterances)],
                            [valid] * n_utterances, ["fap51", "fap52"], ["a00", "a01", "a02"],
                            np.zeros(2), np.ones(2))


def test_class_counts_the_data_cannot_fill_are_refused_before_any_work():
    fs = _frame_set(2, 112)                              # 2 x 100 windows of 13 frames
    cfg = clustering.ClusteringConfig(n_pass1=8, n_pass2=3, n_audio=2, min_windows=20)
    with pytest.raises(ValueError, match=r"n_pass1 \+ n_pass2 = 11: the training data give "
                                         r"200 windows, enough for at most 10 classes"):
        clustering.visual_classes(fs, cfg)
    with pytest.raises(ValueError, match=r"n_audio = 12: .* at most 10 sub-classes"):
        clustering.visual_classes(fs, clustering.ClusteringConfig(
            n_pass1=5, n_pass2=5, n_audio=12, min_windows=20))
    with pytest.raises(ValueError, match=r"clustering.window = 13: no training take has that "
                                         r"many consecutive valid frames \(the longest run is "
                                         r"9\); the largest odd window that fits is 9"):
        clustering.visual_classes(_frame_set(2, 112, valid_run=9), cfg)
    table, qc = clustering.visual_classes(fs, clustering.ClusteringConfig(
        n_pass1=5, n_pass2=5, n_audio=2, min_windows=20))
    assert qc["windows"] == 200 and len(table) == 200


def test_symbolic_links_inside_a_corpus_are_followed_and_dotdot_refused(small_corpus, tmp_path):
    shared = tmp_path / "shared_storage"                 # the data lives elsewhere
    shutil.copytree(small_corpus / "c3d", shared / "c3d")
    shutil.copytree(small_corpus / "wav", shared / "wav")
    root = tmp_path / "corpus"
    root.mkdir()
    (root / "c3d").symlink_to(shared / "c3d")
    (root / "wav").symlink_to(shared / "wav")
    shutil.copy(small_corpus / "manifest.csv", root / "manifest.csv")
    rows = corpus.read_manifest(root / "manifest.csv")
    r = rows[0]
    table, qc = frames.process_utterance(r.utterance, r.split, root / r.c3d, root / r.wav,
                                         frames.FrontEndConfig())
    assert qc["status"] == "ok" and len(table) > 100
    text = (root / "manifest.csv").read_text().replace(f"c3d/{r.utterance}.c3d",
                                                       f"../outside/{r.utterance}.c3d", 1)
    (root / "manifest.csv").write_text(text)
    with pytest.raises(corpus.ManifestError, match=r"line 2, column c3d: '../outside/.*' is "
                                                   r"not a path inside the corpus folder"):
        corpus.read_manifest(root / "manifest.csv")


def test_silence_is_measured_in_dbfs():
    from avmap.frontend import features
    rate = 16000
    assert features.peak_dbfs(np.zeros(rate), rate) == -np.inf
    noise = np.random.default_rng(0).normal(0, 1e-4, rate)       # -80 dBFS
    assert features.peak_dbfs(noise, rate) < features.SILENCE_DBFS
    tone = 0.1 * np.sin(2 * np.pi * 200 * np.arange(rate) / rate)  # -23 dBFS
    assert features.peak_dbfs(tone, rate) == pytest.approx(-23.0, abs=0.1)


@pytest.mark.parametrize("field, index, value, message", [
    ("std", 3, 0.0, r"manifest\.json: norm std of a01 is 0.0, not a positive number"),
    ("std", 0, float("nan"), r"manifest\.json: norm std of fap51 is nan, not a positive number"),
    ("std", 4, float("nan"), r"manifest\.json: norm std of a02 is nan, not a positive number"),
    ("mean", 2, float("inf"), r"manifest\.json: norm mean of a00 is inf, not a finite number"),
    ("mean", None, None, r"manifest\.json: norm has 5 columns but 4 mean"),
])
def test_every_number_of_the_normalisation_is_checked_on_load(tmp_path, field, index, value,
                                                               message):
    norm = {k: list(v) for k, v in NORM.items()}
    if index is None:
        norm[field] = norm[field][:-1]
    else:
        norm[field][index] = value
    modelset.write_manifest(tmp_path, {}, {}, 13, norm)
    with pytest.raises(ValueError, match=message):
        modelset.open_model_set(tmp_path, verify=False)


def test_a_nan_in_the_mouth_shape_classifier_is_refused_naming_the_array(tmp_path):
    from avmap.model import mouth_shapes

    rng = np.random.default_rng(0)
    arrays = {"w0": rng.normal(size=(6, 4)), "b0": np.zeros(4), "w1": rng.normal(size=(4, 3)),
              "b1": np.zeros(3), "classes": np.array(list("ABC"))}
    np.savez(tmp_path / mouth_shapes.FILE, **arrays)
    assert mouth_shapes.load(tmp_path).predict(rng.normal(size=(2, 6))).shape == (2,)
    arrays["w0"][1, 2] = np.nan
    np.savez(tmp_path / mouth_shapes.FILE, **arrays)
    with pytest.raises(ValueError, match=r"mouth_shapes\.npz: w0 holds NaN or infinite"):
        mouth_shapes.load(tmp_path)
    arrays["w0"], arrays["w1"] = rng.normal(size=(6, 4)), rng.normal(size=(5, 3))
    np.savez(tmp_path / mouth_shapes.FILE, **arrays)
    with pytest.raises(ValueError, match=r"mouth_shapes\.npz: w1 has shape \(5, 3\), the "
                                         r"model set needs \(4, 3\)"):
        mouth_shapes.load(tmp_path)


@pytest.mark.parametrize("where, value, message", [
    (("range", "V"), float("nan"), r"arkit\.json: pooled range V is nan, not a positive"),
    (("range", "W"), 0.0, r"arkit\.json: pooled range W is 0.0, not a positive"),
    (("rest", "fap52"), float("inf"), r"arkit\.json: pooled rest fap52 is inf, not a finite"),
    (("range", "C"), None, r"arkit\.json: pooled range lacks C"),
])
def test_every_number_of_the_arkit_calibration_is_checked_on_load(tmp_path, where, value,
                                                                 message):
    from avmap.output import arkit

    pooled = {"rest": {f"fap{n}": -1.0 for n in range(51, 61)},
              "range": {"V": 700.0, "W": 380.0, "C": 600.0}}
    arkit.save(tmp_path, {"speakers": {}, "pooled": pooled})
    assert arkit.load(tmp_path) == pooled
    if value is None:
        del pooled[where[0]][where[1]]
    else:
        pooled[where[0]][where[1]] = value
    arkit.save(tmp_path, {"speakers": {}, "pooled": pooled})
    with pytest.raises(ValueError, match=message):
        arkit.load(tmp_path)
