"""Subset choice against hmmlearn, the inversion EM (monotone, recovering), assembly, synthesis."""
import numpy as np
import pandas as pd
import pytest

from avmap.frontend import windows
from avmap.model import fhmm, hmm
from avmap.synthesis import (_em, assembly, hybrid, inversion, methods as registry, reference,
                             subsets, synthesize, trajectory)
from avmap.model.bank import ModelBank
from conftest import float32_tolerance
from test_fhmm import C_MEANS, draw


def _scores_and_paths(bank, audio, chosen=None):
    """Viterbi scores (T, S) of every frame's window, and the paths (T, W) under ``chosen``
    (default: the best subsets)."""
    emis = subsets.frame_emissions(bank, windows.pad_edges(audio, 6))
    scores = subsets.window_scores(bank, emis)
    chosen = scores.argmax(axis=1) if chosen is None else chosen
    return scores, subsets.state_paths(bank, emis, chosen)


@pytest.fixture(scope="module")
def bank_and_data():
    rng = np.random.default_rng(0)
    audio, visual, _ = draw(300, rng)
    models = {3: fhmm.FusedHMM(n_coupling_mix=1, random_state=0).fit(audio, visual),
              9: fhmm.FusedHMM(random_state=1).fit(-audio[:150], visual[:150] + 2)}
    return models, ModelBank.from_models(models), rng


def test_bulk_scores_and_paths_equal_hmmlearn(bank_and_data):
    models, bank, rng = bank_and_data
    audio = rng.normal(size=(40, 3)) * 2
    scores, paths = _scores_and_paths(bank, audio)
    padded = windows.pad_edges(audio, 6)
    for t in (0, 7, 20, 39):
        for s, sid in enumerate(bank.subsets):
            ref, _ = models[sid].audio_decode(padded[t:t + 13])
            assert scores[t, s] == pytest.approx(ref, rel=1e-9, abs=1e-6)
    chosen = scores.argmax(axis=1)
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
    for method in assembly.ASSEMBLY:
        np.testing.assert_allclose(assembly.assemble(win, method)[:, 0], np.arange(t))
    win[:, :, 0] += np.arange(t)[:, None]    # now window c is off by c
    mid = assembly.assemble(win, "middle")[:, 0]
    causal = assembly.assemble(win, "causal")[:, 0]
    np.testing.assert_allclose(mid, 2 * np.arange(t))
    assert causal[10] == pytest.approx(10 + np.mean(np.arange(4, 11)))
    with pytest.raises(ValueError):
        assembly.assemble(win, "nearest")


def test_subset_smoothing_prefers_trained_transitions():
    scores = np.array([[0.0, -0.1], [-0.05, 0.0], [0.0, -0.1]])
    assert list(scores.argmax(axis=1)) == [0, 1, 0]
    import pandas as pd
    table = pd.DataFrame({"utterance": "u", "frame": [1, 2, 3, 4, 9], "subset": [5, 5, 5, 5, 7]})
    trans = subsets.subset_transitions(table, np.array([5, 7]))
    np.testing.assert_allclose(np.exp(trans), [[4 / 5, 1 / 5], [1 / 2, 1 / 2]])
    assert list(subsets.smoothed_subsets(scores, trans)) == [0, 0, 0]


def _dense_viterbi(scores, log_transitions):
    """The subset Viterbi written densely with numpy (argmax: lowest index on ties)."""
    delta, back = scores[0], np.zeros(scores.shape, np.int64)
    for i in range(1, len(scores)):
        v = delta[:, None] + log_transitions
        back[i] = v.argmax(axis=0)
        delta = v.max(axis=0) + scores[i]
    out = [int(np.argmax(delta))]
    for i in range(len(scores) - 1, 0, -1):
        out.append(int(back[i, out[-1]]))
    return out[::-1]


