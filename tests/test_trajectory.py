"""Trajectory generation (MLPG) from the inverted windows' Gaussians."""
import numpy as np
import pytest
import pandas as pd

from avmap.frontend import frames
from avmap.synthesis import trajectory


def _dense(mean, prec, q1, q2, m1=None, m2=None):
    """The MLPG solution of one dimension by a dense solve of the normal equations (dynamic
    means m1, m2 (T - 2,) for frames 1..T-2, zero by default)."""
    t = len(mean)
    d1, d2 = np.zeros((t - 2, t)), np.zeros((t - 2, t))
    for r, c in enumerate(range(1, t - 1)):
        d1[r, [c - 1, c + 1]] = [-0.5, 0.5]
        d2[r, [c - 1, c, c + 1]] = [1.0, -2.0, 1.0]
    q1, q2 = (np.reshape(q, (-1, 1)) for q in (q1, q2))     # a scalar or one per row
    a = np.diag(prec) + d1.T @ (q1 * d1) + d2.T @ (q2 * d2)
    m1 = np.zeros(t - 2) if m1 is None else m1
    m2 = np.zeros(t - 2) if m2 is None else m2
    return np.linalg.solve(a, prec * mean + d1.T @ (q1[:, 0] * m1) + d2.T @ (q2[:, 0] * m2))


def test_mlpg_equals_a_dense_solve_and_smooths():
    rng = np.random.default_rng(0)
    mean, prec = rng.normal(size=(40, 3)), rng.uniform(0.2, 3.0, size=(40, 3))
    dyn = np.array([[5.0, 0.5, 50.0], [2.0, 0.1, 20.0]])
    out = trajectory.mlpg(mean, prec, dyn)
    for k in range(3):
        np.testing.assert_allclose(out[:, k], _dense(mean[:, k], prec[:, k], *dyn[:, k]),
                                   atol=1e-10)
    rough = lambda x: np.abs(np.diff(x, axis=0)).mean(0)
    assert np.all(rough(out) < rough(mean))
    assert rough(out)[2] < rough(out)[1]                 # stronger dynamics, smoother
    np.testing.assert_allclose(trajectory.mlpg(mean, prec, dyn * 0), mean, atol=1e-12)


def test_mlpg_with_per_frame_dynamic_gaussians_equals_a_dense_solve():
    rng = np.random.default_rng(3)
    t = 25
    m0, p0 = rng.normal(size=(t, 2)), rng.uniform(0.2, 3.0, size=(t, 2))
    m1, p1 = rng.normal(size=(t, 2)), rng.uniform(0.5, 5.0, size=(t, 2))
    m2, p2 = rng.normal(size=(t, 2)), rng.uniform(0.5, 5.0, size=(t, 2))
    out = trajectory.mlpg_dynamic((m0, p0), (m1, p1), (m2, p2))
    for k in range(2):
        np.testing.assert_allclose(out[:, k], _dense(m0[:, k], p0[:, k], p1[1:-1, k],
                                                     p2[1:-1, k], m1[1:-1, k], m2[1:-1, k]),
                                   atol=1e-10)
    short = rng.normal(size=(2, 2))
    np.testing.assert_array_equal(trajectory.mlpg_dynamic((short, 1.0), (0.0, 1.0),
                                                          (0.0, 1.0)), short)


def test_windows_combine_by_precision():
    means = np.zeros((5, 3, 1))
    prec = np.ones((5, 3, 1))
    means[:, 0], prec[:, 0] = 1.0, 3.0       # the first frame of every window: mean 1, prec 3
    m, p = trajectory.combine(means, prec)
    # frame 2 is covered by the windows centred on 1, 2 (mean 0, prec 1) and 3 (its first)
    assert m[2, 0] == np.float64(3.0 * 1.0) / (3.0 + 1.0 + 1.0)
    assert p[2, 0] == (3.0 + 1.0 + 1.0) / 3


