"""Metrics, baselines and the report on small known data."""
import re

import numpy as np
import pandas as pd
import pytest

from avmap.evaluation import scoring
from avmap.model import network
from avmap.report import document
from avmap.synthesis import baselines, methods


def test_nmse_and_acc_as_the_paper_defines_them():
    v = np.array([0.0, 1.0, 2.0, 3.0])
    assert scoring.nmse(v, v) == 0 and scoring.acc(v, v) == pytest.approx(1)
    assert scoring.nmse(np.full(4, v.mean()), v) == pytest.approx(1)   # the mean predictor
    assert scoring.nmse(v + 1, v) == pytest.approx(1 / np.var(v))
    assert scoring.acc(-v, v) == pytest.approx(-1) and scoring.acc(2 * v + 5, v) == pytest.approx(1)
    assert methods.delay_ms(6) == pytest.approx(112.5) and np.isinf(methods.delay_ms(None))
    assert methods.delay_ms(6, "causal") == pytest.approx(72.5)
    with pytest.raises(ValueError, match="deltas"):
        methods.delay_ms(6, "future")


def test_delay_follows_the_front_end():
    assert methods.delay_ms(6, "centred", "mfcc") == pytest.approx(112.5)
    # the live encoder's columns need its 80 ms hop and one 20 ms state after a frame
    assert methods.delay_ms(6, "centred", "mfcc+whisper-base-live") == pytest.approx(160.0)
    assert methods.delay_ms(12, "causal", "whisper-base-live") == pytest.approx(220.0)
    assert methods.delay_ms(6, "causal", "whisper-base") > 3000     # offline: 4 s chunks


def test_streaming_default_keeps_to_its_delay_budget():
    from avmap.synthesis import methods, synthesize

    names = [m.name for m in methods.selected("core") if m.candidate]
    order = ["fhmmi-hybrid-trajectory", "fhmmi-hybrid-overlap-add",
             "fhmmi-hybrid-trajectory-lag"]
    ranked = order + [n for n in names if n not in order]
    table = pd.DataFrame({"method": ranked, "fap": "mean", "split": "validation",
                          "mse": np.arange(len(ranked)) / 10, "acc": 0.5})
    cfg = synthesize.SynthesisConfig()
    # the MFCCs: the best method is offline, the best streamable one within 172.5 ms streams
    assert scoring.default_methods(table, cfg, 6) == ("fhmmi-hybrid-trajectory",
                                                      "fhmmi-hybrid-overlap-add")
    # the live encoder: overlap-add would take 220 ms; the best within the budget streams
    live = scoring.default_methods(table, cfg, 6, audio="mfcc+whisper-base-live")
    assert live == ("fhmmi-hybrid-trajectory", "fhmmi-hybrid-trajectory-lag")
    anything = synthesize.SynthesisConfig(stream_max_delay_ms=None)
    assert scoring.default_methods(table, anything, 6, audio="mfcc+whisper-base-live")[1] \
        == "fhmmi-hybrid-overlap-add"
    # no streamable candidate within the budget: the fastest one
    tight = synthesize.SynthesisConfig(stream_max_delay_ms=50.0)
    fastest = scoring.default_methods(table, tight, 6)[1]
    assert methods.get(fastest).lookahead(6) == min(
        methods.get(n).lookahead(6) for n in names if methods.get(n).streamable)


def test_metrics_table_uses_valid_frames_only_and_picks_the_best():
    truth = pd.DataFrame({"utterance": "u", "frame": range(6), "split": "validation",
                          "valid": [True] * 5 + [False], "fap51": [0, 1, 2, 3, 4, 100.0]})
    good = pd.DataFrame({"utterance": "u", "frame": range(6), "method": "a",
                         "fap51": [0, 1, 2, 3, 4, 0.0]})
    bad = good.assign(method="b", fap51=[4, 3, 2, 1, 0, 100.0])
    m = scoring.metrics(pd.concat([good, bad]), truth, ["fap51"])
    row = m.set_index(["method", "fap"])
    assert row.loc[("a", "fap51"), "mse"] == pytest.approx(0)
    assert row.loc[("b", "fap51"), "acc"] == pytest.approx(-1)
    assert (m["frames"] == 5).all()
    assert scoring.best_method(m, ["a", "b"]) == "a"