@pytest.mark.parametrize("kind", ["add-one", "dense", "ties"])
def test_sparse_subset_viterbi_equals_the_dense_recursion(kind):
    rng = np.random.default_rng(4)
    s, t = 40, 300
    labels = rng.integers(0, s, 400)
    table = pd.DataFrame({"utterance": "u", "frame": np.arange(400), "subset": labels})
    trans = (subsets.subset_transitions(table, np.arange(s)) if kind != "dense" else
             np.log(rng.dirichlet(np.ones(s), s)))
    scores = rng.normal(scale=3, size=(t, s))
    if kind == "ties":                      # equal scores and impossible frames
        scores = np.round(scores)
        scores[50:60] = 0.0
        scores[100, :] = -np.inf
        trans[:, 5] = -np.inf
    assert list(subsets.smoothed_subsets(scores, trans)) == _dense_viterbi(scores, trans)


def _random_bank(rng, n_subsets=60, k=4, d=5):
    """A bank of random left-right audio HMMs (only the audio part matters for scoring)."""
    stay = rng.uniform(0.3, 0.9, size=(n_subsets, k))
    trans = np.zeros((n_subsets, k, k))
    for i in range(k):
        trans[:, i, i] = stay[:, i] if i < k - 1 else 1.0
        if i < k - 1:
            trans[:, i, i + 1] = 1 - stay[:, i]
    start = np.zeros((n_subsets, k))
    start[:, 0] = 1.0
    means, variances = rng.normal(size=(n_subsets, k, d)), rng.uniform(0.5, 2, (n_subsets, k, d))
    means[7], variances[7], trans[7] = means[3], variances[3], trans[3]   # a tie: 3 must win
    one = np.ones((n_subsets, 1, 1))
    with np.errstate(divide="ignore"):
        return ModelBank(np.arange(n_subsets), np.log(start), np.log(trans), means,
                                   variances, *(np.zeros((n_subsets, 1)),) * 2, one, one, one,
                                   one, one, one)


def test_branch_and_bound_choice_equals_the_argmax_of_all_scores():
    rng = np.random.default_rng(5)
    bank = _random_bank(rng)
    # segments of 20 frames, each walking the 4 states of one subset, with noise
    src = np.repeat(rng.integers(0, len(bank), size=10), 20)
    states = np.tile(np.repeat(np.arange(4), 5), 10)
    audio = bank.a_means[src, states] + 0.5 * rng.normal(size=(200, 5))
    audio[60:90] = audio[60:61]                                  # a still stretch
    emis = subsets.frame_emissions(bank, audio)
    scores = subsets.window_scores(bank, emis)
    chosen, runs = subsets.best_subsets(bank, emis)
    np.testing.assert_array_equal(chosen, scores.argmax(axis=1))
    assert (runs >= 1).all() and runs.mean() < len(bank) / 2     # the bound prunes
    tie = subsets.frame_emissions(bank, np.repeat(bank.a_means[3, :1], 13, 0))
    assert subsets.best_subsets(bank, tie)[0][0] == 3
    top, top_scores, top_runs = subsets.top_subsets(bank, emis, n_best=3)
    order = np.argsort(-scores, axis=1, kind="stable")[:, :3]
    np.testing.assert_array_equal(top, order)
    np.testing.assert_allclose(top_scores, np.take_along_axis(scores, order, 1))
    assert (top_runs >= 3).all() and (top_runs >= runs).all()


def test_subset_posteriors_and_their_mixture():
    scores = np.array([[-100.0, -110.0, -150.0]])
    np.testing.assert_allclose(subsets.posteriors(scores, 0.0), [[1 / 3] * 3])
    w = subsets.posteriors(scores, 0.1)
    np.testing.assert_allclose(w[0], np.exp([0, -1, -5]) / np.exp([0, -1, -5]).sum())
    # two candidates of one frame: N(0, 1) and N(2, 1) mixed 1:1 -> mean 1, variance 2
    win = np.array([0.0, 2.0]).reshape(1, 2, 1, 1)
    mean, prec = inversion.mix(win, np.ones_like(win), np.array([[0.5, 0.5]]))
    np.testing.assert_allclose([mean.item(), 1 / prec.item()], [1.0, 2.0])


