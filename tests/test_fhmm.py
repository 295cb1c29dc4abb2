"""Fused HMM: recovery of a known generating model, left-right topology, safe save/load."""
import numpy as np
import pytest
from hmmlearn import hmm as hmmlearn_hmm

from avmap.frontend import windows
from avmap.model import fhmm, hmm

A_MEANS = np.array([[-3.0, 0, 1], [0, 3, 0], [3, 0, -1], [0, -3, 2]])   # 4 audio states
STAY = 0.7
C_MEANS = np.array([[-2.0, 1], [0, 2], [2, 1], [1, -2]])                  # visual | audio state


def draw(n, rng, t=13):
    """Windows from a known left-right Fused HMM; returns audio, visual, audio states."""
    start, trans = fhmm.left_right(4, STAY)
    states = np.zeros((n, t), int)
    for i in range(n):
        for k in range(1, t):
            s = states[i, k - 1]
            states[i, k] = rng.choice(4, p=trans[s])
    audio = A_MEANS[states] + 0.5 * rng.normal(size=(n, t, 3))
    visual = C_MEANS[states] + 0.3 * rng.normal(size=(n, t, 2))
    return audio, visual, states


@pytest.mark.parametrize("kind", ["diag", "full"])
def test_fit_recovers_the_generating_structure(kind):
    rng = np.random.default_rng(0)
    audio, visual, _ = draw(300, rng)
    model = fhmm.FusedHMM(n_coupling_mix=1, covariance_type=kind, random_state=0).fit(audio,
                                                                                     visual)
    a = model.audio_hmm_
    # left-right topology kept: nothing below the diagonal or beyond the next state
    assert np.allclose(np.tril(a.transmat_, -1), 0) and np.allclose(np.triu(a.transmat_, 2), 0)
    assert np.allclose(a.startprob_, [1, 0, 0, 0])
    np.testing.assert_allclose(a.means_, A_MEANS, atol=0.25)
    coupling = np.stack([c[1][0] for c in model.coupling_])
    np.testing.assert_allclose(coupling, C_MEANS, atol=0.25)
    v = model.visual_hmm_
    assert np.allclose(np.tril(v.transmat_, -1), 0)
    held_audio, _, held_states = draw(50, rng)
    acc = np.mean([np.mean(model.audio_decode(w)[1] == s)
                   for w, s in zip(held_audio, held_states)])
    assert acc > 0.95


def test_unknown_covariance_type_is_an_error():
    audio, visual, _ = draw(5, np.random.default_rng(3))
    with pytest.raises(ValueError, match="covariance_type 'spherical'"):
        fhmm.FusedHMM(covariance_type="spherical").fit(audio, visual)


@pytest.mark.parametrize("kind", ["diag", "full"])
def test_small_subsets_give_finite_models(kind):
    rng = np.random.default_rng(1)
    audio, visual, _ = draw(3, rng)
    constant = visual[:, :, :1] * 0 + 1.0
    model = fhmm.FusedHMM(covariance_type=kind, random_state=0).fit(audio, constant)
    arrays = model.to_arrays()
    assert all(np.isfinite(v).all() for v in arrays.values())
    assert (arrays["v_vars"] > 0).all() and (arrays["c_vars"] > 0).all()
    if kind == "full":   # hmmlearn's EM fails on constant data: the start is kept, and said so
        assert model.visual_hmm_.em_failed_ and not model.visual_converged_


def test_vectorised_gmm_hmm_em_matches_hmmlearn():
    rng = np.random.default_rng(4)
    _, visual, _ = draw(200, rng)
    x = visual.reshape(-1, 2)
    lengths = np.full(200, 13)
    models = []
    for vectorised in (True, False):
        m = hmmlearn_hmm.GMMHMM(3, n_mix=2, covariance_type="diag", n_iter=30, tol=1e-4, min_covar=1e-3,
                       init_params="", params="stmcw", implementation="scaling")
        m.startprob_, m.transmat_ = fhmm.left_right(3, 0.7)
        m.weights_ = np.full((3, 2), 0.5)
        m.means_ = C_MEANS[[0, 0, 1, 1, 3, 3]].reshape(3, 2, 2) + [[0, 0], [0.1, 0.1]]
        m.covars_ = np.ones((3, 2, 2))
        if vectorised:
            fhmm.baum_welch(m, visual, 30, 1e-4, 1e-3)
        else:
            m.fit(x, lengths)
        models.append(m)
    ours, ref = (m.score(x, lengths) / len(x) for m in models)
    assert ours == pytest.approx(ref, abs=0.02)
    assert np.allclose(np.tril(models[0].transmat_, -1), 0)


