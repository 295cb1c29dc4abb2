"""The demo corpus generator: files, determinism, and a lip model that behaves like speech."""
import filecmp

import c3d
import ezc3d
import numpy as np
import pytest
from scipy.io import wavfile

from avmap import corpus
from avmap.demo import generator
from avmap.face import articulation
from avmap.frontend import mocap
from conftest import SMALL, truth_meta


def _rows(root):
    return corpus.read_manifest(root / "manifest.csv")


def test_manifest_and_splits(small_corpus):
    rows = _rows(small_corpus)
    assert [r.utterance for r in rows] == generator.utterance_ids(generator.DemoConfig(**SMALL))
    splits = [r.split for r in rows]
    assert splits.count("train") == 2 * 2 and splits.count("validation") == 2
    # every training speaker reads the test sentence, and so does every new speaker
    speakers = generator.DemoConfig(**SMALL).speaker_list()
    assert splits.count("test") == sum(s.role == "train" for s in speakers) == 3
    assert splits.count("new_speaker") == sum(s.role == "new" for s in speakers) == 2
    trained = {r.speaker for r in rows if r.split == "train"}
    assert trained == {s.name for s in speakers if s.role == "train"}
    assert not trained & {r.speaker for r in rows if r.split == "new_speaker"}
    for r in rows:
        assert (small_corpus / r.c3d).exists() and (small_corpus / r.wav).exists()
        assert r.text.endswith(".")
    # validation is the last repetition of a training sentence, test sentences are new
    train_texts = {r.text for r in rows if r.split == "train"}
    assert {r.text for r in rows if r.split == "validation"} == train_texts
    assert not {r.text for r in rows if r.split in ("test", "new_speaker")} & train_texts


def test_c3d_reads_the_same_with_c3d_and_ezc3d(small_corpus):
    for r in _rows(small_corpus):
        path = small_corpus / r.c3d
        with open(path, "rb") as h:
            reader = c3d.Reader(h)
            labels = [s.strip() for s in reader.point_labels]
            rate = reader.point_rate
            raw = np.stack([p for _, p, _ in reader.read_frames()])
        e = ezc3d.c3d(str(path))
        assert labels == [s.strip() for s in e["parameters"]["POINT"]["LABELS"]["value"]]
        assert rate == pytest.approx(e["parameters"]["POINT"]["RATE"]["value"][0])
        pts = e["data"]["points"][:3].transpose(2, 1, 0)  # (F, M, 3)
        assert pts.shape == raw[:, :, :3].shape
        missing_c3d = raw[:, :, 3] < 0
        missing_ez = np.isnan(pts).any(axis=2)
        assert missing_c3d.any()
        np.testing.assert_array_equal(missing_c3d, missing_ez)
        np.testing.assert_allclose(raw[~missing_c3d][:, :3], pts[~missing_ez], rtol=0, atol=1e-3)
        assert len(labels) == 50


def test_wav_is_what_the_manifest_says_and_lengths_agree(small_corpus):
    for r in _rows(small_corpus):
        rate, audio = wavfile.read(small_corpus / r.wav)
        assert rate == 44100 and audio.dtype == np.int16 and audio.ndim == 1
        m = mocap.read_c3d(small_corpus / r.c3d)
        assert abs(len(audio) / rate - m.points.shape[0] / m.rate) <= 1.0 / m.rate


def test_same_seed_same_bytes_other_seed_other_corpus(small_corpus, tmp_path):
    cfg = generator.DemoConfig(**SMALL, long_gap_fraction=0.5)
    generator.generate(tmp_path / "again", cfg)
    for sub in ("c3d", "wav", "truth"):
        names = sorted(p.name for p in (small_corpus / sub).iterdir())
        match, mismatch, errors = filecmp.cmpfiles(small_corpus / sub, tmp_path / "again" / sub,
                                                   names, shallow=False)
        assert not mismatch and not errors, (sub, mismatch, errors)
    assert filecmp.cmp(small_corpus / "manifest.csv", tmp_path / "again" / "manifest.csv",
                       shallow=False)
    cfg.seed = 8
    generator.generate(tmp_path / "other", cfg)
    assert not filecmp.cmp(small_corpus / "c3d" / "s001_r1.c3d",
                           tmp_path / "other" / "c3d" / "s001_r1.c3d", shallow=False)
    assert _rows(small_corpus)[0].text != _rows(tmp_path / "other")[0].text


