"""The hybrid: held-out ridge residuals, the precision calibration, the Gaussian fusion, fitting
and its safe storage."""
import numpy as np
import pytest

from avmap import baselines, fhmm, hybrid, inversion, synthesis, windows
from test_fhmm import draw
from test_inversion import toy_hybrid


def test_ridge_held_out_residual_variance_recovers_the_noise_of_a_known_linear_map():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(4000, 6))
    noise = np.array([0.1, 0.5, 1.0])
    y = x @ rng.normal(size=(6, 3)) + noise * rng.normal(size=(4000, 3))
    m = baselines.UtteranceRidge(alphas=(1e-3, 1.0, 1e3)).fit(x, y, np.arange(4000) // 200)
    np.testing.assert_allclose(m.residual_var_, noise ** 2, rtol=0.1)
    assert m.cv_mse_[np.argmin(m.cv_mse_)] == pytest.approx(m.residual_var_.mean())


def test_calibration_finds_how_much_too_sure_the_precisions_are():
    rng = np.random.default_rng(1)
    prec = rng.uniform(1, 10, (5000, 13, 2))
    sure = np.array([0.25, 1.0])             # true error variance = 1 / (sure * prec)
    errors = rng.normal(size=prec.shape) / np.sqrt(sure * prec)
    np.testing.assert_allclose(hybrid.calibration(prec, errors), sure, rtol=0.03)


def test_fusion_is_the_product_of_the_two_gaussians():
    h = toy_hybrid(3, 2)
    rng = np.random.default_rng(2)
    audio = rng.normal(size=(20, 3))
    mean, prec = rng.normal(size=(8, 13, 2)), rng.uniform(1, 5, (8, 13, 2))
    fused, total = h.fuse(mean, prec, audio)
    r = h.prior(audio)
    x = np.linspace(-15, 15, 30001)                # the product's mode on a grid, one coordinate
    for n, t, d in [(0, 0, 0), (5, 6, 1), (7, 12, 0)]:
        logp = -0.5 * h.trust[d] * prec[n, t, d] * (x - mean[n, t, d]) ** 2 \
            - 0.5 * h.precision[t, d] * (x - r[n, t, d]) ** 2
        assert fused[n, t, d] == pytest.approx(x[np.argmax(logp)], abs=1e-3)
        assert total[n, t, d] == pytest.approx(h.trust[d] * prec[n, t, d] + h.precision[t, d])
    # the prior is the ridge map of each flattened audio window
    np.testing.assert_allclose(r[3].ravel(), audio[3:16].ravel() @ h.coef + h.intercept)


def test_fit_save_load_and_a_mismatched_model_set(tmp_path):
    rng = np.random.default_rng(3)
    audio, visual, _ = draw(120, rng)
    bank = inversion.ModelBank.from_models(
        {0: fhmm.FusedHMM(n_iter=5, random_state=0).fit(audio, visual)})
    # utterances of 40 frames cut from the generated windows' frames
    a, v = audio.reshape(-1, 3), visual.reshape(-1, 2)
    fs = windows.FrameSet([f"u{i}" for i in range(6)], ["train"] * 6,
                          [v[i * 40:(i + 1) * 40] for i in range(6)],
                          [a[i * 40:(i + 1) * 40] for i in range(6)],
                          [np.ones(40, bool)] * 6, ["fap51", "fap52"], ["a0", "a1", "a2"],
                          np.zeros(2), np.ones(2))
    h = hybrid.fit(fs, bank, synthesis.SynthesisConfig(), (1.0, 100.0), 13, max_utterances=3)
    assert h.coef.shape == (39, 26) and h.precision.shape == (13, 2)
    assert np.all(h.trust > 0) and np.all(np.isfinite(h.trust))
    path = h.save(tmp_path)
    back = hybrid.Hybrid.load(path, 13, 3, 2)
    for key in ("coef", "intercept", "precision", "trust"):
        np.testing.assert_array_equal(getattr(back, key), getattr(h, key))
    with pytest.raises(ValueError, match="hybrid.npz: coef has shape"):
        hybrid.Hybrid.load(path, 13, 4, 2)
