"""The realism mechanisms of the demo corpus: each moves its statistic as it should."""
import numpy as np
import pandas as pd
import pytest

from avmap import corpus
from avmap.demo import generator, realism
from avmap.evaluation import corpus_stats
from avmap.frontend import frames

# one dry speaker: what each mechanism does, apart from how speakers differ
SIZE = dict(seed=3, sentences=4, repetitions=5, test_sentences=2, gaps_per_file=0,
            spikes_per_file=0, long_gap_fraction=0.0, speakers=[{"name": "solo", "seed": 3}])


def _stats(root, **settings):
    generator.generate(root, generator.DemoConfig(**SIZE, **settings))
    rows = corpus.read_manifest(root / "manifest.csv")
    table, qc = frames.process_batch(rows, root, frames.FrontEndConfig())
    assert (qc["status"] == "ok").all(), qc["error"].tolist()
    return corpus_stats.corpus_statistics(table, corpus_stats.take_groups(rows))


@pytest.fixture(scope="module")
def stats(tmp_path_factory):
    """Statistics of the realistic corpus, of the clean one, and with each mechanism off."""
    out = {"realistic": _stats(tmp_path_factory.mktemp("realistic")),
           "clean": _stats(tmp_path_factory.mktemp("clean"), realism="clean")}
    for m in realism.MECHANISMS:
        out[m] = _stats(tmp_path_factory.mktemp(m), **{m: False})
    return out


# mechanism switched off -> (statistic, +1 if it must rise, -1 if it must fall)
EXPECTED = {
    "styles": ("style_amplitude", +1),                 # validation as loud as training
    "take_variation": ("consistency_r", +1),           # takes of a sentence agree more
    "independent_articulators": ("r_53_54", +1),       # the corners move together
    "anticipation": ("width_speed_lag_ms", -1),        # lips lead the sound less
    "posture": ("end_posture", -1),                    # takes end where they started
    "loose_coupling": ("start_motion", -1),            # still lips before the speech
}


@pytest.mark.parametrize("mechanism", realism.MECHANISMS)
def test_turning_a_mechanism_off_moves_its_statistic(stats, mechanism):
    key, sign = EXPECTED[mechanism]
    on, off = stats["realistic"][key], stats[mechanism][key]
    assert sign * (off - on) > 0, (mechanism, key, on, off)


def test_the_realistic_corpus_is_further_from_a_time_warp_than_the_clean_one(stats):
    real, clean = stats["realistic"], stats["clean"]
    assert clean["consistency_r"] > 0.95 and real["consistency_r"] < 0.75
    assert clean["r_51_52"] > 0.95 and real["r_51_52"] < 0.4
    assert clean["end_posture"] < 0.1 and real["end_posture"] > 0.4
    assert real["ridge_test_acc"] < clean["ridge_test_acc"]


def test_clean_realism_turns_every_mechanism_off():
    cfg = generator.DemoConfig(realism="clean", styles=True)
    assert not any(getattr(cfg.realism_switches(), m) for m in realism.MECHANISMS)
    with pytest.raises(ValueError, match="realism 'dirty' is not one of"):
        generator.DemoConfig.from_dict({"realism": "dirty"})


def test_styles_hold_out_one_style_for_validation():
    plan = [(s, r, "validation" if r == 5 else "train") for s in (1, 2) for r in range(1, 6)]
    plan += [(3, 1, "test")]
    styles = realism.assign_styles(plan, np.random.default_rng(0), True)
    for s in (1, 2):
        train = [st for (sent, r, split), st in zip(plan, styles) if sent == s and split == "train"]
        assert sorted(train) == sorted(realism.TRAIN_STYLES)     # four reps, four styles
    assert {st for (_, _, split), st in zip(plan, styles) if split == "validation"} == \
        {realism.HELD_OUT_STYLE}
    assert styles[-1] in realism.TRAIN_STYLES
    assert realism.STYLES[realism.HELD_OUT_STYLE].gain < 0.75 * np.mean(
        [realism.STYLES[s].gain for s in realism.TRAIN_STYLES])


def test_corpus_stats_compare_and_dtw():
    i, j = corpus_stats.dtw_path(np.arange(5.0)[:, None], np.repeat(np.arange(5.0), 2)[:, None])
    assert (i[0], j[0]) == (0, 0) and (i[-1], j[-1]) == (4, 9)
    assert np.all(np.diff(i) >= 0) and np.all(np.diff(j) >= 0)
    table = corpus_stats.compare({"consistency_r": 0.6, "r_53_54": 0.9})
    row = table.set_index("statistic")
    assert row.loc["consistency_r", "close"] and not row.loc["r_53_54", "close"]
    assert row.loc["r_53_54", "real_low"] == pytest.approx(0.3)      # 25 % of the mean
    assert not row.loc["hf_pct", "close"]                            # missing = not close
    assert set(table["statistic"]) == set(corpus_stats.REAL_SPEECH)
    assert isinstance(corpus_stats.format_table(table), str)
    assert pd.isna(table.set_index("statistic").loc["hf_pct", "value"])
