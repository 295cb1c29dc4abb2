"""The hybrid: held-out residuals of the window ridge and MLP, the trust calibration, the
Gaussian fusion, fitting and safe storage."""
import numpy as np
import pandas as pd
import pytest

from avmap.frontend import windows
from avmap.model import fhmm, network, training
from avmap.model.bank import ModelBank
from avmap.synthesis import assembly, baselines, hybrid, synthesize, trajectory
from test_fhmm import draw
from test_inversion import bank_and_data  # noqa: F401 (a fixture)


def _utterances(audio, visual) -> windows.FrameSet:
    """Six training utterances of 40 frames cut from generated windows' frames."""
    a, v = audio.reshape(-1, 3), visual.reshape(-1, 2)
    return windows.FrameSet([f"u{i}" for i in range(6)], ["train"] * 6,
                            [v[i * 40:(i + 1) * 40] for i in range(6)],
                            [a[i * 40:(i + 1) * 40] for i in range(6)],
                            [np.ones(40, bool)] * 6, ["fap51", "fap52"], ["a0", "a1", "a2"],
                            np.zeros(2), np.ones(2))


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
    h = hybrid.Hybrid.random(3, 2)
    reg = h.regression
    rng = np.random.default_rng(2)
    audio = rng.normal(size=(20, 3))
    mean, prec = rng.normal(size=(8, 13, 2)), rng.uniform(1, 5, (8, 13, 2))
    r = reg.prior(audio)
    fused, total = h.fuse(mean, prec, r)
    x = np.linspace(-15, 15, 30001)                # the product's mode on a grid, one coordinate
    for n, t, d in [(0, 0, 0), (5, 6, 1), (7, 12, 0)]:
        logp = -0.5 * h.trust[d] * prec[n, t, d] * (x - mean[n, t, d]) ** 2 \
            - 0.5 * reg.precision[t, d] * (x - r[n, t, d]) ** 2
        assert fused[n, t, d] == pytest.approx(x[np.argmax(logp)], abs=1e-3)
        assert total[n, t, d] == pytest.approx(h.trust[d] * prec[n, t, d] + reg.precision[t, d])
    # the prior is the network's map of each flattened audio window
    (w0, b0), (w1, b1) = reg.layers
    np.testing.assert_allclose(r[3].ravel(), np.maximum(audio[3:16].ravel() @ w0 + b0, 0) @ w1
                               + b1, rtol=1e-5, atol=1e-6)    # the MLP runs in float32


