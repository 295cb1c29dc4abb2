"""The Whisper base front end (frontend.audio: whisper-base): log-mel, weights, chunked states."""
from pathlib import Path

import numpy as np
import pytest

from avmap.frontend import encoders, features, whisper

DATA = Path(__file__).parent / "data"


def _signal(seconds: float, rate: int = 16000) -> np.ndarray:
    """A deterministic voiced-like test signal: a 220 Hz tone with a 3 Hz envelope and a chirp."""
    t = np.arange(int(seconds * rate)) / rate
    return (0.3 * np.sin(2 * np.pi * 220 * t) * (1 + np.sin(2 * np.pi * 3 * t))
            + 0.05 * np.sin(2 * np.pi * 3100 * (t % 1.0) ** 2)).astype(np.float32)


def test_log_mel_matches_faster_whisper():
    """tests/data/whisper_logmel_1s.npy is faster-whisper 1.2.1's
    ``FeatureExtractor(feature_size=80)(x, padding=0)`` of :func:`_signal` (1 s)."""
    ref = np.load(DATA / "whisper_logmel_1s.npy", allow_pickle=False)
    mine = whisper.log_mel(_signal(1.0))
    assert mine.shape == ref.shape == (80, 100)
    np.testing.assert_allclose(mine, ref, atol=1e-5)


def test_mel_filters_rise_linearly_then_logarithmically_to_8_khz():
    fb = whisper.mel_filters()
    assert fb.shape == (80, 201)
    f = np.linspace(0, 8000, 201)
    peaks = f[fb.argmax(1)]
    assert np.all(np.diff(peaks) >= 0) and peaks[0] < 60 and peaks[-1] > 7000
    # below 1 kHz the mel scale is linear: the first filters' peaks are equally spaced
    assert np.ptp(np.diff(peaks[:8])) <= 40.0 + 1e-9


def test_missing_weights_are_named(tmp_path):
    with pytest.raises(whisper.EncoderError, match=r"model\.bin: missing"):
        whisper.weight_files(tmp_path)


def test_altered_weights_are_refused(tmp_path):
    (tmp_path / "model.bin").write_bytes(b"not whisper")
    (tmp_path / "config.json").write_text("{}")
    (tmp_path / "vocabulary.txt").write_text("a\n")
    with pytest.raises(whisper.EncoderError, match=r"model\.bin has SHA-256 .* not one of"):
        whisper.weight_files(tmp_path)


def test_installed_weights_are_a_known_file():
    files = whisper.weight_files()
    assert files["sha256"] in whisper.KNOWN
    assert len(files["model.bin"]) > 100_000_000


def test_states_cover_the_take_and_keep_the_chunk_nearest_their_time():
    x = _signal(7.3)
    s, t = whisper.states(x)
    assert s.shape == (int(np.ceil(len(x) / 320)), whisper.STATE_DIM)
    assert s.dtype == np.float32 and np.isfinite(s).all()
    np.testing.assert_allclose(t, np.arange(len(s)) * 0.02)
    # the first 3 s come from the first chunk (0-4 s): the same as encoding those 4 s alone
    first, _ = whisper.states(x[:64000])
    n = int(3.0 / 0.02)
    # float32 through six transformer layers: a chunk encoded alone or in a batch differs by
    # rounding (6e-5 seen on AVX2 and on CT2_FORCE_CPU_ISA=GENERIC; states reach ~24)
    np.testing.assert_allclose(s[:n], first[:n], rtol=1e-4, atol=5e-4)
    # states after 3 s come from the next chunk (2-6 s), which hears other context
    assert np.abs(s[n + 5] - first[n + 5]).max() > 1e-3


def test_basis_and_features_at_the_pipelines_frames():
    x = _signal(3.0)
    s, _ = whisper.states(x)
    basis = whisper.fit_basis([s, s[::-1] * 0.5], 8, whisper.load()[1])
    comp = np.asarray(basis["components"])
    np.testing.assert_allclose(np.linalg.norm(comp, axis=1), 1.0, rtol=1e-6)
    feats = features.utterance_features(x, 16000, audio=whisper.NAME, basis=basis)
    assert feats.shape == (features.frame_count(len(x), 16000), 9)
    np.testing.assert_allclose(feats[:, 0], features.mfcc39(x, 16000)[:, 0])
    with pytest.raises(ValueError, match="filter-bank option of the MFCCs"):
        features.utterance_features(x, 16000, warp=1.1, audio=whisper.NAME, basis=basis)


