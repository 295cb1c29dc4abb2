"""Speakers: the demo's voices and faces, the new_speaker split, per-speaker normalisation."""
import numpy as np
import pandas as pd
import pytest

from avmap import corpus
from avmap.demo import generator, speakers
from avmap.evaluation import corpus_stats
from avmap.frontend import features, frames, voice, windows
from conftest import SMALL


def _peak_hz(x, rate):
    spec = np.abs(np.fft.rfft(x * np.hanning(len(x))))
    return np.fft.rfftfreq(len(x), 1 / rate)[spec.argmax()]


def test_vocal_tract_warp_scales_frequencies_and_durations():
    rate = 22050
    t = np.arange(rate) / rate
    x = np.sin(2 * np.pi * 500 * t)
    y = voice.warp_vocal_tract(x, rate, 44100, 1.1)
    assert len(y) == pytest.approx(44100 / 1.1, abs=2)
    assert _peak_hz(y, 44100) == pytest.approx(550, abs=2)


def test_tilt_is_so_many_db_per_octave_and_noise_has_its_snr():
    rate, rng = 16000, np.random.default_rng(0)
    x = rng.normal(size=rate * 4)
    y = voice.tilt(x, rate, -6.0)
    spec = lambda s, f: np.abs(np.fft.rfft(s))[(np.fft.rfftfreq(len(s), 1 / rate) > f * 0.9)
                                                & (np.fft.rfftfreq(len(s), 1 / rate) < f * 1.1)]
    gain = lambda f: 20 * np.log10(np.mean(spec(y, f)) / np.mean(spec(x, f)))
    assert gain(4000) - gain(1000) == pytest.approx(-12.0, abs=0.6)     # two octaves
    speech = np.concatenate([np.zeros(rate), x, np.zeros(rate)])
    noisy = voice.add_noise(speech, rate, 20.0, rng)
    noise = noisy - speech
    assert 10 * np.log10(voice.speech_power(speech, rate) / np.mean(noise ** 2)) == \
        pytest.approx(20.0, abs=0.1)


def test_room_keeps_length_and_level_and_smears_in_time():
    rate, rng = 16000, np.random.default_rng(1)
    click = np.zeros(rate)
    click[100] = 1.0
    wet = voice.reverberate(click, rate, 0.4, rng)
    assert len(wet) == len(click)
    assert np.sqrt(np.mean(wet ** 2)) == pytest.approx(np.sqrt(np.mean(click ** 2)))
    tail = np.sum(wet[102:] ** 2) / np.sum(wet ** 2)
    assert tail == pytest.approx(voice.REVERB_ENERGY / (1 + voice.REVERB_ENERGY), rel=1e-6)
    late = np.sum(wet[100 + int(0.2 * rate):] ** 2) / np.sum(wet[102:] ** 2)
    assert late == pytest.approx(np.exp(-13.8155 * 0.195 / 0.4), rel=0.5)   # 60 dB in RT60


def test_speaker_settings_are_checked():
    with pytest.raises(ValueError, match="unknown corpus.demo.speakers settings"):
        speakers.Speaker.from_dict({"name": "a", "colour": "red"})
    with pytest.raises(ValueError, match="role"):
        speakers.Speaker.from_dict({"name": "a", "role": "guest"})
    with pytest.raises(ValueError, match="same audio twice"):
        speakers.Speaker.from_dict({"name": "a", "variant": "f2"})
    with pytest.raises(ValueError, match="no speaker of role train"):
        generator.DemoConfig.from_dict({"speakers": [{"name": "a", "role": "new"}]})
    with pytest.raises(ValueError, match="unique safe ids"):
        generator.DemoConfig.from_dict({"speakers": [{"name": "a"}, {"name": "a"}]})


def test_lip_styles_differ_by_speaker_and_are_seeded():
    a, b = (speakers.lip_style(speakers.Speaker("x", seed=s), 1) for s in (1, 2))
    again = speakers.lip_style(speakers.Speaker("x", seed=1), 1)
    assert np.array_equal(a.gains, again.gains) and a.lead == again.lead
    assert not np.allclose(a.offsets["open"], b.offsets["open"])
    for style in (a, b):              # everybody's lips meet for /p b m/ and round for /u/
        assert style.offsets["bilabial"][1] == 0.0
        assert (style.offsets["round_close"][[3, 4, 7]] == 0.0).all()


