"""Streaming synthesis equals offline synthesis of the same audio; frames leave on time."""
import numpy as np
import pytest

from avmap.frontend import features, windows
from avmap.model import fhmm
from avmap.model.bank import ModelBank
from avmap.synthesis import hybrid, methods as registry, stream, synthesize, trajectory
from conftest import float32_tolerance

FAPS = [f"fap{n}" for n in range(51, 54)]


@pytest.fixture(scope="module", params=features.DELTAS)
def setup(small_corpus, request):
    x, rate = features.read_wav(small_corpus / "wav" / "s001_r1.wav")
    feats = features.mfcc39(x, rate, request.param)
    mean, std = feats.mean(axis=0), feats.std(axis=0)
    z = (feats - mean) / std
    rng = np.random.default_rng(0)
    visual = np.cumsum(rng.normal(size=(len(z), 3)), axis=0) * 0.1
    c = windows.valid_centres(np.ones(len(z), bool))
    aw, vw = windows.stack(z, c, 13), windows.stack(visual, c, 13)
    models = {s: fhmm.FusedHMM(n_iter=5, random_state=s).fit(aw[s::3], vw[s::3])
              for s in range(3)}
    norm = {"columns": FAPS + list(features.FEATURE_COLUMNS),
            "mean": [1.0, 2.0, 3.0] + mean.tolist(), "std": [2.0, 2.0, 2.0] + std.tolist(),
            "deltas": request.param,
            "visual_dynamics": {"delta_var": dict(zip(FAPS, [0.01, 0.02, 0.04])),
                                "delta2_var": dict(zip(FAPS, [0.005, 0.01, 0.02]))}}
    return ModelBank.from_models(models), norm, x, rate, z


@pytest.mark.parametrize("method", registry.STREAMABLE)
def test_streaming_equals_offline(setup, method):
    bank, norm, x, rate, z = setup
    cfg = synthesize.SynthesisConfig()
    hyb = hybrid.Hybrid.random(z.shape[1], len(FAPS))
    dyn = trajectory.dynamics(norm, FAPS)
    offline = synthesize.synthesize_all(bank, z, cfg, dynamics=dyn, hybrid=hyb,
                                        which=[method])[method] * 2.0 + [1.0, 2.0, 3.0]
    synth = stream.StreamingSynthesizer(bank, norm, rate, cfg, method, hybrid=hyb)
    rng = np.random.default_rng(1)
    got, i = [], 0
    while i < len(x):
        n = int(rng.integers(1, 3000))          # chunks of any size, down to one sample
        got += synth.push(x[i:i + n])
        i += n
    got += synth.flush()
    assert [t for t, _ in got] == list(range(len(offline)))
    # the hybrid's MLP runs in float32: one window's product rounds unlike a whole utterance's
    atol = float32_tolerance(offline, z.shape[1] * 13) if registry.get(method).needs_regression \
        else 1e-8
    np.testing.assert_allclose(np.stack([v for _, v in got]), offline, rtol=0, atol=atol)
    whole = stream.StreamingSynthesizer(bank, norm, rate, cfg, method, hybrid=hyb)
    at_once = whole.push(x) + whole.flush()     # many more frames than its buffers hold
    np.testing.assert_array_equal(np.stack([v for _, v in at_once]),
                                  np.stack([v for _, v in got]))


def test_frames_leave_as_soon_as_the_lookahead_allows(setup):
    bank, norm, x, rate, _ = setup
    synth = stream.StreamingSynthesizer(bank, norm, rate, synthesize.SynthesisConfig(),
                                        "fhmmi-causal")
    step, win = synth.hop_samples, synth.window_samples
    ahead = 6 + features.feature_lookahead(norm["deltas"])      # 10 or 6 frames
    assert synth.delay_ms == pytest.approx({"centred": 112.5, "causal": 72.5}[norm["deltas"]])
    emitted = 0
    for k in range(60):                          # push exactly one 10 ms hop at a time
        start = 0 if k == 0 else win + (k - 1) * step
        end = win + k * step
        emitted += len(synth.push(x[start:end]))
        # the audio of frames 0..k is in: frame t is out once t + ahead <= k
        assert emitted == max(0, k - ahead + 1)


def test_audio_at_another_rate_than_the_models_is_refused(setup):
    bank, norm, x, rate, _ = setup
    with pytest.raises(ValueError, match="trained on 16000 Hz"):
        stream.StreamingSynthesizer(bank, {**norm, "audio_rate": 16000}, rate,
                                    synthesize.SynthesisConfig())
    y, new = features.to_rate(x, rate, 16000)
    assert new == 16000 and abs(len(y) - len(x) * 16000 / rate) <= 1
    assert features.to_rate(x, rate, None)[1] == rate


@pytest.mark.parametrize("deltas", features.DELTAS)
def test_streaming_features_equal_the_offline_features(small_corpus, deltas):
    x, rate = features.read_wav(small_corpus / "wav" / "s001_r1.wav")
    offline = features.mfcc39(x, rate, deltas)
    sf = features.StreamingFeatures(rate, deltas)
    rng = np.random.default_rng(2)
    got, i = [], 0
    while i < len(x):
        n = int(rng.integers(1, 3000))
        got += sf.push(x[i:i + n])
        i += n
    got += sf.flush()
    np.testing.assert_allclose(np.array(got), offline, rtol=0, atol=1e-9)
