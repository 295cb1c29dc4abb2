"""Fused HMM inversion: bulk scoring against hmmlearn, EM monotonicity, recovery, assembly."""
import numpy as np
import pytest

from avmap import fhmm, inversion
from test_fhmm import C_MEANS, draw


@pytest.fixture(scope="module")
def bank_and_data():
    rng = np.random.default_rng(0)
    audio, visual, _ = draw(300, rng)
    models = {3: fhmm.FusedHMM(n_coupling_mix=1, random_state=0).fit(audio, visual),
              9: fhmm.FusedHMM(random_state=1).fit(-audio[:150], visual[:150] + 2)}
    return models, inversion.ModelBank.from_models(models), rng


def test_bulk_scores_and_paths_equal_hmmlearn(bank_and_data):
    models, bank, rng = bank_and_data
    audio = rng.normal(size=(40, 3)) * 2
    scores = inversion.score_windows(bank, audio)
    padded = inversion.pad_edges(audio, 6)
    for t in (0, 7, 20, 39):
        for s, sid in enumerate(bank.subsets):
            ref, _ = models[sid].audio_decode(padded[t:t + 13])
            assert scores[t, s] == pytest.approx(ref, rel=1e-9, abs=1e-6)
    chosen = scores.argmax(axis=1)
    paths = inversion.viterbi_paths(bank, audio, chosen)
    for t in (0, 7, 20, 39):
        _, ref = models[bank.subsets[chosen[t]]].audio_decode(padded[t:t + 13])
        np.testing.assert_array_equal(paths[t], ref)


def test_inversion_recovers_generating_visual_means_and_never_decreases_L(bank_and_data):
    models, bank, rng = bank_and_data
    audio, visual, states = draw(60, rng)
    # invert each generated window directly (its own audio and path)
    chosen = np.zeros(len(audio), np.int64)                # subset 3, the generating model
    paths = np.stack([models[3].audio_decode(w)[1] for w in audio])
    out = inversion.invert(bank, chosen, paths, k1=0.8, k2=0.2, tol=1e-6, max_iter=50)
    assert out.windows.shape == visual.shape
    err = np.abs(out.windows - C_MEANS[states]).mean()
    assert err < 0.25, err
    assert np.all(np.diff(out.objective, axis=0) >= -1e-8)
    assert out.iterations.max() > 1


def test_k1_one_gives_the_coupling_mode(bank_and_data):
    models, bank, rng = bank_and_data
    audio, _, states = draw(10, rng)
    paths = np.stack([models[3].audio_decode(w)[1] for w in audio])
    chosen = np.zeros(len(audio), np.int64)
    out = inversion.invert(bank, chosen, paths, k1=1.0, k2=0.0, tol=1e-8, max_iter=50)
    np.testing.assert_allclose(out.windows, inversion.coupling_means(bank, chosen, paths),
                               atol=1e-4)   # one Gaussian per state: mode = mean


def test_assembly_variants():
    t, w = 20, 13
    win = np.zeros((t, w, 1))
    for c in range(t):                       # window c predicts frame c + j as c + j
        win[c, :, 0] = c + np.arange(-6, 7)
    for method in inversion.ASSEMBLY:
        np.testing.assert_allclose(inversion.assemble(win, method)[:, 0], np.arange(t))
    win[:, :, 0] += np.arange(t)[:, None]    # now window c is off by c
    mid = inversion.assemble(win, "middle")[:, 0]
    causal = inversion.assemble(win, "causal_average")[:, 0]
    np.testing.assert_allclose(mid, 2 * np.arange(t))
    assert causal[10] == pytest.approx(10 + np.mean(np.arange(4, 11)))
    with pytest.raises(ValueError):
        inversion.assemble(win, "nearest")


def test_subset_smoothing_prefers_trained_transitions():
    scores = np.array([[0.0, -0.1], [-0.05, 0.0], [0.0, -0.1]])
    assert list(inversion.choose_subsets(scores)) == [0, 1, 0]
    import pandas as pd
    table = pd.DataFrame({"utterance": "u", "frame": [1, 2, 3, 4, 9], "subset": [5, 5, 5, 5, 7]})
    trans = inversion.subset_transitions(table, np.array([5, 7]))
    np.testing.assert_allclose(np.exp(trans), [[4 / 5, 1 / 5], [1 / 2, 1 / 2]])
    assert list(inversion.choose_subsets(scores, trans)) == [0, 0, 0]


def test_left_right_fast_path_equals_the_general_recursion(bank_and_data):
    models, bank, rng = bank_and_data
    assert bank.left_right
    emis = inversion.frame_emissions(bank, rng.normal(size=(30, 3)))
    fast = inversion.scores_from_emissions(bank, emis)
    bank.left_right = False
    try:
        general = inversion.scores_from_emissions(bank, emis)
    finally:
        bank.left_right = True
    np.testing.assert_allclose(fast, general, rtol=0, atol=1e-12)
