"""The phone-shape front end (avmap.frontend.recognition, frontend.phone_features): what
PocketSphinx hears, its shapes as features beside the MFCCs, and where they are refused."""
import numpy as np
import pandas as pd
import pytest

from avmap import corpus
from avmap.frontend import features, frames, phones, recognition
from avmap.synthesis import stream, synthesize
from conftest import process_corpus


def test_shape_frames_are_smoothed_shares_of_the_phones_shapes():
    times = features.frame_times(80)
    out = recognition.shape_frames([(0.0, 0.2, "M"), (0.2, 0.6, "UW")], times)
    assert out.shape == (80, len(recognition.COLUMNS))
    assert np.allclose(out.sum(axis=1), 1.0)
    col = {c: i for i, c in enumerate(recognition.COLUMNS)}
    assert out[10, col["ph_A"]] == pytest.approx(1.0)          # inside /m/: closed
    assert out[40, col["ph_F"]] == pytest.approx(1.0)          # inside /uw/: puckered
    assert out[75, col["ph_X"]] == pytest.approx(1.0)          # after the last phone: idle
    edge = out[19]                                             # /m/ -> /uw/ at 0.2 s
    assert 0 < edge[col["ph_A"]] < 1 and 0 < edge[col["ph_F"]] < 1


def test_pocketsphinx_hears_the_demo_speech_phones(small_corpus):
    row = next(r for r in corpus.read_manifest(small_corpus / "manifest.csv") if r.phones)
    x, rate = features.read_wav(small_corpus / row.wav)
    times = features.frame_times(features.frame_count(len(x), rate))
    heard = recognition.recognise(x, rate)
    assert heard and all(p in phones.ARPABET or p == "sil" for *_, p in heard)
    assert all(a < b for a, b, _ in heard)
    truth = phones.frame_shapes(phones.read_phones(small_corpus / row.phones), times)
    got = phones.frame_shapes(heard, times)
    # the recognised shapes follow the aligned ones far better than the same shapes 0.5 s off
    assert (got == truth).mean() > (got == np.roll(truth, 50)).mean() + 0.15


def test_phone_features_join_the_mfccs_in_the_frame_tables(small_corpus):
    cfg = frames.FrontEndConfig(phone_features="pocketsphinx")
    row, table, qc, _ = process_corpus(small_corpus, cfg)[0]
    assert qc["phone_features"] == "pocketsphinx"
    cols = features.audio_columns("pocketsphinx")
    assert cols[:39] == list(features.FEATURE_COLUMNS) and cols[39:] == list(recognition.COLUMNS)
    shares = table[list(recognition.COLUMNS)].to_numpy()
    assert np.allclose(shares.sum(axis=1), 1.0, atol=1e-5)     # float32 tables
    plain = process_corpus(small_corpus, frames.FrontEndConfig())[0][1]
    assert not set(recognition.COLUMNS) & set(plain.columns)
    assert np.array_equal(plain[list(features.FEATURE_COLUMNS)].to_numpy(),
                          table[list(features.FEATURE_COLUMNS)].to_numpy())


def test_an_unknown_phone_feature_names_the_key():
    with pytest.raises(ValueError, match="frontend.phone_features: 'kaldi'"):
        frames.FrontEndConfig.from_dict({"phone_features": "kaldi"})


def test_a_shape_never_heard_in_training_is_standardised_with_a_floor(tmp_path):
    n = 50
    table = pd.DataFrame({"utterance": "u", "split": "train", "speaker": "s",
                          "frame": np.arange(n), "valid": True, "fap51": np.arange(n, dtype=float),
                          **{c: np.random.default_rng(0).normal(size=n)
                             for c in features.FEATURE_COLUMNS},
                          **{c: 0.0 for c in recognition.COLUMNS}, "source": "u"})
    table["ph_B"] = 1.0
    table.to_parquet(tmp_path / "t.parquet")
    pd.DataFrame([{"utterance": "u", "split": "train", "status": "ok", "deltas": "centred",
                   "speaker": "s", "phone_features": "pocketsphinx", "audio_rate": 16000}]
                 ).to_csv(tmp_path / "qc.csv", index=False)
    _, stats = frames.summarise([tmp_path / "qc.csv"], [tmp_path / "t.parquet"])
    std = dict(zip(stats["columns"], stats["std"]))
    assert stats["phone_features"] == "pocketsphinx"
    assert all(std[c] == recognition.MIN_STD for c in recognition.COLUMNS)


def test_streaming_refuses_models_trained_with_phone_features():
    norm = {"columns": ["fap51"] + features.audio_columns("pocketsphinx"),
            "mean": [0.0] * 49, "std": [1.0] * 49, "phone_features": "pocketsphinx"}
    with pytest.raises(ValueError, match="phone_features: pocketsphinx.*offline"):
        stream.StreamingSynthesizer(None, norm, 16000, synthesize.SynthesisConfig())


def test_what_is_heard_does_not_depend_on_what_was_decoded_before(small_corpus):
    """The decoder is shared within a process: a take must be heard the same whether it is
    the process's first or comes after others (its features would depend on the job's order)."""
    rows = [r for r in corpus.read_manifest(small_corpus / "manifest.csv")][:3]
    takes = [features.read_wav(small_corpus / r.wav) for r in rows]
    recognition.decoder.cache_clear()                      # a fresh decoder, as in a new job
    first = recognition.recognise(*takes[0])
    for x, rate in takes[1:]:
        recognition.recognise(x, rate)
    assert recognition.recognise(*takes[0]) == first