def test_vectorised_gaussian_hmm_em_decode_and_score_equal_hmmlearn():
    rng = np.random.default_rng(5)
    audio, _, _ = draw(150, rng)
    x, lengths = audio.reshape(-1, 3), np.full(150, 13)
    models = []
    for vectorised in (True, False):
        m = hmmlearn_hmm.GaussianHMM(4, covariance_type="diag", n_iter=8, tol=1e-9, min_covar=1e-2,
                            init_params="", params="stmc", implementation="scaling")
        m.n_features = 3
        m.startprob_, m.transmat_ = fhmm.left_right(4, 0.6)
        m.means_, m.covars_ = A_MEANS + 0.5, np.full((4, 3), 2.0)
        if vectorised:
            fhmm.baum_welch(m, audio, 8, 1e-9, 1e-2)
        else:
            m.fit(x, lengths)
        models.append(m)
    ours, ref = models
    for name in ("startprob_", "transmat_", "means_", "covars_"):
        np.testing.assert_allclose(getattr(ours, name), getattr(ref, name), rtol=1e-9,
                                   atol=1e-12)
    assert fhmm.score_windows(ref, audio) == pytest.approx(ref.score(x, lengths), rel=1e-12)
    noisy = audio + rng.normal(size=audio.shape)        # paths with real choices to make
    assert (fhmm.decode_windows(ref, noisy) == ref.predict(noisy.reshape(-1, 3), lengths)).all()


@pytest.mark.parametrize("kind", ["diag", "full"])
def test_save_load_scores_and_decodes_the_same(tmp_path, kind):
    rng = np.random.default_rng(2)
    audio, visual, _ = draw(60, rng)
    models = {7: fhmm.FusedHMM(covariance_type=kind, random_state=0).fit(audio, visual),
              12: fhmm.FusedHMM(covariance_type=kind, random_state=1).fit(audio[:30],
                                                                         visual[:30])}
    fhmm.save(models, tmp_path / "shard")
    raw = np.load(tmp_path / "shard.npz", allow_pickle=False)
    assert raw.files and all(raw[k].dtype == np.float64 for k in raw.files)
    back = fhmm.load(tmp_path / "shard")
    assert sorted(back) == [7, 12]
    for sid in models:
        for w, v in zip(audio[:5], visual[:5]):
            s0, p0 = models[sid].audio_decode(w)
            s1, p1 = back[sid].audio_decode(w)
            assert s0 == pytest.approx(s1, abs=1e-9) and (p0 == p1).all()
            assert models[sid].visual_hmm_.score(v) == pytest.approx(
                back[sid].visual_hmm_.score(v), abs=1e-9)


def test_valid_centres_need_a_whole_valid_window():
    valid = np.ones(30, bool)
    valid[15] = False
    c = windows.valid_centres(valid, 13)
    assert c.min() == 6 and c.max() == 23 and not ((c >= 9) & (c <= 21)).any()
    x = np.arange(30)[:, None].astype(float)
    w = windows.stack(x, np.array([6]), 13)
    assert w.shape == (1, 13, 1) and w[0, 0, 0] == 0 and w[0, -1, 0] == 12


@pytest.mark.parametrize("kind", ["diag", "full"])
def test_every_fitted_covariance_is_floored(kind):
    rng = np.random.default_rng(5)
    audio, visual, _ = draw(40, rng)
    audio[:, :, 0] = 0.5                                   # a constant audio feature
    visual[:, :, 1] = -1.0                                 # and a constant visual one
    m = fhmm.FusedHMM(covariance_type=kind, var_floor=0.05).fit(audio, visual)
    for name, v in m.to_arrays().items():
        if name.endswith("_vars"):
            var = v if kind == "diag" else np.linalg.eigvalsh(v)
            assert var.min() >= 0.05 - 1e-9, (name, var.min())


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    rng = np.random.default_rng(6)
    audio, visual, _ = draw(40, rng)
    path = tmp_path_factory.mktemp("models") / "shard0"
    fhmm.save({3: fhmm.FusedHMM().fit(audio, visual)}, path)
    return path


def _damage(saved, tmp_path, array=None, change=None, npz_bytes=None, meta_text=None):
    path = tmp_path / "shard0"
    arrays = dict(np.load(saved.with_suffix(".npz"), allow_pickle=False))
    if array:
        arrays[f"s3/{array}"] = change(arrays[f"s3/{array}"])
    np.savez(path.with_suffix(".npz"), **arrays)
    if npz_bytes is not None:
        path.with_suffix(".npz").write_bytes(npz_bytes)
    path.with_suffix(".json").write_text(meta_text if meta_text is not None
                                         else saved.with_suffix(".json").read_text())
    return path


