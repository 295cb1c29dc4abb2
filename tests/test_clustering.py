"""Subsets: two visual passes, audio sub-classes, the small-data rule."""
import dataclasses

import numpy as np
import pandas as pd
import pytest

from avmap.frontend import frames, windows
from avmap.model import clustering, training
from conftest import process_corpus


@pytest.fixture(scope="module")
def frameset(small_corpus, tmp_path_factory):
    out = tmp_path_factory.mktemp("frames")
    paths, qcs = [out / "b0.parquet", out / "b1.parquet"], [out / "b0.csv", out / "b1.csv"]
    done = process_corpus(small_corpus, frames.FrontEndConfig())
    for batch, table, qc in ((done[:3], paths[0], qcs[0]), (done[3:], paths[1], qcs[1])):
        pd.concat([t for _, t, _, _ in batch]).to_parquet(table)
        pd.DataFrame([q for _, _, q, _ in batch]).to_csv(qc, index=False)
    _, norm = frames.summarise(qcs, paths)
    return windows.load_frames(paths, norm), norm


def test_load_frames_standardises_with_training_statistics(frameset):
    fs, norm = frameset
    assert set(fs.splits) == {"train"} and len(fs.utterances) == 4
    allv = np.concatenate([v[ok] for v, ok in zip(fs.visual, fs.valid)])
    np.testing.assert_allclose(allv.mean(axis=0), 0, atol=1e-6)
    np.testing.assert_allclose(allv.std(axis=0), 1, atol=1e-6)
    assert fs.audio[0].shape[1] == 39 and fs.visual[0].shape[1] == 10


def test_subsets_cover_every_valid_window_or_count_it(frameset):
    fs, _ = frameset
    cfg = clustering.ClusteringConfig(n_pass1=8, n_pass2=8, n_audio=3, min_windows=15)
    visual, qc = clustering.visual_classes(fs, cfg)
    n_windows = sum(len(windows.valid_centres(v)) for v in fs.valid)
    assert qc["windows"] == n_windows == len(visual)
    assert qc["pass1_windows"] > 0 and qc["pass2_windows"] > 0
    assert set(visual.loc[visual["pass"] == 1, "visual_class"]) <= set(range(8))
    assert set(visual.loc[visual["pass"] == 2, "visual_class"]) <= set(range(8, 16))
    table, subqc = clustering.audio_subclasses(fs, visual, cfg)
    left_out = subqc.loc[subqc["status"].str.startswith("class left out"), "windows"].sum()
    assert len(table) + left_out == n_windows
    sizes = table.groupby("subset").size()
    assert (sizes >= cfg.min_windows).all()
    kept = subqc[subqc["status"] == "kept"]
    assert sorted(kept["subset"]) == sorted(sizes.index)
    # a sub-class that is merged names the subset that took its windows
    for status in subqc.loc[subqc["status"].str.startswith("merged"), "status"]:
        assert int(status.split()[-1]) in sizes.index
    # deterministic, and the same in 2 processes
    again, _ = clustering.audio_subclasses(fs, clustering.visual_classes(fs, cfg)[0], cfg)
    assert again.equals(table)
    two, two_qc = clustering.audio_subclasses(fs, visual, cfg, jobs=2)
    assert two.equals(table) and two_qc.equals(subqc)


def test_long_runs():
    lab = np.array([0, 0, 0, 1, 1, 2, 2, 2, 2])
    np.testing.assert_array_equal(clustering.long_runs(lab, 3),
                                  [1, 1, 1, 0, 0, 1, 1, 1, 1])


def test_train_shard_trains_every_subset_and_caps_large_ones(frameset):
    fs, _ = frameset
    cfg = clustering.ClusteringConfig(n_pass1=4, n_pass2=4, n_audio=2, min_windows=15)
    table, _ = clustering.audio_subclasses(fs, clustering.visual_classes(fs, cfg)[0], cfg)
    tcfg = training.FhmmConfig(n_iter=5, shard_size=8, max_windows=60)
    models, qc = training.train_shard(fs, table, 0, tcfg)
    assert sorted(models) == sorted(table["subset"].unique()) == sorted(qc["subset"])
    assert (qc["status"] == "trained").all()
    big = qc["windows"] > 60
    assert big.any() and (qc.loc[big, "windows_used"] == 60).all()
    assert (qc.loc[~big, "windows_used"] == qc.loc[~big, "windows"]).all()
    assert all(models[s].n_windows_ == n for s, n in zip(qc["subset"], qc["windows_used"]))
    assert not qc["map_adapted"].any()
    # MAP: every subset is its visual class's pooled model adapted to its windows
    adapted, qc_map = training.train_shard(fs, table, 0,
                                           dataclasses.replace(tcfg, map_tau=10.0))
    assert sorted(adapted) == sorted(models) and qc_map["map_adapted"].all()
    for s in adapted:
        a, b = adapted[s].to_arrays(), models[s].to_arrays()
        assert a["a_means"].shape == b["a_means"].shape and not np.allclose(a["a_means"],
                                                                            b["a_means"])
    vc = table.groupby("subset")["visual_class"].first()
    same = [s for s in adapted if (vc == vc[s]).sum() > 1]
    s0, s1 = same[0], next(s for s in same[1:] if vc[s] == vc[same[0]])
    np.testing.assert_array_equal(adapted[s0].to_arrays()["a_vars"],
                                  adapted[s1].to_arrays()["a_vars"])    # one pooled prior


def test_class_shards_balance_the_training_windows_and_cover_every_class():
    import pandas as pd
    sizes = {0: [5000, 4000], 1: [30, 30], 2: [900], 3: [800], 4: [700], 5: [20] * 5}
    rows = [(vc, vc * 6 + a) for vc, subs in sizes.items() for a, n in enumerate(subs)
            for _ in range(n)]
    table = pd.DataFrame(rows, columns=["visual_class", "subset"])
    shards = training.class_shards(table, 3, max_windows=3000)
    assert sorted(shards) == list(sizes) and set(shards.values()) == {0, 1, 2}
    load = np.zeros(3)
    for vc, s in shards.items():
        load[s] += sum(min(n, 3000) for n in sizes[vc])
    assert sorted(load) == [1060, 1500, 6000]           # the big class alone, the rest spread
    assert shards == training.class_shards(table.sample(frac=1, random_state=0), 3, 3000)


def test_unconverged_component_hmms_are_counted():
    import pandas as pd
    qc = pd.DataFrame({"status": ["trained", "trained", "merged into subset 1"],
                       "audio_converged": [True, False, None],
                       "visual_converged": [False, False, None]})
    assert training.unconverged(qc) == "1 / 2 of 2"
    assert training.unconverged(pd.DataFrame({"status": ["class left out"]})) == "-"
