"""MPEG-4 .fap files: writer and reader round trip; the reader against a hand-written file."""
import numpy as np
import pytest

from avmap.output import fapfile


def test_round_trip_keeps_whole_fapu_values_and_masks(tmp_path):
    rng = np.random.default_rng(0)
    tracks = {n: rng.normal(scale=200, size=40) for n in range(51, 61)}
    tracks[55][5:20] = np.nan                     # a long gap: mask bit unset
    tracks[56][5:9] = np.nan                      # a short one: interpolated, counted
    path = tmp_path / "take one.fap"
    assert fapfile.write(path, tracks, fps=25) == 4
    back = fapfile.read(path)
    assert back["name"] == "take_one" and back["fps"] == 25
    np.testing.assert_array_equal(back["frames"], np.arange(40))
    assert sorted(back["faps"]) == list(range(51, 61))
    filled = tracks[56].copy()
    filled[5:9] = np.interp(np.arange(5, 9), [4, 9], [filled[4], filled[9]])
    for n, v in {**tracks, 56: filled}.items():
        np.testing.assert_array_equal(back["faps"][n], np.rint(v))
    lines = path.read_text().splitlines()
    assert lines[1] == "2.1 take_one 25 40"
    mask = lines[2].split()
    assert len(mask) == 68 and mask[50:60] == ["1"] * 10 and set(mask[:50] + mask[60:]) == {"0"}
    assert lines[2 * 5 + 2].split()[54] == "0"    # frame 5's mask lacks FAP 55
    assert lines[2 * 5 + 2].split()[55] == "1"    # and has FAP 56, filled


@pytest.mark.parametrize("fps, frames, message", [(0, 5, "1..1000"), (40000, 5, "1..1000"),
                                                  (25, 0, "no frame to write")])
def test_writer_refuses_what_players_cannot_read(tmp_path, fps, frames, message):
    with pytest.raises(ValueError, match=message):
        fapfile.write(tmp_path / "x.fap", {51: np.zeros(frames)}, fps)


def test_reader_follows_the_format_definition(tmp_path):
    # written by hand: a comment, FAP 1 (viseme: 4 values) and FAPs 3 and 51 set
    mask = ["0"] * 68
    mask[0] = mask[2] = mask[50] = "1"
    text = "\n".join(["# hand-written", "2.1 hello 30 2", " ".join(mask), "0 3 7 40 1 120 -15",
                      " ".join(mask), "1 3 7 60 1 130 -20"]) + "\n"
    path = tmp_path / "hello.fap"
    path.write_text(text)
    out = fapfile.read(path)
    assert out["fps"] == 30 and list(out["frames"]) == [0, 1]
    np.testing.assert_array_equal(out["viseme"], [[3, 7, 40, 1], [3, 7, 60, 1]])
    np.testing.assert_array_equal(out["faps"][3], [120, 130])
    np.testing.assert_array_equal(out["faps"][51], [-15, -20])


@pytest.mark.parametrize("value", ["inf", "nan", "0", "-10"])
def test_stream_chunk_is_checked_before_any_work(tmp_path, capsys, value):
    from avmap.app import cli
    code = cli.main(["stream", "--models", str(tmp_path / "none"), "--wav",
                     str(tmp_path / "none.wav"), "--out", str(tmp_path / "x.csv"),
                     "--chunk-ms", value])
    assert code == 2 and f"--chunk-ms {float(value)}: a chunk holds some audio" \
        in capsys.readouterr().err


@pytest.mark.parametrize("args, message", [
    (["--fps", "0"], "--fps 0: the frame rate must be 1..1000"),
    (["--fps", "-5"], "--fps -5: the frame rate must be 1..1000"),
    (["--start", "3", "--end", "2"], "--end 2.0: after --start 3.0"),
    (["--start", "nan"], "--start nan: a time (s) >= 0"),
    (["--strip-frames", "0"], "--strip-frames 0: at least 1 frame"),
])
def test_render_options_are_checked_before_any_work(tmp_path, capsys, args, message):
    from avmap.app import cli
    code = cli.main(["render", "--faps", str(tmp_path / "none.csv"), "--out",
                     str(tmp_path / "x.gif"), *args])
    assert code == 2 and message in capsys.readouterr().err


@pytest.mark.parametrize("text, message", [
    ("2.0 x 25 0\n", "version 2.0"),
    ("2.1 x 25 2\n" + "0 " * 68 + "\n0\n", "announces 2 frames"),
    ("2.1 x 25 1\n" + "1 " * 68 + "\n0 1 2\n", "values expected"),
])
def test_malformed_files_are_named_with_the_problem(tmp_path, text, message):
    path = tmp_path / "bad.fap"
    path.write_text(text)
    with pytest.raises(fapfile.FapFileError, match=message) as err:
        fapfile.read(path)
    assert "bad.fap" in str(err.value)


def test_resample_to_a_chosen_frame_rate():
    times = np.arange(100) * 0.01 + 0.0125          # avmap's 100 fps frame stamps
    values = np.column_stack([times * 10, -times])
    grid, out = fapfile.resample(times, values, 25)
    np.testing.assert_allclose(grid, np.arange(26) / 25)
    assert len(out) == 26                            # frames at 0, 0.04, ..., 1.0 s
    np.testing.assert_allclose(out[1:, 0], np.arange(1, 26) * 0.4)
    assert out[0, 0] == pytest.approx(0.125)         # before the first stamp: held