def test_a_damaged_basis_is_refused_naming_the_field():
    good = {"encoder": whisper.NAME, "mean": [0.0] * 512, "components": [[0.0] * 512] * 4}
    whisper.check_basis(good)
    with pytest.raises(ValueError, match="NaN or infinity"):
        whisper.check_basis({**good, "mean": [float("nan")] * 512})
    with pytest.raises(ValueError, match=r"components \(4, 3\)"):
        whisper.check_basis({**good, "components": [[0.0] * 3] * 4})
    with pytest.raises(ValueError, match="no whisper-base basis"):
        whisper.check_basis({**good, "encoder": "other"})


def test_registry_columns_and_streaming_refusal():
    assert encoders.get("mfcc").columns() == list(features.FEATURE_COLUMNS)
    both = features.audio_columns("none", f"mfcc+{whisper.NAME}", 8)
    assert both == list(features.FEATURE_COLUMNS) + [f"w{i:02d}" for i in range(8)]
    cols = features.audio_columns("none", whisper.NAME)
    assert cols[0] == "a00" and cols[1:] == [f"w{i:02d}" for i in range(whisper.DIMS)]
    with pytest.raises(ValueError, match="frontend.audio: 'hubert' is not one of"):
        encoders.get("hubert")
    from avmap.synthesis import stream, synthesize
    norm = {"columns": ["fap51"] + cols, "mean": [0.0] * (1 + len(cols)),
            "std": [1.0] * (1 + len(cols)), "audio": whisper.NAME, "audio_rate": 16000}
    with pytest.raises(ValueError, match="whisper-base front end.*offline"):
        stream.StreamingSynthesizer(None, norm, 16000, synthesize.SynthesisConfig())


def test_frame_table_of_a_take_with_the_encoder(small_corpus, tmp_path):
    """Training takes through the front end with the encoder: its basis from their audio,
    its columns beside the FAPs at the MFCC front end's frames, with the same log energy and
    lips; an augmented copy's columns differ from its original's."""
    from avmap import corpus
    from avmap.frontend import frames

    rows = [r for r in corpus.read_manifest(small_corpus / "manifest.csv")
            if r.split == "train"][:2]
    cfg = frames.FrontEndConfig.from_dict({"audio": whisper.NAME, "augment": 1})
    basis = frames.encoder_basis(rows, small_corpus, cfg)
    assert basis["takes"] == 2 and len(basis["components"]) == whisper.DIMS
    enc, qc = frames.process_batch(rows, small_corpus, cfg, basis=basis)
    mfcc, _ = frames.process_batch(rows, small_corpus, frames.FrontEndConfig.from_dict(
        {"augment": 1}))
    assert (qc["status"] == "ok").all() and (qc["audio"] == whisper.NAME).all()
    cols = features.audio_columns("none", whisper.NAME)
    assert set(cols) <= set(enc.columns) and "a01" not in enc.columns
    assert len(enc) == len(mfcc)
    np.testing.assert_array_equal(enc["fap52"], mfcc["fap52"])
    np.testing.assert_array_equal(enc["a00"][~enc.utterance.str.contains("aug")],
                                  mfcc["a00"][~mfcc.utterance.str.contains("aug")])
    orig = enc[enc.utterance == rows[0].utterance][cols[1:]].to_numpy()
    copy = enc[enc.utterance == f"{rows[0].utterance}.aug1"][cols[1:]].to_numpy()
    assert orig.shape == copy.shape and np.abs(orig - copy).mean() > 0.1 * np.abs(orig).mean()
    qc.to_csv(tmp_path / "qc.csv", index=False)
    enc.to_parquet(tmp_path / "t.parquet", index=False)
    paths = [tmp_path / "qc.csv"], [tmp_path / "t.parquet"]
    _, stats = frames.summarise(*paths, basis)
    assert stats["audio"] == whisper.NAME and stats["columns"][-len(cols):] == cols
    assert stats["encoder"]["sha256"] in whisper.KNOWN
    with pytest.raises(ValueError, match="basis is needed"):
        frames.summarise(*paths)

