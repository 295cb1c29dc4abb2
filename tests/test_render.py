"""Lip drawing from FAP streams: the contour, animations and frame strips."""
import subprocess

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from avmap.output import render


def _height(curves):
    return curves[..., 1].max(axis=-1) - curves[..., 1].min(axis=-1)


def test_contour_is_the_neutral_lip_without_motion_and_opens_with_the_lower_lip():
    still = render.contour({"fap52": np.zeros(3)})
    np.testing.assert_allclose(still, np.repeat(render.NEUTRAL_CURVE[None], 3, 0))
    assert np.allclose(still[:, 0], still[:, -1])                      # closed
    open_ = render.contour({"fap52": np.array([0.0, -300.0])})        # lower lip down
    assert _height(open_)[1] > _height(open_)[0] + 5                   # mm


def test_points_without_a_fap_follow_their_neighbours():
    # only the mid-lips and corners (a reduced marker set): the lip still opens as a whole
    full = render.contour({"fap52": np.array([-300.0]), "fap57": np.array([-300.0]),
                           "fap58": np.array([-300.0])})
    reduced = render.contour({"fap52": np.array([-300.0]), "fap53": np.zeros(1)})
    assert _height(reduced)[0] > _height(render.contour({"fap53": np.zeros(1)}))[0] + 3
    assert abs(_height(reduced)[0] - _height(full)[0]) < 3


def test_animation_and_strip_files(tmp_path):
    t = np.arange(60) * 0.01 + 0.0125
    tracks = [("a", t, {"fap51": np.zeros(60), "fap52": -200 * np.sin(t * 10)}),
              ("b", t, {"fap51": np.zeros(60), "fap52": np.zeros(60)})]
    wav = (np.sin(np.arange(8000) * 0.1), 16000)
    n = render.animate(tracks, tmp_path / "a.gif", fps=20, wav=wav)
    gif = Image.open(tmp_path / "a.gif")
    assert n == gif.n_frames == 13                 # 0, 0.05, ..., 0.6 s at 20 fps
    on_grid = [("c", np.arange(10) / 20, {"fap52": np.zeros(10)})]      # a .fap's frame times
    assert render.animate(on_grid, tmp_path / "c.gif", fps=20) == 10      # the last one kept
    render.strip(tracks, tmp_path / "s.png", np.array([0.1, 0.2, 0.3]))
    assert Image.open(tmp_path / "s.png").size[0] > 200
    with pytest.raises(ValueError, match="gif or .mp4"):
        render.animate(tracks, tmp_path / "a.avi")


def test_the_inner_lip_follows_the_outer_and_closes():
    outer = render.control_points({"fap51": np.array([0.0, 0.0, 200.0]),
                                   "fap52": np.array([0.0, -300.0, 100.0])})
    base = render.control_map(["fap51", "fap52"])[0]
    inner = render.inner_points(outer, base)
    up, down = render.VERTICAL_PAIRS[0]
    assert inner[0, up, 1] == inner[0, down, 1]                      # at rest: closed
    assert inner[1, up, 1] - inner[1, down, 1] == pytest.approx(
        outer[1, up, 1] - outer[1, down, 1] - (base[up, 1] - base[down, 1]))   # opens with it
    assert inner[2, up, 1] == inner[2, down, 1]                      # pressed: closed, no overlap
    geometry = render.drawing_geometry(["fap51", "fap52"])
    assert np.allclose(geometry["inner_base"], render.INNER_BASE, atol=1e-4)


def test_blitted_frames_redraw_the_lips_and_cursor_of_each_frame():
    """Each frame shows its own lip curve and cursor over the static figure drawn once: the
    red pixels of the face panel span the lip opening of that frame, the cursor (red, in the
    waveform panel) moves right with time, and nothing else changes between frames."""
    t = np.linspace(0, 1, 11)
    opening = -300 * np.sin(np.pi * t)                         # closed, open, closed
    curves = [render.mouth({"fap52": opening})]
    wav = (np.sin(np.arange(16000) * 0.05), 16000)
    frames = list(render.frame_images(["a"], curves, t, wav, 0.0, 1.1, dpi=70))
    assert len(frames) == 11 and frames[0].dtype == np.uint8 and frames[0].shape[2] == 4
    red = [(f[..., 0] > 150) & (f[..., 1] < 90) & (f[..., 2] < 90) for f in frames]
    split = int(frames[0].shape[0] * 0.6)                     # face panel above, wave below
    heights = [np.ptp(np.flatnonzero(r[:split].any(axis=1))) for r in red]
    assert np.corrcoef(heights, -opening)[0, 1] > 0.95
    # the mouth opening is painted dark between the lips, none when they close
    dark = [int(((f[..., 0] < 90) & (f[..., 1] < 50) & (f[..., 2] < 50))[:split].sum())
            for f in frames]
    assert dark[0] == dark[-1] and dark[5] - dark[0] > 200        # frame 0: the frame's text
    assert np.corrcoef(dark, -opening)[0, 1] > 0.95
    cursor_x = [np.flatnonzero(r[split:].any(axis=0)).mean() for r in red]
    assert np.all(np.diff(cursor_x) > 0)
    changed = np.zeros(frames[0].shape[:2], bool)
    for f in frames[1:]:
        changed |= (f != frames[0]).any(axis=2)
    moving = np.zeros_like(changed)
    for r in red:
        moving |= r
    ys, xs = np.nonzero(changed)
    my, mx = np.nonzero(moving)
    assert ys.min() >= my.min() - 3 and ys.max() <= my.max() + 3      # only near the red parts
    assert xs.min() >= mx.min() - 3 and xs.max() <= mx.max() + 3


