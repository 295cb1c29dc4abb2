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
    reg = h.regression
    rng = np.random.default_rng(2)
    audio = rng.normal(size=(20, 3))
    mean, prec = rng.normal(size=(8, 13, 2)), rng.uniform(1, 5, (8, 13, 2))
    fused, total = h.fuse(mean, prec, audio)
    r = reg.prior(audio)
    x = np.linspace(-15, 15, 30001)                # the product's mode on a grid, one coordinate
    for n, t, d in [(0, 0, 0), (5, 6, 1), (7, 12, 0)]:
        logp = -0.5 * h.trust[d] * prec[n, t, d] * (x - mean[n, t, d]) ** 2 \
            - 0.5 * reg.precision[t, d] * (x - r[n, t, d]) ** 2
        assert fused[n, t, d] == pytest.approx(x[np.argmax(logp)], abs=1e-3)
        assert total[n, t, d] == pytest.approx(h.trust[d] * prec[n, t, d] + reg.precision[t, d])
    # the prior is the ridge map of each flattened audio window
    np.testing.assert_allclose(r[3].ravel(), audio[3:16].ravel() @ reg.coef + reg.intercept)


def test_window_ridge_shares_the_baseline_ridge_and_the_gmm_targets(tmp_path):
    """baselines.fit's window ridge: its centre columns are the ridge baseline's fit when the
    penalty is the same, and the GMM-MLPG targets are the window's centre with its deltas."""
    rng = np.random.default_rng(4)
    audio, visual, _ = draw(120, rng)
    a, v = audio.reshape(-1, 3), visual.reshape(-1, 2)
    fs = windows.FrameSet([f"u{i}" for i in range(6)], ["train"] * 6,
                          [v[i * 40:(i + 1) * 40] for i in range(6)],
                          [a[i * 40:(i + 1) * 40] for i in range(6)],
                          [np.ones(40, bool)] * 6, ["fap51", "fap52"], ["a0", "a1", "a2"],
                          np.zeros(2), np.ones(2))
    cfg = baselines.BaselineConfig(ridge_alphas=(10.0,), gmm_components=2, gmm_pca_dims=4)
    fitted, window = baselines.fit(fs, cfg, 13)
    np.testing.assert_allclose(window.coef_[:, 12:14], fitted["ridge"].coef_, atol=1e-12)
    x, yv, groups = baselines.training_pairs(fs, 13)
    direct = baselines.UtteranceRidge((10.0,)).fit(x, yv, groups)
    np.testing.assert_allclose(window.coef_, direct.coef_, atol=1e-12)
    np.testing.assert_allclose(window.residual_var_, direct.residual_var_, rtol=1e-10)
    dyn = baselines.dynamic_targets(yv, 13)
    c = windows.valid_centres(fs.valid[0], 13)[0]
    row = fs.visual[0]
    np.testing.assert_allclose(dyn[0], np.concatenate(
        [row[c], (row[c + 1] - row[c - 1]) / 2, row[c + 1] - 2 * row[c] + row[c - 1]]))
    # stored safely and checked against the model set's shapes
    reg = hybrid.WindowRegression.from_ridge(window, 13)
    h = hybrid.Hybrid(reg, np.array([0.5, 0.7]))
    path = h.save(tmp_path)
    back = hybrid.Hybrid.load(path, 13, 3, 2)
    np.testing.assert_array_equal(back.regression.coef, reg.coef)
    np.testing.assert_array_equal(back.trust, h.trust)
    with pytest.raises(ValueError, match="hybrid.npz: coef has shape"):
        hybrid.Hybrid.load(path, 13, 4, 2)
    reg.save(tmp_path / "r.npz")
    with pytest.raises(ValueError, match="r.npz: coef has shape"):
        hybrid.WindowRegression.load(tmp_path / "r.npz", 13, 3, 3)


def test_calibration_on_training_utterances():
    rng = np.random.default_rng(3)
    audio, visual, _ = draw(120, rng)
    bank = inversion.ModelBank.from_models(
        {0: fhmm.FusedHMM(n_iter=5, random_state=0).fit(audio, visual)})
    a, v = audio.reshape(-1, 3), visual.reshape(-1, 2)
    fs = windows.FrameSet([f"u{i}" for i in range(6)], ["train"] * 6,
                          [v[i * 40:(i + 1) * 40] for i in range(6)],
                          [a[i * 40:(i + 1) * 40] for i in range(6)],
                          [np.ones(40, bool)] * 6, ["fap51", "fap52"], ["a0", "a1", "a2"],
                          np.zeros(2), np.ones(2))
    cfg = synthesis.SynthesisConfig()
    trust = hybrid.calibrate(bank, fs, cfg, 13, max_utterances=3)
    # the same figure by hand on utterances 0, 2, 4
    prec, err = [], []
    for i in (0, 2, 4):
        c = windows.valid_centres(fs.valid[i], 13)
        m, p = synthesis.method_windows(bank, _emis(bank, fs.audio[i]), cfg,
                                        "fhmmi-soft-middle", 13)
        prec.append(p[c])
        err.append(m[c] - windows.stack(fs.visual[i], c, 13))
    np.testing.assert_allclose(trust, 1 / (np.concatenate(prec) * np.concatenate(err) ** 2
                                           ).mean(axis=(0, 1)))
    assert np.all(trust > 0)


def _emis(bank, audio):
    from avmap import subsets
    return subsets.frame_emissions(bank, windows.pad_edges(audio, 6))