def test_gmm_regression_recovers_a_nonlinear_map():
    rng = np.random.default_rng(0)
    x = rng.uniform(-2, 2, size=(3000, 3))
    y = np.stack([np.tanh(2 * x[:, 0]), x[:, 1] ** 2], axis=1) + 0.05 * rng.normal(size=(3000, 2))
    model = baselines.GMMRegression(n_components=12, pca_dims=3).fit(x, y)
    xt = rng.uniform(-1.8, 1.8, size=(500, 3))
    yt = np.stack([np.tanh(2 * xt[:, 0]), xt[:, 1] ** 2], axis=1)
    err = np.sqrt(((model.predict(xt) - yt) ** 2).mean(axis=0))
    assert (err < 0.2).all(), err
    assert (err < 0.5 * yt.std(axis=0)).all()


def test_report_figures_and_page():
    frames_ = pd.DataFrame({"utterance": np.repeat(["v1", "t1"], 50), "frame": np.tile(range(50), 2),
                            "time": np.tile(np.arange(50) * 0.01 + 0.0125, 2),
                            "split": np.repeat(["validation", "test"], 50), "valid": True,
                            "fap51": np.sin(np.arange(100) / 5), "fap52": np.cos(np.arange(100) / 5)})
    preds = frames_[["utterance", "frame", "fap51", "fap52"]].assign(method="fhmmi-middle")
    preds = pd.concat([preds, preds.assign(method="ridge", fap51=np.sin(np.arange(100) / 5 + 1))])
    metrics = scoring.metrics(preds, frames_, ["fap51", "fap52"])
    metrics["delay_ms"] = 112.5
    fqc = pd.DataFrame({"utterance": ["v1", "t1"], "split": ["validation", "test"],
                        "status": ["ok", "ok"], "error": "", "frames": 50, "frames_invalid": 0,
                        "gaps_filled": 1, "long_gaps": 0, "spikes_repaired": 2, "nan_samples": 0,
                        "markers_dropped": 0})
    tqc = pd.DataFrame({"status": ["trained", "merged into subset 1"]})
    wav = (np.sin(np.arange(8000) / 7) * 0.1, 16000)
    page, pngs = document.build(document.ReportInputs({"k1": 0.8}, fqc, tqc, metrics,
                                                  "fhmmi-middle", frames_, preds,
                                                  wavs={"v1": wav, "t1": wav}))
    assert pngs["traces"][:4] == b"\x89PNG" and pngs["bars"][:4] == b"\x89PNG"
    assert "1 / 1 takes (validation / test)" in page              # the splits it has
    for text in ("Fig. 1", "Fig. 2", "fhmmi-middle (default)", "ridge",
                 "Within 112.5 ms: the best FHMM method, fhmmi-middle, is ahead of ridge"):
        assert text in page
    # read top to bottom: results first, the figures, the players, the configuration last
    order = [page.index(x) for x in ("Results at a glance", "Fig. 1", "Watch and listen",
                                     "<summary>Configuration")]
    assert order == sorted(order) and page.count("class='avmap-player'") == 2
    assert "Ablation" not in page                 # the core set only: no ablation table
    # a run of every method adds the ablation table; the figures stay with the core set
    extra = preds[preds["method"] == "ridge"].assign(method="fhmmi-causal")
    wide = scoring.metrics(pd.concat([preds, extra]), frames_, ["fap51", "fap52"])
    wide["delay_ms"] = 112.5
    page2, _ = document.build(document.ReportInputs({"k1": 0.8}, fqc, tqc, wide, "fhmmi-middle",
                                                frames_, pd.concat([preds, extra])))
    assert "Ablation: every method" in page2
    glance = page2[page2.index("Results at a glance"):page2.index("Fig. 1:")]
    assert "fhmmi-causal" not in glance and "fhmmi-causal" in page2
    assert "<script>" in page
    assert not re.search(r"<(script|link|img)[^>]+(src|href)=['\"]https?:", page)  # no CDN


