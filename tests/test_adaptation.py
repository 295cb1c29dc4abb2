"""Adaptation to a new speaker (avmap.app.adaptation): the MAP output layer, its
cross-validated prior weight, the relevance MAP of the subsets' visual means, and the
feature-space MLLR transform of a new voice (avmap.synthesis.fmllr)."""
import shutil

import numpy as np
import pandas as pd
import pytest

from avmap.app import adaptation, cli, modelset
from avmap.frontend import features, windows
from avmap.model import fhmm, network
from avmap.model.bank import ModelBank
from avmap.report import adaptation as curve
from avmap.synthesis import fmllr, hybrid, stream
from conftest import toy_model_set
from avmap.synthesis.hybrid import WindowRegression


def _regression(rng, n_in=12, n_hidden=16, n_out=6):
    layers = [(rng.normal(size=(n_in, n_hidden)) / np.sqrt(n_in), rng.normal(size=n_hidden)),
              (rng.normal(size=(n_hidden, n_out)) / 4, rng.normal(size=n_out))]
    return WindowRegression(layers, np.full((3, n_out // 3), 2.0), 1.0)


def test_the_map_layer_is_least_squares_without_prior_and_the_prior_without_data():
    rng = np.random.default_rng(0)
    h = np.hstack([rng.normal(size=(50, 4)), np.ones((50, 1))])
    y = rng.normal(size=(50, 3))
    prior = rng.normal(size=(5, 3))
    g, c = h.T @ h, h.T @ y
    assert np.allclose(adaptation.map_layer(g, c, prior, 1e-9),
                       np.linalg.lstsq(h, y, rcond=None)[0], atol=1e-6)
    assert np.allclose(adaptation.map_layer(g, c, prior, 1e12), prior, atol=1e-6)


def test_one_take_is_cut_in_halves_and_several_takes_fold_by_take():
    assert adaptation.cv_folds(np.zeros(7, int), 5).tolist() == [0, 0, 0, 1, 1, 1, 1]
    assert adaptation.cv_folds(np.repeat([4, 9, 2], 2), 5).tolist() == [1, 1, 2, 2, 0, 0]


def test_a_new_output_layer_is_learned_more_with_more_takes_and_the_trained_one_kept():
    rng = np.random.default_rng(1)
    reg = _regression(rng)
    x = rng.normal(size=(900, 12))
    folds = np.repeat(np.arange(3), 300)
    h = adaptation.hidden(reg, x)
    # a face of its own: another output layer on the same hidden units
    w_new, b_new = rng.normal(size=(16, 6)) / 4, rng.normal(size=6)
    y = h @ w_new + b_new + 0.05 * rng.normal(size=(900, 6))
    x_new = rng.normal(size=(300, 12))
    truth = adaptation.hidden(reg, x_new) @ w_new + b_new
    err = lambda r: ((network.forward(r.layers, x_new) - truth) ** 2).mean()
    one, _ = adaptation.adapt_regression(reg, x[:300], y[:300], np.arange(300) >= 150, 100.0)
    adapted, record = adaptation.adapt_regression(reg, x, y, folds, 100.0)
    # the fixed prior gives way to the data as takes are added
    assert err(adapted) < 0.6 * err(one) < 0.6 * err(reg)
    assert err(adapted) < 0.05 * err(reg)
    assert record["tau"] == 100.0 and record["cv_mse"] < record["trained_mse"]
    # the residual variances move toward the small held-out residuals
    assert (adapted.precision > reg.precision).all()
    # the trained face itself: the layer stays
    y_same = network.forward(reg.layers, x) + 0.05 * rng.normal(size=(900, 6))
    kept, record = adaptation.adapt_regression(reg, x, y_same, folds, 100.0)
    assert np.allclose(kept.layers[-1][0], reg.layers[-1][0], atol=0.02)


def test_subsets_take_the_visual_means_of_their_windows_audio_stays():
    rng = np.random.default_rng(2)
    audio = rng.normal(size=(60, 5, 3))
    visual = rng.normal(size=(60, 5, 2))
    model = fhmm.FusedHMM(n_iter=3, random_state=0).fit(audio, visual)
    moved = fhmm.map_adapt(model, audio, visual + 3.0, tau=1.0, adapt_audio=False)
    assert np.array_equal(moved.audio_hmm_.means_, model.audio_hmm_.means_)
    # every mean moves toward the new lips (3 std up), the most visited ones nearly all the way
    shift = moved.visual_hmm_.means_ - model.visual_hmm_.means_
    assert (shift > 0.3).all() and shift.max() > 2.5
    for (_, m0, _), (_, m1, _) in zip(model.coupling_, moved.coupling_):
        assert (m1 - m0 > 0).all() and (m1 - m0).max() > 2.5
    held = fhmm.map_adapt(model, audio, visual + 3.0, tau=1e9, adapt_audio=False)
    assert np.allclose(held.visual_hmm_.means_, model.visual_hmm_.means_, rtol=0, atol=1e-5)


def _voice(rng, a0, b0, n=3000):
    """A toy pool of audio Gaussians and a new voice: frames drawn from them, then moved by
    x -> a0 x + b0."""
    means = rng.uniform(-3, 3, size=(5, 4, 3))
    var = np.full_like(means, 0.05)
    pick = rng.integers(20, size=n)
    x = means.reshape(-1, 3)[pick] + np.sqrt(0.05) * rng.normal(size=(n, 3))
    s, k = means.shape[:2]
    one = lambda *shape, v=0.0: np.full(shape, v)
    bank = ModelBank(np.arange(s), one(s, k), one(s, k, k), means, var, one(s, 1),
                     one(s, 1, 1), one(s, 1, 1), one(s, 1, 1, 1), one(s, 1, 1, 1, v=1.0),
                     one(s, k, 1), one(s, k, 1, 1), one(s, k, 1, 1, v=1.0))
    return bank, x @ a0.T + b0


@pytest.mark.parametrize("diagonal", [True, False])
def test_fmllr_hears_a_moved_voice_as_the_models_do(diagonal):
    rng = np.random.default_rng(3)
    a0 = np.diag([1.5, 0.7, 1.2]) if diagonal else np.array([[1.2, 0.3, 0.0],
                                                             [-0.2, 0.9, 0.1],
                                                             [0.1, 0.0, 1.1]])
    b0 = np.array([0.5, -0.4, 0.3])
    bank, z = _voice(rng, a0, b0)
    a, b, before, after = fmllr.estimate([z[:1000], z[1000:]], bank, diagonal=diagonal)
    # the inverse of the move: the frames land back on the models' Gaussians
    assert np.allclose(a, np.linalg.inv(a0), atol=0.05)
    assert np.allclose(b, -np.linalg.inv(a0) @ b0, atol=0.05)
    assert after > before + 1.0
    if diagonal:
        assert np.count_nonzero(a - np.diag(np.diag(a))) == 0


def test_fmllr_keeps_a_feature_the_voice_never_varies_finite():
    """A column constant in the new voice's audio (a phone shape it never shows): the diagonal
    transform keeps its scale 1 and moves it to the models' mean; the full one says why not."""
    rng = np.random.default_rng(4)
    bank, z = _voice(rng, np.diag([1.5, 0.7, 1.2]), np.zeros(3))
    z[:, 2] = 0.25
    a, b, before, after = fmllr.estimate([z], bank, diagonal=True)
    assert np.isfinite(a).all() and np.isfinite(b).all() and a[2, 2] == 1.0
    assert after > before
    with pytest.raises(ValueError, match=r"features \[2\] are constant.*fmllr-diag"):
        fmllr.estimate([z], bank, diagonal=False)


def test_an_adapted_sets_audio_transform_applies_after_the_z_score_and_composes():
    norm = {"columns": ["fap51", "a00", "a01"], "mean": [0.0, 1.0, 2.0], "std": [1.0, 2.0, 4.0]}
    a1, b1 = np.array([[2.0, 0.0], [1.0, 1.0]]), np.array([0.5, -1.0])
    once = adaptation.composed(norm, (a1, b1))
    st = windows.Standardiser.from_norm(once)
    x = np.array([[3.0, 6.0], [1.0, 2.0]])
    z = (x - [1.0, 2.0]) / [2.0, 4.0]
    assert np.allclose(st.audio(x), z @ a1.T + b1)
    assert np.allclose(st.audio(x[0]), (z @ a1.T + b1)[0])        # one streamed frame
    a2, b2 = np.array([[1.0, 0.5], [0.0, 3.0]]), np.array([0.0, 2.0])
    twice = windows.Standardiser.from_norm(adaptation.composed(once, (a2, b2)))
    assert np.allclose(twice.audio(x), (z @ a1.T + b1) @ a2.T + b2)
    assert windows.Standardiser.from_norm(norm).audio_transform is None
    with pytest.raises(ValueError, match="audio_transform of shapes"):
        windows.Standardiser.from_norm({**norm, "audio_transform": {"A": [[1.0]], "b": [0.0]}})


@pytest.fixture(scope="module")
def toy_models(small_corpus, tmp_path_factory):
    """A model set of three toy subsets on one demo take's audio (no hybrid)."""
    out = tmp_path_factory.mktemp("toy_models")
    toy_model_set(small_corpus / "wav" / "s001_r1.wav", out)
    modelset.write_checksums(out)
    return out


def test_avmap_adapt_to_a_voice_alone_writes_a_set_every_command_reads(toy_models, small_corpus,
                                                                      tmp_path, capsys):
    wav = str(small_corpus / "wav" / "t001_dee.wav")
    out = tmp_path / "voiced"
    assert cli.main(["adapt", "--models", str(toy_models), "--wav", wav, "--out",
                     str(out)]) == 0
    assert "audio transform fmllr-diag" in capsys.readouterr().out
    voiced = modelset.open_model_set(out)                     # checksums verified
    assert voiced.manifest["adaptation"]["lips"] is False
    assert voiced.standardiser.audio_transform is not None
    for command in ("synthesize", "stream"):
        assert cli.main([command, "--models", str(out), "--wav", wav, "--method",
                         "fhmmi-causal", "--out", str(tmp_path / f"{command}.csv")]) == 0
    np.testing.assert_allclose(pd.read_csv(tmp_path / "stream.csv").filter(like="fap"),
                               pd.read_csv(tmp_path / "synthesize.csv").filter(like="fap"),
                               atol=2e-3)                     # the CSVs' 3 decimals
    # bad requests: said in one line, nothing written
    assert cli.main(["adapt", "--models", str(toy_models), "--wav", wav, "--out",
                     str(toy_models)]) == 2
    assert "needs a folder of its own" in capsys.readouterr().err
    manifest = str(small_corpus / "manifest.csv")
    assert cli.main(["adapt", "--models", str(toy_models), "--corpus", manifest,
                     "--speaker", "zed", "--out", str(tmp_path / "x")]) == 2
    assert "no adaptation take of speaker 'zed'" in capsys.readouterr().err
    assert cli.main(["adapt", "--models", str(toy_models), "--corpus", manifest,
                     "--speaker", "dee", "--out", str(tmp_path / "x")]) == 2
    assert "no hybrid.npz: nothing to adapt the regression of" in capsys.readouterr().err


def test_the_curve_scores_an_adapted_set_as_avmap_adapt_saves_it(toy_models, small_corpus,
                                                                 tmp_path):
    models = tmp_path / "models"
    shutil.copytree(toy_models, models)
    hybrid.Hybrid.random(39, 10, hidden=4).save(models)
    modelset.write_checksums(models)
    ms = modelset.open_model_set(models)
    takes, _ = adaptation.corpus_takes(ms, small_corpus / "manifest.csv", "dee")
    which = ["fhmmi-hybrid-trajectory", "fhmmi-middle", "expert-trajectory"]
    for cfg in (adaptation.AdaptationConfig(), adaptation.AdaptationConfig(audio="fmllr-diag")):
        adapted = adaptation.adapt(ms, takes, cfg)
        assert adapted.models and adapted.hybrid is not None
        held = takes.transformed(adapted.audio_transform)
        saved = modelset.open_model_set(adaptation.save(ms, adapted, tmp_path / cfg.audio))
        pd.testing.assert_frame_equal(curve.predictions(ms, takes, which, adapted),
                                      curve.predictions(saved, held, which), rtol=0, atol=0)


def test_the_running_voice_transform_moves_toward_the_offline_one_as_it_listens():
    rng = np.random.default_rng(4)
    a0, b0 = np.diag([1.5, 0.7, 1.2]), np.array([0.5, -0.4, 0.3])
    bank, z = _voice(rng, a0, b0)
    a_off, b_off, _, _ = fmllr.estimate([z], bank, diagonal=True)
    running = fmllr.RunningVoice(bank, prior_frames=500, every=100)
    means, var = fmllr.gaussians(bank)
    for k, frame in enumerate(z):
        zt = running.transform(frame)
        if k < 100:
            assert np.array_equal(zt, frame)                  # the identity until the first update
        ll = (-0.5 * ((zt - means) ** 2 / var).sum(1) - 0.5 * np.log(var).sum(1))
        running.update(frame, ll)
    far = np.abs(1.0 - np.diag(a_off))
    assert (np.abs(running.scale - np.diag(a_off)) < 0.5 * far).all()
    assert (np.abs(running.offset - b_off) < 0.5 * np.abs(b_off)).all()


def test_a_stream_that_adapts_to_the_voice_starts_as_the_trained_one(toy_models, small_corpus):
    ms = modelset.open_model_set(toy_models)
    x, rate = features.read_wav(small_corpus / "wav" / "t001_dee.wav")
    out = {}
    for adapt in (False, True):
        synth = stream.StreamingSynthesizer(ms.bank, ms.norm, rate, ms.synthesis,
                                            "fhmmi-causal", ms.window, adapt_voice=adapt)
        out[adapt] = np.array([v for _, v in synth.push(x) + synth.flush()])
    # before its first update (100 frames) the transform is the identity
    assert np.array_equal(out[True][:90], out[False][:90])
    assert np.abs(out[True][150:] - out[False][150:]).max() > 1e-3