def test_compiled_inversion_equals_the_straightforward_reference(bank_and_data):
    models, bank, rng = bank_and_data
    audio, _, _ = draw(8, rng)
    for sid, model in models.items():
        s = int(np.flatnonzero(bank.subsets == sid)[0])
        paths = np.stack([model.audio_decode(w)[1] for w in audio])
        out = inversion.invert(bank, np.full(len(audio), s), paths, 0.7, 0.3, 1e-6, 30)
        for q in range(len(audio)):
            ref = reference.invert_window(model, paths[q], 0.7, 0.3, 1e-6, 30)
            np.testing.assert_allclose(out.windows[q], ref, rtol=0, atol=1e-9)


def test_straightforward_choice_equals_the_bulk_choice(bank_and_data):
    models, bank, rng = bank_and_data
    audio = rng.normal(size=(20, 3)) * 2
    scores, paths = _scores_and_paths(bank, audio)
    chosen = scores.argmax(axis=1)
    padded = windows.pad_edges(audio, 6)
    for t in range(0, 20, 4):
        sid, path = reference.best_subset(models, padded[t:t + 13])
        assert sid == bank.subsets[chosen[t]]
        np.testing.assert_array_equal(path, paths[t])


def test_scaled_forward_backward_equals_log_space_and_falls_back_on_underflow():
    """Both give the state posteriors, the log-likelihood and the summed transition
    posteriors (xi, as Baum-Welch needs them) of numpy's log-space recursions; the scaled
    one reports an underflow instead of returning garbage, and leaves xi alone then."""
    rng = np.random.default_rng(2)
    trans = np.array([[0.6, 0.4, 0.0], [0.0, 0.7, 0.3], [0.0, 0.0, 1.0]])
    with np.errstate(divide="ignore"):
        logstart, logtrans = np.log([1.0, 0.0, 0.0]), np.log(trans)
    logb = rng.normal(scale=20, size=(13, 3)) - 50
    a1, b1, a2, b2 = (np.empty((13, 3)) for _ in range(4))
    xi1, xi2 = np.zeros((3, 3)), np.zeros((3, 3))
    ones = np.ones_like(logb)
    scratch = np.empty((13, 3)), np.empty(13)
    scaled = hmm.forward_backward_scaled(np.exp(logstart), trans, logb, ones, a1, b1,
                                              *scratch, xi1)
    logspace = hmm.forward_backward_log(logstart, logtrans, logb, a2, b2, xi2)
    ll, gamma, alpha, beta = hmm.forward_backward(logstart, logtrans, logb[None])
    with np.errstate(invalid="ignore"):
        xi = np.nan_to_num(np.exp(alpha[0, :-1, :, None] + logtrans
                                  + (logb + beta[0])[1:, None, :] - ll[0])).sum(axis=0)
    assert scaled == pytest.approx(logspace, rel=1e-12) and logspace == pytest.approx(ll[0])
    np.testing.assert_allclose(a1, gamma[0], atol=1e-12)
    np.testing.assert_allclose(a2, gamma[0], atol=1e-12)
    np.testing.assert_allclose(xi1, xi, atol=1e-12)
    np.testing.assert_allclose(xi2, xi, atol=1e-12)
    assert xi.sum() == pytest.approx(12) and xi[0, 1] > 0.5 and xi[1, 0] == 0
    logb[0] = [-2000.0, 0.0, 0.0]        # the only reachable state is 2000 nats below the others
    assert hmm.forward_backward_scaled(np.exp(logstart), trans, logb, ones, a1, b1,
                                            *scratch, xi1) == -np.inf
    np.testing.assert_allclose(xi1, xi, atol=1e-12)
    assert np.isfinite(hmm.forward_backward_log(logstart, logtrans, logb, a2, b2,
                                                     np.empty((0, 0))))