def _nan_first(a):
    a = a.copy()
    a.flat[0] = np.nan
    return a


def _bad_rows(a):
    a = a.copy()
    a[0] *= 0.5
    return a


@pytest.mark.parametrize("damage, message", [
    (dict(array="a_means", change=_nan_first), "subset 3: array a_means holds NaN"),
    (dict(array="a_means", change=lambda a: a[:, :-1]), "subset 3: array a_vars has shape"),
    (dict(array="a_trans", change=_bad_rows), "array a_trans is not a probability"),
    (dict(array="c_vars", change=lambda a: -a), "array c_vars holds variances <= 0"),
    (dict(npz_bytes=b""), "shard0.npz: not a readable .npz model file"),
    (dict(npz_bytes=b"PK\x03\x04truncated"), "shard0.npz: not a readable .npz model file"),
    (dict(meta_text="[1, 2]"), "shard0.json: model metadata must be an object"),
    (dict(meta_text="{"), "shard0.json: not readable model metadata"),
    (dict(meta_text='{"3": {"params": {}}}'), "shard0.json: subset 3 lacks"),
])
def test_damaged_model_files_are_refused_naming_file_and_array(saved, tmp_path, damage,
                                                                 message):
    path = _damage(saved, tmp_path, **damage)
    with pytest.raises(fhmm.ModelError) as err:
        fhmm.load(path)
    assert message in str(err.value), str(err.value)


@pytest.mark.parametrize("audio_cols, faps, ok", [
    (["a00", "a01", "a02"], ["fap51", "fap52"], True),
    (["a00", "a01", "a02", "a03"], ["fap51", "fap52"], False),     # 4 audio columns, model 3
    (["a00", "a01", "a02"], ["fap51"], False),                     # 1 FAP, model 2
])
def test_model_set_refuses_models_of_another_width(saved, tmp_path, audio_cols, faps, ok):
    """A model set whose models do not match its normalisation's columns is refused on load,
    naming the shard, the subset and both widths (a model of 3 audio features would be fed
    39, or the wrong FAPs)."""
    from avmap.app import modelset
    for ext in (".npz", ".json"):
        (tmp_path / f"shard0{ext}").write_bytes(saved.with_suffix(ext).read_bytes())
    cols = faps + audio_cols
    norm = {"columns": cols, "mean": [0.0] * len(cols), "std": [1.0] * len(cols)}
    modelset.write_manifest(tmp_path, {"shard0": [3]}, {}, 13, norm)
    modelset.write_checksums(tmp_path)
    if ok:
        assert sorted(modelset.open_model_set(tmp_path).models) == [3]
        return
    with pytest.raises(fhmm.ModelError) as err:
        modelset.open_model_set(tmp_path)
    msg = str(err.value)
    assert "shard0.npz: subset 3: 3 audio and 2 visual features" in msg
    assert f"has {len(audio_cols)} and {len(faps)}" in msg


def test_map_adaptation_moves_means_toward_the_data_by_their_weight():
    """Windows from the generating model shifted by +1.5 in every audio and visual feature:
    with a small relevance the adapted means move most of the way, with a huge one they stay
    the pooled model's; variances, weights and transitions stay the prior's."""
    rng = np.random.default_rng(3)
    audio, visual, _ = draw(60, rng)
    prior = fhmm.FusedHMM().fit(audio, visual)
    shifted_a, shifted_v, _ = draw(30, rng)
    shifted_a, shifted_v = shifted_a + 1.5, shifted_v + 1.5
    near = fhmm.map_adapt(prior, shifted_a, shifted_v, tau=1.0)
    far = fhmm.map_adapt(prior, shifted_a, shifted_v, tau=1e9)
    before, after, kept = prior.to_arrays(), near.to_arrays(), far.to_arrays()
    for name in ("a_means", "v_means", "c_means"):
        np.testing.assert_allclose(kept[name], before[name], atol=1e-6)
    shift = (after["a_means"] - before["a_means"]).mean()
    assert 1.0 < shift < 1.6, shift
    busy = after["c_weights"] > 0.2                     # coupling components the data visit
    assert (after["c_means"] - before["c_means"])[busy].mean() > 0.8
    for name in ("a_vars", "a_trans", "v_vars", "v_weights", "c_vars", "c_weights"):
        np.testing.assert_array_equal(after[name], before[name])
    assert near.n_windows_ == 30 and prior.n_windows_ == 60
    assert near.audio_loglik_ > prior.audio_hmm_.score(shifted_a.reshape(-1, 3),
                                                        np.full(30, 13)) / (30 * 13)