def test_window_ridge_shares_the_baseline_ridge_and_the_gmm_targets(tmp_path):
    """baselines.fit's window ridge: its centre columns are the ridge baseline's fit when the
    penalty is the same, and the GMM-MLPG targets are the window's centre with its deltas."""
    rng = np.random.default_rng(4)
    audio, visual, _ = draw(120, rng)
    fs = _utterances(audio, visual)
    cfg = baselines.BaselineConfig(ridge_alphas=(10.0,), gmm_components=2, gmm_pca_dims=4,
                                   mlp_hidden=4, mlp_alphas=(1.0,), mlp_pca_dims=6)
    fitted, experts = baselines.fit(fs, cfg, 13)
    window = experts["ridge"]
    np.testing.assert_allclose(window.coef_[:, 12:14], fitted["ridge"].coef_, atol=1e-12)
    x, visual, centres, groups = baselines.training_pairs(fs, 13)
    yv = np.concatenate([windows.stack(v, windows.valid_centres(ok, 13), 13).reshape(-1, 26)
                         for v, ok in zip(fs.visual, fs.valid)])
    np.testing.assert_array_equal(baselines.visual_windows(visual, centres, 13), yv)
    direct = baselines.UtteranceRidge((10.0,)).fit(x, yv, groups)
    np.testing.assert_allclose(window.coef_, direct.coef_, atol=1e-12)
    np.testing.assert_allclose(window.residual_var_, direct.residual_var_, rtol=1e-10)
    dyn = baselines.dynamic_targets(visual, centres)
    c = windows.valid_centres(fs.valid[1], 13)[0]          # the second utterance's first
    row = fs.visual[1]
    np.testing.assert_allclose(dyn[len(windows.valid_centres(fs.valid[0], 13))], np.concatenate(
        [row[c], (row[c + 1] - row[c - 1]) / 2, row[c + 1] - 2 * row[c] + row[c - 1]]))
    # the mlp baseline is the window MLP's centre frame
    np.testing.assert_array_equal(fitted["mlp"].predict(x[:5]),
                                  experts["mlp"].predict(x[:5])[:, 12:14])
    # stored safely and checked against the model set's shapes, for either expert
    for name, model in experts.items():
        reg = hybrid.WindowRegression.from_fitted(model, 13)
        assert reg.kind == name
        h = hybrid.Hybrid(reg, np.array([0.5, 0.7]), np.array([[100.0, 90.0], [400.0, 300.0]]),
                          np.array([[80.0, 70.0], [300.0, 200.0]]))
        path = h.save(tmp_path)
        back = hybrid.Hybrid.load(path, 13, 3, 2)
        np.testing.assert_array_equal(back.regression.prior(audio[0]), reg.prior(audio[0]))
        np.testing.assert_array_equal(back.trust, h.trust)
        np.testing.assert_array_equal(back.delta_precision, h.delta_precision)
        np.testing.assert_array_equal(back.expert_delta_precision, h.expert_delta_precision)
        with pytest.raises(ValueError, match="hybrid.npz: weights0 has shape"):
            hybrid.Hybrid.load(path, 13, 4, 2)
        reg.save(tmp_path / f"{name}.npz")
        with pytest.raises(ValueError, match=f"{name}.npz: .* has shape"):
            hybrid.WindowRegression.load(tmp_path / f"{name}.npz", 13, 3, 3)
    np.savez(tmp_path / "other.npz", precision=np.ones((13, 2)))
    with pytest.raises(ValueError, match="other.npz: no weights0"):
        hybrid.WindowRegression.load(tmp_path / "other.npz", 13, 3, 2)
    # a hybrid.npz of an older format (ridge coef / intercept, no expert deltas) says what to
    # rerun
    np.savez(tmp_path / "old.npz", coef=np.ones((39, 26)), intercept=np.ones(26),
             precision=np.ones((13, 2)), alpha=1.0, trust=np.ones(2),
             delta_precision=np.ones((2, 2)))
    with pytest.raises(ValueError, match="old.npz: an older format without expert_delta_precision"):
        hybrid.Hybrid.load(tmp_path / "old.npz", 13, 3, 2)
    with pytest.raises(ValueError, match="an older format, a ridge's coef / intercept: rerun"):
        hybrid.WindowRegression.load(tmp_path / "old.npz", 13, 3, 2)


def test_window_mlp_learns_a_nonlinear_map_and_measures_its_error_on_held_out_utterances():
    rng = np.random.default_rng(5)
    x = rng.normal(size=(6000, 8))
    noise = np.array([0.1, 0.3])
    clean = np.stack([np.abs(x[:, 0] + x[:, 1]), np.maximum(x[:, 2], 0) - x[:, 3]], axis=1)
    y = clean + noise * rng.normal(size=clean.shape)
    groups = np.arange(6000) // 300                           # 20 utterances
    mlp = baselines.WindowMLP(hidden=32, alphas=(1e-4, 10.0), pca_dims=8, max_epochs=80,
                              batch_size=64).fit(x, y, groups)
    ridge = baselines.UtteranceRidge().fit(x, y, groups)
    held = network.folds(groups) == 0
    err = ((mlp.predict(x[held]) - y[held]) ** 2).mean(axis=0)
    np.testing.assert_allclose(mlp.residual_var_, err, rtol=1e-4)   # float32 training
    # near the noise floor, where a linear map of this nonlinear one stays well above it
    assert np.all(mlp.residual_var_ < 1.3 * noise ** 2) and mlp.alpha_ == 1e-4
    assert np.all(ridge.residual_var_ > 1.8 * noise ** 2)
    assert mlp.n_epochs_ < 80                                  # early stopping ended it
    # deterministic: the same fit twice
    again = baselines.WindowMLP(hidden=32, alphas=(1e-4, 10.0), pca_dims=8, max_epochs=80,
                                batch_size=64).fit(x, lambda rows: y[rows], groups)
    np.testing.assert_array_equal(again.layers_[1][0], mlp.layers_[1][0])