def test_an_underflowed_backward_pass_is_a_failure_not_a_division_by_zero():
    """A window whose forward pass is fine but whose every posterior normaliser at some frame
    underflows (backward variables zero where the forward ones are not): the scaled
    forward-backward and its lane version report the failure (xi untouched), and the log-space
    one, which the callers fall back to, gives proper posteriors."""
    trans = np.array([[0.5, 0.5, 0.0], [0.0, 0.5, 0.5], [0.0, 0.0, 1.0]])
    start = np.array([1.0, 0.0, 0.0])
    logm = np.array([[-200.0, -700.0, -200.0], [-350.0, -200.0, -200.0],
                     [-700.0, -700.0, 0.0], [-700.0, -700.0, -200.0],
                     [-350.0, -350.0, -500.0], [-350.0, 0.0, -700.0]])
    w, k = logm.shape
    b = np.exp(logm - logm.max(axis=1, keepdims=True))
    forward = start * b[0]
    for t in range(1, w):                                # the forward pass alone succeeds
        forward = (forward / forward.sum()) @ trans * b[t]
        assert forward.sum() > 0
    xi = np.zeros((k, k))
    assert hmm.forward_backward_scaled(start, trans, logm, np.ones((w, k)),
                                            *np.empty((3, w, k)), np.empty(w), xi) == -np.inf
    assert not xi.any()
    failed = np.zeros(1, np.bool_)
    hmm.lane_forward_backward(start[:, None], trans[:, :, None], logm[:, :, None],
                                   np.ones((w, k, 1)), *np.empty((3, w, k, 1)), np.empty((w, 1)),
                                   np.empty(1), failed, *np.empty((3, 1)))
    assert failed[0]
    alpha = np.empty((w, k))
    with np.errstate(divide="ignore"):
        ll = hmm.forward_backward_log(np.log(start), np.log(trans), logm, alpha,
                                           np.empty((w, k)), xi)
    assert np.isfinite(ll) and np.allclose(alpha.sum(axis=1), 1) and xi.sum() == pytest.approx(5)


def test_tiny_forward_scales_do_not_underflow_the_log_likelihood():
    """Scales of e^-500 (every reachable state far below the best one) go to the log
    directly instead of into the running product, where they would underflow it to 0: the
    scaled forward-backward and its lane version give log space's log-likelihood."""
    trans = np.array([[0.5, 0.5, 0.0], [0.0, 0.5, 0.5], [0.0, 0.0, 1.0]])
    start = np.array([1.0, 0.0, 0.0])
    logm = np.array([[-700.0, -700.0, -200.0], [-500.0, -700.0, -500.0],
                     [-700.0, -500.0, -500.0], [-200.0, -700.0, 0.0],
                     [-350.0, -500.0, -700.0], [-350.0, -200.0, -200.0]])
    w, k = logm.shape
    with np.errstate(divide="ignore"):
        ref = hmm.forward_backward_log(np.log(start), np.log(trans), logm,
                                            *np.empty((2, w, k)), np.empty((0, 0)))
    scaled = hmm.forward_backward_scaled(start, trans, logm, np.ones((w, k)),
                                              *np.empty((3, w, k)), np.empty(w),
                                              np.empty((0, 0)))
    loglik, failed = np.empty(1), np.zeros(1, np.bool_)
    hmm.lane_forward_backward(start[:, None], trans[:, :, None], logm[:, :, None],
                                   np.ones((w, k, 1)), *np.empty((3, w, k, 1)), np.empty((w, 1)),
                                   loglik, failed, *np.empty((3, 1)))
    assert scaled == pytest.approx(ref, rel=1e-12) and not failed[0] and loglik[0] == scaled


def test_exp_in_plain_arithmetic_is_within_two_ulp_of_libm():
    rng = np.random.default_rng(6)
    x = np.concatenate([-rng.exponential(3, 20000), -rng.uniform(0, 708, 20000),
                        [0.0, -5e-324, -1e-300, -708.0]])
    ours = np.array([hmm.fast_exp(v) for v in x])
    ulp = np.abs(ours - np.exp(x)) / np.spacing(np.exp(x))
    assert ulp.max() <= 2 and (ours == np.exp(x)).mean() > 0.8
    assert hmm.fast_exp(0.0) == 1.0 and hmm.fast_exp(-np.inf) == 0.0
    assert hmm.fast_exp(-709.0) == 0.0 < hmm.fast_exp(-708.0)