@pytest.mark.parametrize("args, message", [
    (["--fps", "-5"], "--fps -5: the frame rate must be 1..1000"),
    (["--fps", "0"], "--fps 0: the frame rate must be 1..1000"),
    (["--block", "0"], "--block 0: a block holds at least 1 frame"),
    (["--out", "{tmp}/x.txt"], "--format faps writes .csv / .parquet / .fap"),
    (["--out", "{tmp}/x.csv", "--format", "rhubarb"], "--format rhubarb writes .tsv"),
    (["--out", "{tmp}/x.csv", "--jobs", "0"], "--jobs 0: at least 1 thread"),
    (["--max-iter", "0"], "--max-iter 0: the EM needs at least 1 iteration"),
    (["--tol", "-1"], "--tol -1.0: the EM's tolerance must be > 0"),
    (["--k1", "nan"], "--k1 nan: an EM weight must be a finite number >= 0"),
    (["--k1", "-5"], "--k1 -5.0: an EM weight must be a finite number >= 0"),
    (["--k2", "inf"], "--k2 inf: an EM weight must be a finite number >= 0"),
    (["--k1", "0", "--k2", "0"], "--k1 0.0 --k2 0.0: at least one EM weight must be positive"),
    (["--out", "{tmp}/no/such/x.csv"], "does not exist"),
])
def test_synthesize_options_are_checked_before_any_work(tmp_path, capsys, args, message):
    from avmap.app import cli
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    out = [] if "--out" in args else ["--out", str(tmp_path / "x.csv")]
    # no model set and no WAV exist: the options must be refused first
    code = cli.main(["synthesize", "--models", str(tmp_path / "none"), "--wav",
                     str(tmp_path / "none.wav"), *out, *args])
    assert code == 2 and message in capsys.readouterr().err


@pytest.mark.parametrize("text, message", [
    ("2.1 x 0 1\n" + "0 " * 68 + "\n0\n", "frame rate 0 is not a positive number"),
    ("2.1 x -25 1\n" + "0 " * 68 + "\n0\n", "frame rate -25 is not a positive number"),
    ("2.1 x nan 1\n" + "0 " * 68 + "\n0\n", "frame rate nan is not a positive number"),
    ("2.1 x 25 0\n", "the header announces 0 frames"),
])
def test_reader_explains_bad_headers(tmp_path, text, message):
    path = tmp_path / "bad.fap"
    path.write_text(text)
    with pytest.raises(fapfile.FapFileError, match=message):
        fapfile.read(path)


def test_render_explains_binary_files_and_files_without_lip_faps(tmp_path):
    from avmap.output import render
    binary = tmp_path / "bin.fap"
    binary.write_bytes(bytes(range(256)))
    with pytest.raises(fapfile.FapFileError, match="not a text FAP file"):
        render.load_tracks(binary)
    other = tmp_path / "brows.fap"
    fapfile.write(other, {31: np.zeros(5)}, 25)
    with pytest.raises(ValueError, match="no outer-lip FAP .51-60. to draw; the file sets FAPs .31."):
        render.load_tracks(other)


def test_frames_resampled_a_block_at_a_time_are_those_of_the_whole_take():
    """Resampler interpolates each block with the frame before it: the frames k / fps of the
    whole take, bit for bit, whatever the blocks."""
    from avmap.frontend import features
    from avmap.output import tables

    rng = np.random.default_rng(3)
    values = np.cumsum(rng.normal(size=(517, 3)), axis=0)
    times = features.frame_times(len(values))
    for fps in (25, 30, 60, 100, 7):
        grid, whole = fapfile.resample(times, values, fps)
        r = tables.Resampler(fps, times[-1])
        cuts = np.sort(rng.choice(np.arange(1, 517), 9, replace=False))
        parts = [r.push(t, v, last=k == len(cuts)) for k, (t, v) in
                 enumerate(zip(np.split(times, cuts), np.split(values, cuts)))]
        np.testing.assert_array_equal(np.concatenate([t for t, _ in parts]), grid)
        np.testing.assert_array_equal(np.vstack([v for _, v in parts]), whole)


@pytest.mark.parametrize("name, fps", [("t.csv", None), ("t.csv", 30), ("t.parquet", None),
                                       ("t.fap", None)])
def test_tracks_written_a_block_at_a_time_are_the_whole_takes_table(tmp_path, name, fps):
    """write_tracks writes the blocks as they come: the table of the whole take (CSV with its
    header once, 3 decimals; Parquet; .fap at 25 fps by default), the frames counted."""
    import pandas as pd

    from avmap.frontend import features
    from avmap.output import tables

    rng = np.random.default_rng(6)
    values = rng.normal(scale=100, size=(431, 2))
    columns = ["fap51", "fap52"]
    path = tmp_path / name
    n, filled = tables.write_tracks(path, columns, np.split(values, [1, 50, 300]), len(values),
                                    fps)
    times = features.frame_times(len(values))
    if name.endswith(".fap"):
        grid, want = fapfile.resample(times, values, 25)
        back = fapfile.read(path)
        assert n == len(grid) and filled == 0 and back["fps"] == 25
        np.testing.assert_array_equal(back["faps"][52], np.rint(want[:, 1]))
        return
    want = fapfile.resample(times, values, fps) if fps else (times, values)
    table = pd.DataFrame(want[1], columns=columns)
    table.insert(0, "time", np.round(want[0], 6))
    table.insert(0, "frame", np.arange(len(table)))
    assert n == len(table)
    if name.endswith(".csv"):
        whole = tmp_path / "whole.csv"
        table.to_csv(whole, index=False, float_format="%.3f")
        assert path.read_bytes() == whole.read_bytes()
    else:
        pd.testing.assert_frame_equal(pd.read_parquet(path), table)
    with pytest.raises(ValueError, match="300 frames given of 431"):
        tables.write_tracks(tmp_path / "short.csv", columns, [values[:300]], 431)