def test_calibration_on_training_utterances():
    rng = np.random.default_rng(3)
    audio, visual, _ = draw(120, rng)
    bank = ModelBank.from_models(
        {0: fhmm.FusedHMM(n_iter=5, random_state=0).fit(audio, visual)})
    fs = _utterances(audio, visual)
    fs.valid[2] = fs.valid[2].copy()
    fs.valid[2][10] = False                       # frames 9-11 lose their deltas
    cfg = synthesize.SynthesisConfig()
    reg = hybrid.Hybrid.random(3, 2).regression
    h = hybrid.calibrate(bank, fs, cfg, reg, 13, max_utterances=3)
    # the same figures by hand on utterances 0, 2, 4
    prec, err, e1, e2 = [], [], [], []
    for i in (0, 2, 4):
        c = windows.valid_centres(fs.valid[i], 13)
        padded = windows.pad_edges(fs.audio[i], 6)
        m, p = synthesize.window_sources(bank, padded, cfg, 13, ("soft",))["soft"]
        prec.append(p[c])
        err.append(m[c] - windows.stack(fs.visual[i], c, 13))
        fused = (h.trust * p * m + reg.precision * reg.prior(padded)) / (h.trust * p +
                                                                         reg.precision)
        for t in range(1, 39):
            if fs.valid[i][t - 1:t + 2].all():
                x = fs.visual[i]
                # frame t's delta from each window covering it at an inner position
                d1 = [0.5 * (fused[t + j, 7 - j] - fused[t + j, 5 - j])
                      for j in range(-5, 6) if 0 <= t + j < 40]
                d2 = [fused[t + j, 7 - j] - 2 * fused[t + j, 6 - j] + fused[t + j, 5 - j]
                      for j in range(-5, 6) if 0 <= t + j < 40]
                e1.append(np.mean(d1, axis=0) - 0.5 * (x[t + 1] - x[t - 1]))
                e2.append(np.mean(d2, axis=0) - (x[t + 1] - 2 * x[t] + x[t - 1]))
    np.testing.assert_allclose(h.trust, 1 / (np.concatenate(prec) * np.concatenate(err) ** 2
                                             ).mean(axis=(0, 1)))
    np.testing.assert_allclose(h.delta_precision, [1 / np.mean(np.square(e1), axis=0),
                                                   1 / np.mean(np.square(e2), axis=0)])
    assert len(e1) == 3 * 38 - 3 and np.all(h.trust > 0)


def test_expert_methods_assemble_the_regressions_windows_alone(bank_and_data):
    """expert-*: the hybrid's regression without the FHMM, assembled like the hybrid."""
    _, bank, rng = bank_and_data
    audio = rng.normal(size=(60, 3))
    dyn = np.array([[4.0, 3.0], [1.0, 1.0]])
    h = hybrid.Hybrid.random(3, 2)
    out = synthesize.synthesize_all(bank, audio, synthesize.SynthesisConfig(methods="all"),
                                   dynamics=dyn, hybrid=h)
    prior = h.regression.prior(windows.pad_edges(audio, 6))
    prec = np.broadcast_to(h.regression.precision, prior.shape)
    np.testing.assert_allclose(out["expert-causal"], assembly.assemble(prior, "causal"))
    np.testing.assert_allclose(out["expert-overlap-add"], assembly.assemble(prior, "overlap-add"))
    np.testing.assert_allclose(out["expert-trajectory"], trajectory.offline(
        prior, prec, dyn, h.expert_delta_precision), atol=1e-12)
    assert not np.allclose(out["expert-causal"], out["fhmmi-hybrid-causal"])