def _far_bank(rng, n_subsets=3, ka=2, kc=2, kv=3, mv=2, dv=4):
    """Random Fused HMMs whose left-right visual states lie 10 apart with variance 0.01: a
    window starting at the last state's mean puts the only reachable first state ~4e4 nats
    below it, so the scaled forward-backward underflows and the log-space one takes over."""
    trans = np.zeros((n_subsets, kv, kv))
    for i in range(kv):
        trans[:, i, i] = 0.6 if i < kv - 1 else 1.0
        if i < kv - 1:
            trans[:, i, i + 1] = 0.4
    a_trans = np.full((n_subsets, ka, ka), 1.0 / ka)
    start = np.zeros((n_subsets, kv))
    start[:, 0] = 1.0
    v_means = 10.0 * np.arange(kv)[None, :, None, None] + rng.normal(size=(n_subsets, kv, mv, dv))
    with np.errstate(divide="ignore"):
        return ModelBank(
            np.arange(n_subsets), np.log(np.full((n_subsets, ka), 1.0 / ka)), np.log(a_trans),
            rng.normal(size=(n_subsets, ka, 2)), np.ones((n_subsets, ka, 2)), np.log(start),
            np.log(trans), np.log(np.full((n_subsets, kv, mv), 1.0 / mv)), v_means,
            np.full(v_means.shape, 0.01), np.log(rng.dirichlet(np.ones(kc), (n_subsets, ka))),
            10.0 * rng.normal(size=(n_subsets, ka, kc, dv)),
            rng.uniform(0.5, 2.0, (n_subsets, ka, kc, dv)))


@pytest.mark.parametrize("tol, max_iter", [(1e-6, 30), (1e-9, 6), (1e-3, 1)])
def test_lane_inversion_equals_one_window_at_a_time_bit_for_bit(bank_and_data, tol, max_iter):
    """The SIMD kernel (LANES windows in lock step, a lane refilled when its window stops)
    against the one-window loop, on more windows than lanes: stopping at different
    iterations, at max_iter, and windows whose scaled forward-backward underflows."""
    _, bank, rng = bank_and_data
    n = 3 * _em.LANES + 5
    for bank, far in ((bank, False), (_far_bank(rng), True)):
        chosen = rng.integers(0, len(bank), n)
        paths = rng.integers(0, bank.a_means.shape[1], (n, 13))
        start = inversion.initial_windows(bank, chosen) + rng.normal(size=(n, 13, 1))
        if far:
            start[::2] = bank.v_means[chosen[::2], -1, :1]        # at the last state's mean
        one, lanes = start.copy(), start.copy()
        args = (chosen, paths, inversion.em_arrays(bank), 0.8, 0.2, tol, max_iter)
        expected = _em._invert_each(one, *args)
        got = _em._invert_lanes(lanes, *args)
        np.testing.assert_array_equal(lanes, one)
        for a, b in zip(got, expected):
            np.testing.assert_array_equal(a, b)
        assert np.isfinite(expected[0]).all()
        if max_iter == 30:                                         # windows stop at different steps
            assert len(np.unique(expected[1])) >= 3
        assert _em.invert_windows(start.copy(), *args)[1].tolist() == expected[1].tolist()


def test_lane_forward_backward_equals_the_scaled_one_per_lane():
    rng = np.random.default_rng(3)
    trans = np.array([[0.6, 0.4, 0.0], [0.0, 0.7, 0.3], [0.0, 0.0, 1.0]])
    nl, w = 5, 13
    logm = rng.normal(scale=20, size=(w, 3, nl)) - 50
    logm[0, :, 1] = [-2000.0, 0.0, 0.0]                  # lane 1 underflows
    logm[4, :, 3] = -np.inf                              # lane 3: no state possible at t = 4
    acc = rng.uniform(1, 2, size=(w, 3, nl))
    start = np.array([1.0, 0.0, 0.0])
    alpha, beta, b = (np.empty((w, 3, nl)) for _ in range(3))
    loglik, failed = np.empty(nl), np.empty(nl, np.bool_)
    hmm.lane_forward_backward(np.repeat(start[:, None], nl, 1),
                                   np.repeat(trans[:, :, None], nl, 2), logm, acc, alpha, beta,
                                   b, np.empty((w, nl)), loglik, failed, *np.empty((3, nl)))
    for lane in range(nl):
        a1, b1, b2 = (np.empty((w, 3)) for _ in range(3))
        ref = hmm.forward_backward_scaled(start, trans, logm[:, :, lane].copy(),
                                               acc[:, :, lane].copy(), a1, b1, b2, np.empty(w),
                                               np.empty((0, 0)))
        assert failed[lane] == (ref == -np.inf)
        if not failed[lane]:
            assert loglik[lane] == ref
            np.testing.assert_array_equal(alpha[:, :, lane], a1)
    assert failed.tolist() == [False, True, False, True, False]