def _segments_and_params(root):
    """(phoneme, acoustic start, end, params at 100 fps, times) for every utterance."""
    for r in _rows(root):
        meta = truth_meta(root, r.utterance)
        truth = np.load(root / "truth" / f"{r.utterance}.npz")
        ph = meta["phonemes"]
        for (name, t0), (_, t1) in zip(ph, ph[1:]):
            yield name, t0, t1, truth["params"], truth["times"], meta


def test_lips_close_on_bilabials_round_on_rounded_open_on_open(small_corpus):
    up, lo, sp, pr = (articulation.PARAMS.index(p)
                      for p in ("upper", "lower", "spread_l", "protrusion"))
    closed, opened, rounded = [], [], []
    for name, t0, t1, params, times, meta in _segments_and_params(small_corpus):
        # the articulatory gesture of a segment precedes its sound by the lead
        inside = (times >= t0 - max(meta["leads_s"])) & (times < t1)
        aperture = params[:, up] + params[:, lo]
        if not inside.any():
            continue
        cls = articulation.phoneme_class(name)
        if cls == "bilabial":
            closed.append(aperture[inside].min())
        elif cls == "open":
            opened.append(aperture[inside].max())
        elif cls in ("round_close", "round_mid"):
            rounded.append((params[inside, sp].min(), params[inside, pr].max()))
    assert len(closed) >= 3 and len(opened) >= 3 and len(rounded) >= 3
    assert np.median(closed) < 0.5, closed          # lips meet (aperture in mm)
    assert np.median(opened) > 6.0, opened          # open vowels open the mouth
    rounded = np.array(rounded)
    assert np.median(rounded[:, 0]) < -2.0 and np.median(rounded[:, 1]) > 2.0, rounded


def test_lip_movement_leads_the_acoustic_onset(small_corpus):
    leads = []
    for r in _rows(small_corpus):
        meta = truth_meta(small_corpus, r.utterance)
        truth = np.load(small_corpus / "truth" / f"{r.utterance}.npz")
        onset = next(t for name, t in meta["phonemes"]
                     if articulation.phoneme_class(name) != "neutral")
        moving = np.abs(truth["params"]).max(axis=1) > 0.5  # mm
        leads.append(onset - truth["times"][np.argmax(moving)])
    # lips start moving tens of milliseconds before the sound
    assert 0.02 <= np.median(leads) <= 0.2, leads
    assert min(leads) > 0.0


def test_gap_and_spike_counts_match_what_was_asked(small_corpus):
    cfg = generator.DemoConfig(**SMALL, long_gap_fraction=0.5)
    rows = _rows(small_corpus)
    n_long = 0
    for r in rows:
        meta = truth_meta(small_corpus, r.utterance)
        m = mocap.read_c3d(small_corpus / r.c3d)
        found = sorted((m.labels[j], s, n) for j in range(len(m.labels))
                       for s, n in mocap.runs(~m.valid[:, j]))
        asked = sorted((g["marker"], g["start"], g["length"]) for g in meta["gaps"])
        assert found == asked
        n_long += len(meta["gaps"]) - cfg.gaps_per_file
        spikes = mocap.detect_spikes(m.points, m.valid, m.rate, threshold_mm=5.0)
        found = sorted((m.labels[j], s, n) for j in range(len(m.labels))
                       for s, n in mocap.runs(spikes[:, j]))
        asked = sorted((g["marker"], g["start"], g["length"]) for g in meta["spikes"])
        assert found == asked and len(asked) == cfg.spikes_per_file
    assert n_long == round(cfg.long_gap_fraction * len(rows))


GOOD_ROWS = [("a1", "DP-01", "1", "train"), ("a2", "DP-01", "2", "validation"),
             ("b1", "DP-02", "1", "test")]


def _write(tmp_path, rows, extra=""):
    lines = ["utterance,sentence,repetition,split,c3d,wav,text,offset_s"]
    lines += [f"{u},{s},{r},{sp},c3d/{u}.c3d,wav/{u}.wav,hello,0.0" for u, s, r, sp in rows]
    path = tmp_path / "manifest.csv"
    path.write_text("\n".join(lines) + "\n" + extra)
    return path