def test_amplitude_and_step_ratios_show_flat_and_jumpy_output():
    t = np.arange(200)
    wave = np.sin(2 * np.pi * t / 50)
    truth = pd.DataFrame({"utterance": "u", "frame": t, "split": "test", "valid": True,
                          "fap51": wave})
    flat = pd.DataFrame({"utterance": "u", "frame": t, "method": "flat", "fap51": 0.3 * wave})
    jumpy = flat.assign(method="jumpy", fap51=np.repeat(wave[::10], 10))   # holds, then jumps
    m = scoring.metrics(pd.concat([flat, jumpy]), truth, ["fap51"]).set_index(["method", "fap"])
    assert m.loc[("flat", "fap51"), "amplitude"] == pytest.approx(0.3)
    assert m.loc[("flat", "fap51"), "step_ratio"] == pytest.approx(0.3)
    assert m.loc[("flat", "fap51"), "acc"] == pytest.approx(1)           # ACC cannot tell
    assert m.loc[("jumpy", "fap51"), "step_ratio"] > 3
    assert m.loc[("jumpy", "mean"), "step_ratio"] == m.loc[("jumpy", "fap51"), "step_ratio"]


def test_gmm_mlpg_recovers_a_known_linear_gaussian_mapping():
    rng = np.random.default_rng(3)
    a = np.array([[1.0, -0.5, 0.2], [0.3, 0.8, -1.0]])

    def utterance(n=300):
        t = np.arange(n)[:, None]
        x = np.sin(2 * np.pi * t * rng.uniform(0.005, 0.03, 3) + rng.uniform(0, 6, 3))
        return x + 0.02 * rng.normal(size=x.shape), x @ a.T

    xs, ys = zip(*[utterance() for _ in range(8)])
    x = np.concatenate([u[1:-1] for u in xs])
    y = np.concatenate([np.hstack([v[1:-1], (v[2:] - v[:-2]) / 2, v[2:] - 2 * v[1:-1] + v[:-2]])
                        for v in ys])
    model = baselines.GMMMLPG(n_components=1, pca_dims=3).fit(x, y)
    xt, yt = utterance()
    pred = model.predict(xt)
    assert pred.shape == yt.shape
    assert np.abs(pred - yt).max() < 0.1 and min(np.corrcoef(pred[:, k], yt[:, k])[0, 1]
                                                 for k in range(2)) > 0.99
    # smoother than the frame-wise conditional means of the same model
    framewise = model.gaussians(xt)[0][:, :2]
    assert np.abs(np.diff(pred, axis=0)).mean() < np.abs(np.diff(framewise, axis=0)).mean()


def test_bootstrap_intervals_hold_the_estimate_and_pair_the_draws():
    rng = np.random.default_rng(4)
    truth, preds = [], []
    for u in range(12):
        v = rng.normal(size=80)
        truth.append(pd.DataFrame({"utterance": f"u{u}", "frame": range(80), "split": "test",
                                   "valid": True, "fap51": v}))
        noise = rng.normal(size=80)
        preds.append(pd.DataFrame({"utterance": f"u{u}", "frame": range(80), "method": "good",
                                   "fap51": v + 0.5 * noise}))
        preds.append(preds[-1].assign(method="worse", fap51=v + 0.5 * noise + rng.normal(size=80)))
    truth, preds = pd.concat(truth), pd.concat(preds)
    ci = scoring.bootstrap(preds, truth, ["fap51"], {"test": "worse"}, n_boot=300)
    row = ci.set_index("method")
    m = scoring.metrics(preds, truth, ["fap51"]).set_index(["method", "fap"])
    assert row.loc["good", "acc"] == pytest.approx(m.loc[("good", "mean"), "acc"])
    assert row.loc["good", "mse"] == pytest.approx(m.loc[("good", "mean"), "mse"])
    for key in ("acc", "mse"):
        assert (ci[f"{key}_lo"] <= ci[key]).all() and (ci[key] <= ci[f"{key}_hi"]).all()
    assert row.loc["good", "d_acc_lo"] > 0                 # clearly better, paired
    assert row.loc["worse", "d_acc"] == 0 and row.loc["worse", "d_acc_hi"] == 0


def test_by_budget_keeps_each_familys_best_within_the_delay():
    rows = [("fhmmi-middle", 112.5, 0.3), ("fhmmi-overlap-add", 172.5, 0.5),
            ("ridge", 112.5, 0.4), ("gmm-mlpg", np.inf, 0.6), ("gmm", 112.5, 0.35)]
    m = pd.DataFrame([{"method": n, "split": s, "fap": "mean", "acc": a, "mse": 1 - a,
                       "delay_ms": d} for n, d, a in rows for s in ("validation", "test")])
    t = scoring.by_budget(m, budgets=(112.5, np.inf)).set_index(["budget_ms", "family"])
    assert t.loc[(112.5, "FHMM"), "method"] == "fhmmi-middle"
    assert t.loc[(np.inf, "FHMM"), "method"] == "fhmmi-overlap-add"
    assert t.loc[(112.5, "GMM"), "method"] == "gmm" and t.loc[(np.inf, "GMM"), "method"] == "gmm-mlpg"