@pytest.mark.parametrize("method", [m.name for m in registry.REGISTRY.values() if m.blockwise])
def test_blockwise_synthesis_equals_whole_utterance(bank_and_data, method):
    _, bank, rng = bank_and_data
    audio = rng.normal(size=(75, 3)) * 2
    dyn = np.array([[4.0, 3.0], [1.0, 1.0]])           # (2, Dv) delta precisions
    hyb = hybrid.Hybrid.random(3, 2)
    cfg = synthesize.SynthesisConfig(methods="all")
    whole = synthesize.synthesize_all(bank, audio, cfg, dynamics=dyn, hybrid=hyb)[method]
    seen = []
    blocks = synthesize.synthesize_method(bank, audio, cfg, method, block=16,
                                         progress=lambda d, t: seen.append((d, t)),
                                         dynamics=dyn, hybrid=hyb)
    # float64 paths equal to rounding; the window MLP (hybrid, expert) runs in float32, whose
    # products round by the BLAS kernel and the block's shape
    tol = float32_tolerance(whole, 3 * 13) if registry.get(method).needs_regression else 1e-12
    np.testing.assert_allclose(blocks, whole, rtol=0, atol=tol)
    assert seen[-1] == (75, 75) and len(seen) == 5
    assert set(synthesize.REACH) == set(registry.ASSEMBLIES)


def test_synthesis_in_two_threads_gives_the_same_output(bank_and_data):
    """--jobs 2 (joblib threads over blocks, and over utterances in the pipeline) changes
    nothing but the speed."""
    _, bank, rng = bank_and_data
    audio = rng.normal(size=(120, 3)) * 2
    dyn = np.array([[4.0, 3.0], [1.0, 1.0]])
    cfg = synthesize.SynthesisConfig()
    for method in ("fhmmi-soft-trajectory", "fhmmi-middle"):
        one = synthesize.synthesize_method(bank, audio, cfg, method, dynamics=dyn)
        two = synthesize.synthesize_method(bank, audio, cfg, method, dynamics=dyn, jobs=2)
        np.testing.assert_array_equal(two, one)
    fs = windows.FrameSet(["u1", "u2"], ["test"] * 2, [np.zeros((60, 2))] * 2,
                          [audio[:60], audio[60:]], [np.ones(60, bool)] * 2, ["fap51", "fap52"],
                          ["a00", "a01", "a02"], np.zeros(2), np.ones(2))
    a = synthesize.synthesize_frames(bank, fs, cfg, dynamics=dyn)
    b = synthesize.synthesize_frames(bank, fs, cfg, dynamics=dyn, jobs=2)
    pd.testing.assert_frame_equal(a, b)


def test_only_the_ratio_of_k1_to_k2_matters(bank_and_data):
    models, bank, rng = bank_and_data
    audio, _, _ = draw(8, rng)
    paths = np.stack([models[3].audio_decode(w)[1] for w in audio])
    chosen = np.zeros(len(audio), np.int64)
    a = inversion.invert(bank, chosen, paths, 0.8, 0.2, 1e-6, 30)
    b = inversion.invert(bank, chosen, paths, 8.0, 2.0, 1e-6, 30)
    np.testing.assert_allclose(b.windows, a.windows, atol=1e-9)
    np.testing.assert_allclose(b.precisions, a.precisions, rtol=1e-9)


def test_pair_keys_group_windows_as_their_subset_and_path_rows_do():
    rng = np.random.default_rng(0)
    chosen, paths = rng.integers(0, 5, 300), rng.integers(0, 2, (300, 13))
    paths[:, :6] = 0                                     # many repeated pairs
    rows = np.column_stack([chosen, paths])
    same_rows = (rows[:, None] == rows[None]).all(-1)
    keys = inversion._pair_keys(chosen, paths, 4)
    assert keys.ndim == 1 and ((keys[:, None] == keys[None]) == same_rows).all()
    assert inversion._pair_keys(chosen, paths, 40).ndim == 2      # 40^13 overflows: rows


