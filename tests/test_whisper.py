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


def test_sliding_states_do_not_depend_on_how_the_audio_arrives():
    """The sliding chunking gives the same states pushed in pieces of any size as for the whole
    take, one hop of states per 80 ms, and a hop's states hear no audio after its end."""
    x = _signal(2.3)
    s, t = whisper.sliding_states(x)
    hop = whisper.LIVE_HOP_S
    assert s.shape == (int(np.ceil(len(x) / (hop * 16000))) * round(hop / 0.02), 512)
    np.testing.assert_allclose(t, np.arange(len(s)) * 0.02)
    live, got, i = whisper.SlidingStates(), [], 0
    rng = np.random.default_rng(0)
    while i < len(x):
        n = int(rng.integers(1, 3000))
        got.append(live.push(x[i:i + n]))
        i += n
    got.append(live.flush())
    # chunks encoded alone or in a batch round differently in float32 (see the test above)
    np.testing.assert_allclose(np.concatenate(got), s, rtol=1e-4, atol=5e-4)
    # the hops complete within the first 1.2 s: the same states without the audio after it
    first, _ = whisper.sliding_states(x[:int(1.2 * 16000)])
    n = int(round(1.2 / hop)) * round(hop / 0.02)
    np.testing.assert_allclose(first[:n], s[:n], rtol=1e-4, atol=5e-4)
    assert np.abs(first[n - 1] - whisper.states(x)[0][n - 1]).max() > 1e-2   # not centred


def test_live_front_end_streams_its_offline_features():
    x = _signal(2.3)
    s, _ = whisper.sliding_states(x)
    basis = whisper.fit_basis([s, s[::-1] * 0.5], 8, whisper.load()[1], "sliding")
    for audio in (f"{whisper.NAME}-live", f"mfcc+{whisper.NAME}-live"):
        offline = features.utterance_features(x, 16000, audio=audio, basis=basis)
        live, got, i = features.StreamingAudio(16000, "centred", audio, basis), [], 0
        rng = np.random.default_rng(1)
        while i < len(x):
            n = int(rng.integers(1, 3000))
            got += live.push(x[i:i + n])
            i += n
        got += live.flush()
        assert np.array(got).shape == offline.shape
        np.testing.assert_allclose(np.array(got), offline, rtol=1e-4, atol=5e-3)
    with pytest.raises(ValueError, match="fitted on states of the sliding chunking"):
        features.utterance_features(x, 16000, audio=whisper.NAME, basis=basis)
    with pytest.raises(ValueError, match="hears 16000 Hz audio, not 22050"):
        features.StreamingAudio(22050, "centred", f"{whisper.NAME}-live", basis)


def test_live_encoder_stream_keeps_its_stated_delay():
    """A synthesiser of a model set that hears whisper-base-live: each frame leaves once the
    audio up to its time stamp plus the stated delay (6 frames and the encoder's hop and
    state, 160 ms) has arrived, and the slowest frame needs all of it."""
    from avmap.frontend import windows
    from avmap.model import fhmm
    from avmap.model.bank import ModelBank
    from avmap.synthesis import methods, stream, synthesize

    audio = f"{whisper.NAME}-live"
    x = _signal(3.0)
    s, _ = whisper.sliding_states(x)
    basis = whisper.fit_basis([s], 4, whisper.load()[1], "sliding")
    feats = features.utterance_features(x, 16000, audio=audio, basis=basis)
    mean, std = feats.mean(0), feats.std(0)
    z = (feats - mean) / std
    c = windows.valid_centres(np.ones(len(z), bool))
    visual = np.cumsum(np.random.default_rng(0).normal(size=(len(z), 2)), 0) * 0.1
    bank = ModelBank.from_models({0: fhmm.FusedHMM(n_iter=3, random_state=0).fit(
        windows.stack(z, c, 13), windows.stack(visual, c, 13))})
    cols = features.audio_columns("none", audio, 4)
    norm = {"columns": ["fap51", "fap52"] + cols, "mean": [0.0, 0.0] + mean.tolist(),
            "std": [1.0, 1.0] + std.tolist(), "audio": audio, "audio_rate": 16000,
            "encoder": basis}
    synth = stream.StreamingSynthesizer(bank, norm, 16000, synthesize.SynthesisConfig(),
                                        "fhmmi-causal")
    assert synth.delay_ms == pytest.approx(160.0) == methods.delay_ms(6, "centred", audio)
    waits = []
    for end in range(160, len(x) + 1, 160):            # 10 ms of audio at a time
        for t, _ in synth.push(x[end - 160:end]):
            waits.append(end / 16000 - features.frame_times(t + 1)[-1])
    assert len(waits) > 200
    assert max(waits) <= synth.delay_ms / 1000 + 1e-9
    assert max(waits) > synth.delay_ms / 1000 - 0.0101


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