def test_manifest_accepts_string_sentence_ids(tmp_path):
    rows = corpus.read_manifest(_write(tmp_path, GOOD_ROWS))
    assert [r.sentence for r in rows] == ["DP-01", "DP-01", "DP-02"]


@pytest.mark.parametrize("line, message", [
    ("c1,S,one,train,c3d/c1.c3d,wav/c1.wav,x,0", "line 5, column repetition: 'one' is not an integer"),
    ("c1,S,1,train,c3d/c1.c3d,wav/c1.wav,x,soon", "line 5, column offset_s: 'soon' is not a number"),
    ("c1,S,1,train,c3d/c1.c3d,wav/c1.wav,x,nan", "line 5, column offset_s: 'nan' is not finite"),
    ("../c1,S,1,train,c3d/c1.c3d,wav/c1.wav,x,0", "line 5, column utterance: '../c1' is not a safe id"),
    (",S,1,train,c3d/c1.c3d,wav/c1.wav,x,0", "line 5, column utterance: '' is not a safe id"),
    ("c1,S,1,train,../../etc/c1.c3d,wav/c1.wav,x,0", "line 5, column c3d: '../../etc/c1.c3d' is not"),
    ("c1,S,1,train,c3d/c1.c3d,/tmp/c1.wav,x,0", "line 5, column wav: '/tmp/c1.wav' is not"),
    ("a1,S,1,train,c3d/c1.c3d,wav/c1.wav,x,0", "line 5, column utterance: 'a1' is already the id of line 2"),
    ("c1,S,1,dev,c3d/c1.c3d,wav/c1.wav,x,0", "line 5, column split: 'dev' is not one of"),
])
def test_manifest_errors_name_file_line_and_column(tmp_path, line, message):
    path = _write(tmp_path, GOOD_ROWS, line + "\n")
    with pytest.raises(corpus.ManifestError) as err:
        corpus.read_manifest(path)
    assert str(path) in str(err.value) and message in str(err.value)


def test_a_short_row_names_its_line_and_missing_cells(tmp_path):
    path = _write(tmp_path, GOOD_ROWS, "s999_r1,9,1,train\n")
    with pytest.raises(corpus.ManifestError, match=r"line 5: 4 cells, 8 columns: no c3d, wav, "
                                                   r"text, offset_s"):
        corpus.read_manifest(path)


def test_a_spreadsheet_utf8_manifest_with_a_bom_is_read(tmp_path):
    path = _write(tmp_path, GOOD_ROWS)
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    assert [r.utterance for r in corpus.read_manifest(path)] == ["a1", "a2", "b1"]


def test_a_manifest_not_in_utf8_names_the_line(tmp_path):
    path = _write(tmp_path, GOOD_ROWS)
    lines = path.read_bytes().split(b"\n")
    lines[2] = lines[2].replace(b"hello", "h\xe9llo".encode("latin-1"))
    path.write_bytes(b"\n".join(lines))
    with pytest.raises(corpus.ManifestError, match=r"line 3: byte 0xe9 is not UTF-8"):
        corpus.read_manifest(path)


@pytest.mark.parametrize("rows, split", [(GOOD_ROWS[:2], "test"), (GOOD_ROWS[1:], "train"),
                                         ([], "train")])
def test_manifest_without_a_split_is_refused_at_once(tmp_path, rows, split):
    with pytest.raises(corpus.ManifestError, match=f"no {split} take"):
        corpus.read_manifest(_write(tmp_path, rows))


def test_front_end_batches_keep_the_order_and_share_the_work():
    # 40 training takes first (each with 2 augmented copies: 8 units), then 60 others (1)
    takes = [(f"t{i:03d}", "train" if i < 40 else "test") for i in range(100)]
    batches = corpus.front_end_batches(takes, per_job=64, augment=2)
    assert list(batches) == ["b0000", "b0001"]
    assert sum(batches.values(), []) == [u for u, _ in takes]       # corpus order, each once
    unit = 1 + 2 * corpus.COPY_COST
    work = [sum(unit if int(u[1:]) < 40 else 1 for u in b) for b in batches.values()]
    assert abs(work[0] - work[1]) <= unit                            # 190 / 190 units
    assert len(corpus.front_end_batches(takes, per_job=64)["b0000"]) == 50   # no copies: by count
    assert len(corpus.front_end_batches(takes[:3], per_job=1)) == 3
    assert corpus.front_end_batches([], per_job=8) == {}