@pytest.mark.parametrize("predicted", [None, np.array([[20.0, 9.0], [30.0, 7.0]])])
def test_fixed_lag_equals_offline_when_it_sees_everything_and_uses_no_later_window(predicted):
    rng = np.random.default_rng(1)
    win, prec = rng.normal(size=(60, 13, 2)), rng.uniform(0.5, 2.0, size=(60, 13, 2))
    dyn = np.array([[4.0, 1.0], [1.0, 0.5]])
    off = trajectory.offline(win, prec, dyn, predicted)
    np.testing.assert_allclose(trajectory.fixed_lag(win, prec, dyn, 70, 70, predicted), off,
                               atol=1e-8)
    lag = trajectory.fixed_lag(win, prec, dyn, 6, predicted=predicted)
    for t in (0, 5, 31, 59):      # the definition: frame t of the MLPG over t - 30 .. t + 6
        lo, hi = max(0, t - 30), min(60, t + 7)
        m, p = trajectory.combine(win, prec, lo, hi, last_centre=t + 6 - 6)
        if predicted is None:
            ref = trajectory.mlpg(m, p, dyn)
        else:                     # the windows' deltas, where one covers a frame inside
            m1, m2, n = trajectory.window_deltas(win, lo, hi, last_centre=t)
            assert n[0] > 0 and (n[-1] == 0 or t + 6 >= 59)     # frame t + 6: an edge
            ref = trajectory.mlpg_dynamic((m, p), (m1, np.where(n > 0, predicted[0], dyn[0])),
                                          (m2, np.where(n > 0, predicted[1], dyn[1])))
        np.testing.assert_allclose(lag[t], ref[t - lo], atol=1e-10)
    later = win.copy()
    later[40:] += 10.0                                   # windows centred from frame 40 on
    moved = trajectory.fixed_lag(later, prec, dyn, 6, predicted=predicted)
    np.testing.assert_array_equal(moved[:34], lag[:34])
    assert not np.allclose(moved[34:], lag[34:])


def _covering_reference(means, prec, last):
    """Per frame and dimension, from the windows centred on c <= last that cover it, written
    out plainly: (static mean, mean precision, mean delta, mean delta-delta, inner count)."""
    t_count, w, d = means.shape
    h = w // 2
    out = np.zeros((5, t_count, d))
    for f in range(t_count):
        cover = [c for c in range(f - h, f + h + 1) if 0 <= c < t_count and c <= last]
        if not cover:                           # beyond the last centre's reach: not compared
            continue
        pos = [f - c + h for c in cover]
        p = np.array([prec[c, k] for c, k in zip(cover, pos)])
        m = np.array([means[c, k] for c, k in zip(cover, pos)])
        out[0, f], out[1, f] = (p * m).sum(0) / p.sum(0), p.mean(0)
        inner = [(c, k) for c, k in zip(cover, pos) if 0 < k < w - 1]
        if inner:
            out[2, f] = np.mean([0.5 * (means[c, k + 1] - means[c, k - 1]) for c, k in inner], 0)
            out[3, f] = np.mean([means[c, k + 1] - 2 * means[c, k] + means[c, k - 1]
                                 for c, k in inner], 0)
        out[4, f] = len(inner)
    return out


@pytest.mark.parametrize("last", [None, 30, 5])
def test_covering_gaussians_equal_a_plain_computation(last):
    rng = np.random.default_rng(2)
    win, prec = rng.normal(size=(40, 13, 3)), rng.uniform(0.5, 2.0, size=(40, 13, 3))
    ref = _covering_reference(win, prec, 40 if last is None else last)
    lo, hi = (0, 40) if last is None else (0, last + 7)        # frames some window covers
    m, p = trajectory.combine(win, prec, lo, hi, last_centre=last)
    m1, m2, n = trajectory.window_deltas(win, lo, hi, last_centre=last)
    for got, want in zip((m, p, m1, m2, n[:, 0]), ref[:, lo:hi]):
        np.testing.assert_allclose(got if got.ndim == 2 else got[:, None],
                                   want if got.ndim == 2 else want[:, :1], atol=1e-12)


def test_window_deltas_are_the_mean_of_the_covering_windows_inner_differences():
    win = np.zeros((5, 3, 1))
    win[:, :, 0] = [[0.0, 1.0, 4.0]] * 5          # every window: delta 2, delta-delta 2 inside
    win[2, :, 0] = [0.0, 0.0, 0.0]
    m1, m2, n = trajectory.window_deltas(win)
    # frame 2 is inside only the window centred on 2 (position 1 of 0..2)
    assert n[:, 0].tolist() == [1, 1, 1, 1, 1] and m1[2, 0] == 0.0 and m1[1, 0] == 2.0
    assert m2[3, 0] == 2.0


def test_visual_dynamics_of_a_known_signal():
    t = np.arange(200)
    table = pd.DataFrame({"utterance": "u", "valid": True, "fap51": np.sin(0.1 * t)})
    dyn = frames.visual_dynamics([table], ["fap51"])
    x = np.sin(0.1 * t)
    assert np.isclose(dyn["delta_var"]["fap51"], (((x[2:] - x[:-2]) / 2)).var())
    table.loc[50, "valid"] = False                       # its neighbours' deltas are left out
    assert frames.visual_dynamics([table], ["fap51"])["delta_var"]["fap51"] != \
        dyn["delta_var"]["fap51"]