def test_utterance_ridge_picks_the_penalty_by_held_out_utterances():
    """Windows one frame apart are near copies: a smooth input with a noisy target. CV over
    utterances prefers more regularisation than the noise-fitting smallest penalty, and its
    fit equals sklearn's Ridge at the chosen penalty."""
    from sklearn.linear_model import Ridge
    from avmap.synthesis.baselines import UtteranceRidge
    rng = np.random.default_rng(0)
    n, d = 40, 30
    x = np.cumsum(rng.normal(size=(8 * n, d)), axis=0) * 0.1        # autocorrelated input
    w = np.zeros((d, 2))
    w[:3] = rng.normal(size=(3, 2))
    y = x @ w + rng.normal(size=(8 * n, 2)) * 2.0
    groups = np.repeat(np.arange(8), n)
    m = UtteranceRidge(alphas=(1e-3, 1.0, 10.0, 100.0, 1e4)).fit(x, y, groups)
    assert m.alpha_ > 1e-3 and np.argmin(m.cv_mse_) == list(m.alphas).index(m.alpha_)
    ref = Ridge(alpha=m.alpha_).fit(x, y)
    np.testing.assert_allclose(m.predict(x), ref.predict(x), rtol=1e-6, atol=1e-8)


def test_gmm_baselines_fit_on_an_even_stride_of_at_most_gmm_max_frames():
    assert len(network.even_stride(20911, 40000)) == 20911          # the demo: every frame
    pick = network.even_stride(211282, 40000)                       # paper scale
    assert len(pick) <= 40000 and np.all(np.diff(pick) == 6) and pick[0] == 0
    assert len(network.even_stride(100, 10)) == 10 and len(network.even_stride(101, 10)) == 10


def _takes_with_copies(rng, n_takes=10, copies=2, frames=60, da=12):
    """A frame set whose visual frames are each take's own random offset, unrelated to its
    audio's own random offset (nothing carries over from take to take), each take followed by
    ``copies`` near copies (the same lips, its audio plus a little noise) as augmentation
    gives."""
    from avmap.frontend import windows
    utts, sources, audio, visual = [], [], [], []
    for t in range(n_takes):
        a = rng.normal(size=(frames, da)) * 0.3 + rng.normal(size=da)
        v = np.tile(rng.normal(size=2), (frames, 1)) + 0.1 * rng.normal(size=(frames, 2))
        for c in range(copies + 1):
            utts.append(f"t{t}" + (f".aug{c}" if c else ""))
            sources.append(f"t{t}")
            audio.append(a + (0.05 * rng.normal(size=a.shape) if c else 0))
            visual.append(v)
    return windows.FrameSet(utts, ["train"] * len(utts), visual, audio,
                            [np.ones(frames, bool)] * len(utts), ["fap51", "fap52"],
                            [f"a{i}" for i in range(da)], np.zeros(2), np.ones(2),
                            sources=sources)


def test_held_out_folds_keep_a_take_with_its_augmented_copies():
    """Folds over utterances put a take's copies in the folds beside it, so every held-out
    take is memorised from its copies: the ridge's cross-validation then picks a small
    penalty (10 of 0.1 .. 1e5) though nothing generalises. Folds by source take see that and
    pick the largest."""
    fs = _takes_with_copies(np.random.default_rng(3))
    x, _, _, utterance = baselines.training_pairs(fs, 13)
    groups = fs.source_ids()[utterance]
    fold = network.folds(groups, 5)
    assert all(len(np.unique(fold[groups == g])) == 1 for g in np.unique(groups))
    assert len(np.unique(fold)) == 5
    cfg = baselines.BaselineConfig(ridge_alphas=(0.1, 10.0, 1000.0, 1e5), mlp_hidden=8,
                                   mlp_pca_dims=16)
    ridge = baselines.fit(fs, cfg, which=("ridge",))[0]["ridge"]
    assert ridge.alpha_ == 1e5