def test_the_speakers_faces_have_their_own_fapu(small_corpus):
    info = __import__("json").loads((small_corpus / "corpus.json").read_text())
    mw = [face["mw_mm"] for face in info["speakers"].values()]
    assert len(set(np.round(mw, 3))) == len(mw) == len(generator.DemoConfig(**SMALL).speakers)


def test_a_take_with_another_face_keeps_its_timing_and_moves_that_face(small_corpus):
    cfg = generator.DemoConfig(**SMALL, long_gap_fraction=0.5)      # small_corpus's settings
    take = next(t for t in generator.plan(cfg) if t.split == "new_speaker")
    truth = np.load(small_corpus / "truth" / f"{take.utterance}.npz")
    trained = next(s.name for s in cfg.speaker_list() if s.role == "train")
    mine, theirs = (generator.face_swapped_faps(cfg, [take.utterance], name, 1)[take.utterance]
                    for name in (take.speaker, trained))
    assert set(mine) == set(theirs) == {f for f in truth.files if f.startswith("fap")}
    for f in mine:        # its own face: the take's truth, bit for bit
        assert np.array_equal(mine[f], truth[f]) and len(theirs[f]) == len(truth[f])
    assert not np.allclose(theirs["fap52"], truth["fap52"])
    assert np.corrcoef(theirs["fap52"], truth["fap52"])[0, 1] > 0.5   # the same speech
    with pytest.raises(ValueError, match="not takes of this demo corpus"):
        generator.face_swapped_faps(cfg, ["zzz"], trained, 1)


def _manifest(tmp_path, rows):
    lines = ["utterance,sentence,repetition,split,c3d,wav,text,speaker"] + rows
    (tmp_path / "m.csv").write_text("\n".join(lines) + "\n")
    return tmp_path / "m.csv"


def test_manifest_speaker_column_and_new_speaker_split(tmp_path):
    base = ["a1,S,1,train,a.c3d,a.wav,x,ann", "a2,S,2,validation,a.c3d,a.wav,x,ann",
            "a3,T,1,test,a.c3d,a.wav,x,ann"]
    rows = corpus.read_manifest(_manifest(tmp_path, base + ["b1,T,1,new_speaker,b.c3d,b.wav,x,"
                                                            "bob"]))
    assert [r.speaker for r in rows] == ["ann"] * 3 + ["bob"]
    assert corpus.evaluated_splits(rows) == ["validation", "test", "new_speaker"]
    with pytest.raises(corpus.ManifestError, match="line 5, column speaker: 'ann' has training"):
        corpus.read_manifest(_manifest(tmp_path, base + ["b1,T,1,new_speaker,b.c3d,b.wav,x,ann"]))
    # no speaker column: one speaker
    (tmp_path / "n.csv").write_text("utterance,sentence,repetition,split,c3d,wav,text\n"
                                    "a1,S,1,train,a,b,x\na2,S,2,validation,a,b,x\na3,T,1,test,a,b,x\n")
    assert {r.speaker for r in corpus.read_manifest(tmp_path / "n.csv")} == {"speaker"}


def test_running_speaker_norm_starts_from_the_prior_and_learns_the_voice():
    rng = np.random.default_rng(0)
    prior = {"mean": [0.0] * 39, "std": [1.0] * 39}
    voice_frames = rng.normal(5.0, 2.0, size=(3000, 39))
    run = features.RunningSpeakerNorm(prior)
    out = np.array([run(f) for f in voice_frames])
    # the estimate after k frames: the prior's frames (mean 0, std 1) and the k heard, pooled
    n0 = features.SPEAKER_PRIOR_FRAMES

    def expected(k):
        heard = voice_frames[:k]
        mean = heard.sum(0) / (n0 + k)
        std = np.sqrt((n0 + (heard ** 2).sum(0)) / (n0 + k) - mean ** 2)
        return (voice_frames[k - 1] - mean) / std

    for k in (1, 10, len(voice_frames)):
        np.testing.assert_allclose(out[k - 1], expected(k), rtol=1e-9)
    assert abs(out[-500:].mean()) < abs(out[:500].mean()) / 3      # it learns the voice