def test_invert_needs_one_iteration_at_least(bank_and_data):
    _, bank, _ = bank_and_data
    with pytest.raises(ValueError, match="max_iter must be at least 1"):
        inversion.invert(bank, np.zeros(2, np.int64), np.zeros((2, 13), np.int64), 0.8, 0.2,
                         0.01, max_iter=0)


def test_with_one_candidate_the_soft_and_hybrid_windows_are_the_best_subsets(bank_and_data):
    """n_best = 1: the soft source is the hard one, and the hybrid fuses it (blockwise and
    whole-utterance alike)."""
    _, bank, rng = bank_and_data
    audio = rng.normal(size=(40, 3)) * 2
    cfg = synthesize.SynthesisConfig(n_best=1)
    hyb = hybrid.Hybrid.random(3, 2)
    frames = windows.pad_edges(audio, 6)
    src = synthesize.window_sources(bank, frames, cfg, 13, ("hard", "soft", "hybrid"), hyb)
    np.testing.assert_array_equal(src["soft"][0], src["hard"][0])
    whole = synthesize.synthesize_all(bank, audio, cfg, hybrid=hyb,
                                      which=["fhmmi-hybrid-overlap-add"])
    blocks = synthesize.synthesize_method(bank, audio, cfg, "fhmmi-hybrid-overlap-add",
                                          block=16, hybrid=hyb)
    np.testing.assert_allclose(blocks, whole["fhmmi-hybrid-overlap-add"], rtol=0,
                               atol=float32_tolerance(blocks, 3 * 13))


def test_the_voice_score_of_a_long_input_is_taken_a_block_at_a_time(bank_and_data, monkeypatch):
    """frame_best in blocks of frames (here 7; 3000 by default, 1 GB of emissions per 10
    minutes at once otherwise) gives every frame's best emission as all frames at once."""
    from avmap.synthesis import guard, subsets

    _, bank, rng = bank_and_data
    audio = rng.normal(size=(50, 3))
    whole = subsets.frame_emissions(bank, audio).max(axis=(1, 2))
    monkeypatch.setattr(guard, "BLOCK_FRAMES", 7)
    np.testing.assert_allclose(guard.frame_best(bank, audio), whole, rtol=1e-12)


def test_a_long_inputs_offline_trajectory_is_solved_a_stretch_at_a_time(bank_and_data,
                                                                        monkeypatch):
    """Beyond a block and MARGIN frames the offline trajectory is solved in stretches, each
    with MARGIN frames of the input on either side (1000 by default, 80 here): the whole
    utterance's trajectory to rounding; with too little context (1 frame) it is not. The
    audio may come in blocks of any size."""
    _, bank, _ = bank_and_data
    audio = np.random.default_rng(11).normal(size=(400, 3)) * 2
    dyn = np.array([[4.0, 3.0], [1.0, 1.0]])
    cfg = synthesize.SynthesisConfig()
    method = "fhmmi-soft-trajectory"
    whole = synthesize.synthesize_all(bank, audio, cfg, dynamics=dyn, which=[method])[method]
    solves = []
    solve = trajectory.from_gaussians
    monkeypatch.setattr(trajectory, "from_gaussians",
                        lambda g, *a: solves.append(len(g[0])) or solve(g, *a))
    monkeypatch.setattr(synthesize, "MARGIN", 80)
    parts = np.split(audio, [7, 100, 101, 250])
    stretched = np.vstack(list(synthesize.synthesize_blocks(bank, parts, len(audio), cfg,
                                                            method, block=16, dynamics=dyn)))
    assert len(solves) > 5 and max(solves) < len(audio) / 2
    np.testing.assert_allclose(stretched, whole, rtol=0, atol=1e-12)
    monkeypatch.setattr(synthesize, "MARGIN", 1)
    cut = synthesize.synthesize_method(bank, audio, cfg, method, block=16, dynamics=dyn)
    assert np.abs(cut - whole).max() > 1e-6