def _probe(path):
    """ffmpeg's description of a media file's streams (it prints them to stderr)."""
    return subprocess.run([render.ffmpeg(), "-hide_banner", "-i", str(path)],
                          capture_output=True, text=True).stderr


def test_mp4_carries_h264_video_and_the_audio_in_sync(tmp_path):
    """The MP4 a browser plays: H.264 yuv420p video, AAC sound; decoded back, the sound is the
    input's segment [start, end] without a shift (lips are judged against it)."""
    rate = 16000
    t = np.arange(100) * 0.01 + 0.0125
    tracks = [("a", t, {"fap52": -200 * np.sin(t * 10)})]
    rng = np.random.default_rng(0)
    x = np.zeros(rate)
    for k in range(5):                                     # clicks every 0.2 s: easy to align
        x[int((0.1 + 0.2 * k) * rate):][:80] = rng.normal(0, 0.5, 80)
    n = render.animate(tracks, tmp_path / "a.mp4", fps=25, wav=(x, rate), start=0.2, end=1.0)
    info = _probe(tmp_path / "a.mp4")
    assert "Video: h264" in info and "yuv420p" in info and "Audio: aac" in info, info
    assert n == 21
    raw = subprocess.run([render.ffmpeg(), "-loglevel", "error", "-i", str(tmp_path / "a.mp4"),
                          "-f", "s16le", "-ac", "1", "-ar", str(rate), "-"],
                         capture_output=True, check=True).stdout
    back = np.frombuffer(raw, np.int16) / 32768.0
    seg = x[int(0.2 * rate):int(1.0 * rate)]
    m = min(len(back), len(seg))
    assert m > 0.75 * len(seg)
    lags = np.arange(-800, 801)
    corr = [np.dot(back[max(0, k):m + min(0, k)], seg[max(0, -k):m - max(0, k)]) for k in lags]
    assert abs(lags[int(np.argmax(corr))]) <= rate // 100               # within 10 ms


def test_tracks_from_tables_name_what_is_missing(tmp_path):
    table = pd.DataFrame({"utterance": ["u1"] * 3 + ["u2"] * 3, "method": "m", "frame":
                          [0, 1, 2] * 2, "fap51": np.arange(6.0)})
    path = tmp_path / "synth.parquet"
    table.to_parquet(path)
    times, faps = render.load_tracks(path, "u2:m")
    np.testing.assert_allclose(faps["fap51"], [3, 4, 5])
    np.testing.assert_allclose(times, [0.0125, 0.0225, 0.0325])
    with pytest.raises(ValueError, match="several methods"):
        render.load_tracks(path, "u2")
    with pytest.raises(ValueError, match="several utterances"):
        render.load_tracks(path)
    with pytest.raises(ValueError, match="no rows"):
        render.load_tracks(path, "u9:m")


def test_invalid_frames_are_left_blank():
    curves = render.contour({"fap52": np.array([0.0, np.nan, -100.0])})
    assert np.isnan(curves[1]).all() and np.isfinite(curves[[0, 2]]).all()


def test_waveform_envelope_keeps_every_peak_of_the_segment():
    rate = 1000.0
    x = np.sin(np.arange(5000) / 7.0) * np.linspace(0, 1, 5000)
    x[2345] = 1.5                                            # a click inside [1, 4] s
    t, lo, hi = render.waveform_envelope(x, rate, 1.0, 4.0, bins=100)
    seg = x[1000:4001]
    assert len(t) == 100 and t[0] == 1.0 and t[-1] < 4.0
    assert hi.max() == 1.5 == seg.max() and lo.min() == seg.min()
    assert (lo <= hi).all()
    t, lo, hi = render.waveform_envelope(x, rate, 1.0, 1.005, bins=100)   # 6 samples
    assert len(t) == 6 and np.array_equal(lo, hi)