def test_speaker_norm_normalises_each_speaker_by_its_own_audio(tmp_path):
    rng = np.random.default_rng(2)
    tables, qc = [], []
    for k, (spk, split, shift) in enumerate([("ann", "train", 0.0), ("ann", "test", 0.0),
                                             ("bob", "train", 3.0), ("eve", "new_speaker", -4.0)]):
        n = 200
        t = pd.DataFrame({"utterance": f"u{k}", "split": split, "speaker": spk,
                          "frame": np.arange(n), "time": np.arange(n) / 100, "valid": True,
                          "fap51": rng.normal(size=n).astype(np.float32)})
        for c in features.FEATURE_COLUMNS:
            t[c] = (rng.normal(size=n) * 2 + shift).astype(np.float32)
        t.to_parquet(tmp_path / f"b{k}.parquet")
        tables.append(tmp_path / f"b{k}.parquet")
        qc.append({"utterance": f"u{k}", "split": split, "speaker": spk, "status": "ok",
                   "deltas": "centred", "cmvn": "none", "speaker_norm": "meanvar",
                   "audio_rate": 16000})
    pd.DataFrame(qc).to_csv(tmp_path / "qc.csv", index=False)
    _, norm = frames.summarise([tmp_path / "qc.csv"], tables)
    assert sorted(norm["speakers"]) == ["ann", "bob", "eve"]
    ann = np.concatenate([pd.read_parquet(p)[list(features.FEATURE_COLUMNS)].to_numpy(
        np.float64) for p in tables[:2]])          # ann's takes lie in two tables
    expected = features.speaker_statistics(ann)
    for key in ("mean", "std"):
        np.testing.assert_allclose(norm["speakers"]["ann"][key], expected[key], rtol=1e-9)
    fs = windows.load_frames(tables, norm, splits=("test", "new_speaker"))
    assert fs.speakers == ["ann", "eve"]
    for audio in fs.audio:         # each voice centred on its own statistics, shift removed
        assert abs(audio.mean()) < 0.2


def test_cross_speaker_statistic_is_one_when_speakers_are_alike_and_low_when_not():
    rng = np.random.default_rng(4)

    def take(utt, split, spk, mapping):
        n = 400
        a = rng.normal(size=(n, 39)).cumsum(0) * 0.1
        y = np.tanh(a[:, :6] @ mapping)
        t = pd.DataFrame(a.astype(np.float32), columns=list(features.FEATURE_COLUMNS))
        for f, col in enumerate(corpus_stats.FAPS):
            t[col] = y[:, f] + 0.05 * rng.normal(size=n)
        return t.assign(utterance=utt, split=split, speaker=spk, frame=np.arange(n), valid=True)

    shared = rng.normal(size=(6, 6))
    own = {s: rng.normal(size=(6, 6)) for s in "ab"}
    alike = pd.concat([take(f"{s}{k}", split, s, shared) for s in "ab"
                       for k, split in enumerate(["train"] * 4 + ["test"])])
    unlike = pd.concat([take(f"{s}{k}", split, s, own[s]) for s in "ab"
                        for k, split in enumerate(["train"] * 4 + ["test"])])
    faps = list(corpus_stats.FAPS)
    same = corpus_stats.cross_speaker(alike, faps)
    other = corpus_stats.cross_speaker(unlike, faps)
    assert same["xspk_ratio_mean"] > 0.8 and other["xspk_ratio_mean"] < 0.5
    assert same["xspk_own_acc"] > 0.3


def test_the_voice_guard_speaks_only_below_every_training_voice(monkeypatch):
    from types import SimpleNamespace

    from avmap.synthesis import guard

    def emissions(bank, audio):   # two subsets of one audio state each: log N(x; m, I) + c
        return np.stack([-0.5 * ((audio - m) ** 2).sum(1) for m in (0.0, 3.0)], 1)[:, :, None]

    monkeypatch.setattr(guard.subsets, "frame_emissions", emissions)
    rng = np.random.default_rng(0)
    near = [rng.normal(size=(200, 3)) for _ in range(4)]
    far = [rng.normal(size=(200, 3)) + 8.0 for _ in range(2)]
    fs = SimpleNamespace(splits=["train"] * 3 + ["test", "new_speaker", "new_speaker"],
                         audio=near[:3] + [near[3]] + far)
    record = guard.voice_range(None, fs)
    assert record["unlike"] == {"test": 0.0, "new_speaker": 1.0}
    assert guard.warning(guard.voice_score(None, near[3]) + 1.0, record) is None
    line = guard.warning(guard.voice_score(None, far[0]), record)
    assert line.startswith("this voice is unlike every training voice")
    assert guard.warning(-1e9, None) is None            # an older model set: no record