def _two_subsets(fs: windows.FrameSet):
    """Assignments of two subsets over ``fs``'s frames 6..33: subset 0 every take's, subset 1
    only take u1's (the augmented copy of u0, the same source)."""
    rows = [(u, c, 0) for u in fs.utterances for c in range(6, 34, 2)]
    rows += [("u1", c, 1) for c in range(7, 34, 2)]
    a = pd.DataFrame(rows, columns=["utterance", "frame", "subset"])
    return a.assign(visual_class=a["subset"], audio_class=0, **{"pass": 1})


def test_the_held_out_bank_trains_without_the_held_out_takes_or_their_copies():
    rng = np.random.default_rng(5)
    audio, visual, _ = draw(120, rng)
    fs = _utterances(audio, visual)
    fs.sources = ["u0", "u0", "u2", "u3", "u4", "u5"]      # u1: an augmented copy of u0
    assignments = _two_subsets(fs)
    cfg = training.FhmmConfig(n_iter=3, n_segmental=1)
    held, bank = training.held_out_bank(fs, assignments, cfg, 13, n_folds=2)
    np.testing.assert_array_equal(held, [0, 1, 3, 5])       # fold 0: u0 with its copy u1
    # subset 1 learnt only from u1, a copy of a held-out take: missing from the bank
    assert list(bank.subsets) == [0]
    # subset 0: the model trained on the other takes' windows alone
    outside = assignments[(assignments["subset"] == 0)
                          & assignments["utterance"].isin(["u2", "u4"])]
    model = cfg.estimator(0).fit(*training.subset_windows(fs, outside, 13))
    np.testing.assert_array_equal(bank.a_means[0], ModelBank.from_models({0: model}).a_means[0])


def test_a_held_out_calibration_inverts_only_the_held_out_takes_with_the_held_out_bank():
    rng = np.random.default_rng(6)
    audio, visual, _ = draw(120, rng)
    fs = _utterances(audio, visual)
    assignments, fhmm_cfg = _two_subsets(fs), training.FhmmConfig(n_iter=3, n_segmental=1)
    cfg = synthesize.SynthesisConfig(hybrid_folds=3, hybrid_calibration=6)
    reg = hybrid.Hybrid.random(3, 2).regression
    full = ModelBank.from_models({0: fhmm.FusedHMM(n_iter=3, random_state=0).fit(
        audio, visual)})
    h, how = hybrid.held_out_calibration(full, fs, cfg, reg, assignments, fhmm_cfg, 13)
    held, bank = training.held_out_bank(fs, assignments, fhmm_cfg, 13, n_folds=3)
    assert how.startswith("held out: 2 takes") and list(held) == [0, 3]
    prec, err = [], []
    for i in held:
        c = windows.valid_centres(fs.valid[i], 13)
        *_, p, e = hybrid.soft_errors(bank, fs.audio[i], fs.visual[i], c, cfg, 13)
        prec.append(p)
        err.append(e)
    np.testing.assert_allclose(h.trust, hybrid.calibration(np.concatenate(prec),
                                                           np.concatenate(err)))
    # in-sample: with hybrid_folds 1, or when every take is one source's copy
    in_sample = hybrid.calibrate(full, fs, cfg, reg, 13, 6)
    assert not np.allclose(in_sample.trust, h.trust)
    for fold_cfg, sources in ((synthesize.SynthesisConfig(hybrid_folds=1, hybrid_calibration=6),
                               fs.sources), (cfg, ["u0"] * 6)):
        fs.sources = list(sources)
        h1, how = hybrid.held_out_calibration(full, fs, fold_cfg, reg, assignments, fhmm_cfg,
                                              13)
        assert how.startswith("in-sample")
        np.testing.assert_array_equal(h1.trust, in_sample.trust)
