"""Exports for animation tools: Rhubarb mouth cues and ARKit blendshape weights."""
import json

import numpy as np
import pandas as pd
import pytest

from avmap.output import exports


def _stream(proto: np.ndarray, frames=(30, 30, 30)):
    """FAP stream: silence at neutral, ``proto`` held while speaking, silence; and speech."""
    a, b, c = frames
    x = np.zeros((a + b + c, len(exports.FAP_COLUMNS)))
    x[a:a + b] = proto
    speech = np.zeros(a + b + c, bool)
    speech[a:a + b] = True
    return dict(zip(exports.FAP_COLUMNS, x.T)), speech


@pytest.mark.parametrize("shape", sorted(exports.RHUBARB_PROTOTYPES))
def test_each_shape_prototype_gives_its_cue(shape):
    faps, speech = _stream(0.9 * exports.RHUBARB_PROTOTYPES[shape])
    cues = exports.mouth_cues(faps, speech, extended="GX")
    assert cues == [(0.0, 0.3, "X"), (0.3, 0.6, shape), (0.6, 0.9, "X")]


def test_extended_shapes_and_reduced_marker_sets():
    faps, speech = _stream(exports.RHUBARB_PROTOTYPES["G"])
    assert exports.mouth_cues(faps, speech, extended="") == [(0.0, 0.9, "A")]   # no G, no X
    faps, speech = _stream(exports.RHUBARB_PROTOTYPES["D"])
    reduced = {c: faps[c] for c in ("fap51", "fap52", "fap53", "fap54")}    # 4 markers
    assert [c[2] for c in exports.mouth_cues(reduced, speech)] == ["X", "D", "X"]


def test_short_cues_merge_into_their_longer_neighbour():
    d, f = exports.RHUBARB_PROTOTYPES["D"], exports.RHUBARB_PROTOTYPES["F"]
    x = np.vstack([np.repeat(d[None], 20, 0), np.repeat(f[None], 3, 0),
                   np.repeat(d[None], 10, 0), np.repeat(f[None], 20, 0)])
    cues = exports.mouth_cues(dict(zip(exports.FAP_COLUMNS, x.T)), np.ones(len(x), bool))
    assert cues == [(0.0, 0.33, "D"), (0.33, 0.53, "F")]          # the 30 ms F joins the Ds


def test_rhubarb_tsv_and_json_layouts(tmp_path):
    cues = [(0.0, 0.05, "X"), (0.05, 0.27, "D"), (0.27, 0.43, "B"), (0.43, 0.47, "X")]
    exports.write_rhubarb(tmp_path / "hi.tsv", cues, 0.478)
    assert (tmp_path / "hi.tsv").read_text() == "0.00\tX\n0.05\tD\n0.27\tB\n0.43\tX\n0.47\tX\n"
    exports.write_rhubarb(tmp_path / "hi.json", cues, 0.478, "hi.wav")
    text = (tmp_path / "hi.json").read_text()
    assert '{ "start": 0.05, "end": 0.27, "value": "D" }' in text
    body = json.loads(text)
    assert body["metadata"] == {"soundFile": "hi.wav", "duration": 0.47}
    assert [(c["start"], c["end"], c["value"]) for c in body["mouthCues"]] == cues


@pytest.mark.parametrize("name", list(exports.ARKIT_EXTREMES))
def test_arkit_weights_round_trip_each_blendshape(name):
    i = list(exports.ARKIT_EXTREMES).index(name)
    weights = np.array([0.0, 0.3, 0.8, 1.4])                     # 1.4: clipped to 1
    faps = dict(zip(exports.FAP_COLUMNS, (weights[:, None] * exports.ARKIT_BASIS[i]).T))
    got = exports.arkit_weights(faps)
    np.testing.assert_allclose(got[name], np.minimum(weights, 1.0), atol=1e-6)
    others = np.array([v for k, v in got.items() if k != name])
    assert others.max() < 1e-6


def test_arkit_weights_of_a_mixed_pose_and_live_link_layout(tmp_path):
    names = list(exports.ARKIT_EXTREMES)
    mix = 0.5 * exports.ARKIT_BASIS[names.index("JawOpen")] \
        + 0.4 * exports.ARKIT_BASIS[names.index("MouthSmileLeft")]
    got = exports.arkit_weights(dict(zip(exports.FAP_COLUMNS, mix[:, None])))
    assert got["JawOpen"][0] == pytest.approx(0.5) and got["MouthSmileLeft"][0] == \
        pytest.approx(0.4)
    n = exports.write_live_link_csv(tmp_path / "take.csv", {k: np.repeat(v, 130) for k, v in
                                                            got.items()}, 60)
    table = pd.read_csv(tmp_path / "take.csv", dtype={"Timecode": str})
    assert n == 130 and list(table.columns) == ["Timecode", "BlendShapeCount",
                                                *exports.LIVE_LINK_COLUMNS]
    assert (table["BlendShapeCount"] == 61).all() and len(exports.LIVE_LINK_COLUMNS) == 61
    assert list(table["Timecode"][[0, 59, 60, 129]]) == ["00:00:00:00.000", "00:00:00:59.000",
                                                        "00:00:01:00.000", "00:00:02:09.000"]
    assert table["JawOpen"].iloc[0] == pytest.approx(0.5) and table["EyeBlinkLeft"].eq(0).all()