def test_a_warped_filter_bank_hears_a_voice_as_the_unwarped_one_hears_another():
    rate = 16000
    t = np.arange(rate) / rate
    tone = lambda f: np.sin(2 * np.pi * f * t)
    fb1 = features.warped_filterbanks(512, rate, 1.0)
    from python_speech_features.base import get_filterbanks
    np.testing.assert_array_equal(fb1, get_filterbanks(26, 512, rate, 0, rate / 2))
    # a formant at 1.1 x 1500 Hz through warp 1.1 lands in the bands of 1500 Hz unwarped
    high = features.mfcc39(tone(1650), rate, warp=1.1)[:, 1:13].mean(0)
    ref = features.mfcc39(tone(1500), rate)[:, 1:13].mean(0)
    other = features.mfcc39(tone(1650), rate)[:, 1:13].mean(0)
    assert np.linalg.norm(high - ref) < 0.3 * np.linalg.norm(other - ref)


FESTIVAL_VOICES = ("cmu_us_slt_arctic_hts", "ked_diphone", "kal_diphone")


@pytest.mark.parametrize("voice", FESTIVAL_VOICES)
def test_a_festival_voice_speaks_a_take_with_its_phoneme_times(voice):
    """A voice built from a person's recordings: the same bytes twice, every phone one the
    lip model knows, the phones' times inside the speech, the speaking rate followed."""
    from avmap.demo import tts
    from avmap.face import articulation
    if tts.festival_missing(voice):
        pytest.skip(f"{voice}: {tts.festival_missing(voice)}")
    sp = speakers.Speaker(name="x", voice=f"festival:{voice}")
    cfg = generator.DemoConfig(speakers=[dict(name="x", voice=f"festival:{voice}")])
    text = "She sells sea shells by the sea shore."
    take = lambda: generator.synthesize_take(text, cfg, np.random.default_rng(0), False,
                                             speaker=sp)
    a, b = take(), take()
    assert np.array_equal(a["audio"], b["audio"]) and a["phonemes"] == b["phonemes"]
    names = [p for p, _ in a["phonemes"]]
    assert set(names) <= set(tts.FESTIVAL_TO_ESPEAK.values()), names
    assert {"S", "s", "b"} <= set(names)                       # sh, s, b of the text
    assert {articulation.phoneme_class(p) for p in names} >= {"bilabial", "postalveolar",
                                                             "coronal", "spread"}
    times = [t for _, t in a["phonemes"]]
    assert times == sorted(times) and times[-1] < len(a["audio"]) / cfg.audio_rate
    fast = tts.engine(f"festival:{voice}").synthesize(text, words_per_minute=220)
    slow = tts.engine(f"festival:{voice}").synthesize(text, words_per_minute=130)
    assert len(slow.audio) / slow.rate > 1.3 * len(fast.audio) / fast.rate


def test_a_speaker_whose_voice_is_not_installed_is_left_out_and_named():
    cfg = generator.DemoConfig(speakers=[
        *[dict(d) for d in speakers.DEFAULT_SPEAKERS],
        dict(name="zed", role="new", voice="festival:no_such_voice")])
    assert "zed" not in {s.name for s in cfg.speaker_list()}
    from avmap.demo import tts
    assert cfg.speakers_left_out() == {"zed": tts.missing("festival:no_such_voice")}
    assert "Festival" in cfg.speakers_left_out()["zed"] or "festival" in \
        cfg.speakers_left_out()["zed"]
    assert not any(t.speaker == "zed" for t in generator.plan(cfg))
    only = generator.DemoConfig(speakers=[dict(name="zed", voice="festival:no_such_voice")])
    with pytest.raises(ValueError, match="no speaker of role train; zed left out"):
        only.speaker_list()
    with pytest.raises(ValueError, match="Festival voice .* has no variant"):
        speakers.Speaker.from_dict(dict(name="y", voice="festival:kal_diphone", variant="f1"))