@pytest.mark.parametrize("k", [3, 4])
def test_compiled_forward_backward_equals_the_numpy_reductions_bit_for_bit(k):
    """hmm.log_forward_backward against the recursions written with numpy's logaddexp
    reductions (the plain numpy form of hmm.forward_backward), -inf included."""
    rng = np.random.default_rng(k)
    logb = rng.normal(scale=30, size=(200, 13, k)) - 40
    logb[::7, 3, 1] = -np.inf
    trans = np.triu(rng.uniform(size=(k, k)))
    with np.errstate(divide="ignore"):
        logstart, logtrans = np.log(np.eye(k)[0]), np.log(trans / trans.sum(1, keepdims=True))
    alpha, beta = np.empty_like(logb), np.zeros_like(logb)
    alpha[:, 0] = logstart + logb[:, 0]
    for j in range(1, 13):
        alpha[:, j] = np.logaddexp.reduce(alpha[:, j - 1, :, None] + logtrans, axis=-2) \
            + logb[:, j]
    for j in range(11, -1, -1):
        beta[:, j] = np.logaddexp.reduce(logtrans + (logb[:, j + 1] + beta[:, j + 1])[:, None],
                                         axis=-1)
    loglik, gamma, a, b = hmm.forward_backward(logstart, logtrans, logb)
    np.testing.assert_array_equal(loglik, np.logaddexp.reduce(alpha[:, -1], axis=1))
    np.testing.assert_array_equal(a, alpha)
    np.testing.assert_array_equal(b, beta)
    np.testing.assert_allclose(gamma.sum(axis=2), 1.0, rtol=1e-12)


def test_compiled_baum_welch_sums_equal_numpy_log_space_ones():
    """hmm.baum_welch_sums (scaled forward-backward, log space where it underflows) gives
    the E-step sums of the textbook log-space computation with numpy, including a window
    whose only reachable first state is 800 nats below another one."""
    rng = np.random.default_rng(4)
    n, w, k, m, d = 40, 13, 3, 2, 5
    start, trans = fhmm.left_right(k, 0.6)
    with np.errstate(divide="ignore"):
        logpi, loga = np.log(start), np.log(trans)
    logw = np.log(rng.dirichlet(np.ones(m), size=k))
    means = rng.normal(size=(k, m, d)) + 3 * np.arange(k)[:, None, None]
    var = rng.uniform(0.5, 2.0, (k, m, d))
    x = means[np.minimum(np.arange(w) * k // w, k - 1), 0][None] + rng.normal(size=(n, w, d))
    means[1] = 40.0                                  # state 1 far away ...
    x[0, 0] = 40.0                                   # ... and window 0 starts there
    comp = logw + hmm.log_normal_diag(x[:, :, None, None, :], means, var)     # (N, W, K, M)
    b = hmm.logsumexp(comp, axis=3)
    ll, gamma, alpha, beta = hmm.forward_backward(logpi, loga, b)
    with np.errstate(invalid="ignore"):
        xi = np.nan_to_num(np.exp(alpha[:, :-1, :, None] + loga + (b + beta)[:, 1:, None, :]
                                  - ll[:, None, None, None])).sum(axis=(0, 1))
    resp = gamma[..., None] * np.exp(comp - b[..., None])
    prec, const = hmm.gauss_terms(var)
    assert hmm.forward_backward_scaled(
        start, trans, comp[0].max(-1), np.ones((w, k)), *np.empty((3, w, k)), np.empty(w),
        np.empty((0, 0))) == -np.inf                 # window 0 needs the log-space fallback
    total, first, xi_, occ, s1, s2 = hmm.baum_welch_sums(x, start, trans, logpi, loga, logw,
                                                             means, prec, const)
    assert total == pytest.approx(ll.sum(), rel=1e-12) and np.isfinite(ll[0])
    np.testing.assert_allclose(first, gamma[:, 0].sum(0), rtol=1e-10)
    np.testing.assert_allclose(xi_, xi, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(occ, resp.sum(axis=(0, 1)), rtol=1e-10)
    np.testing.assert_allclose(s1, np.einsum("nwkm,nwd->kmd", resp, x), rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(s2, np.einsum("nwkm,nwd->kmd", resp, x ** 2), rtol=1e-10,
                               atol=1e-9)
