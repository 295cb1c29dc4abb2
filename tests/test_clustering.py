"""Subsets: two visual passes, audio sub-classes, the small-data rule."""
import numpy as np

from avmap import clustering, frames, windows
from conftest import process_corpus


def _standardised(results):
    tabs = [t for r, t, q, _ in results if r.split == "train"]
    faps = [c for c in tabs[0].columns if c.startswith("fap")]
    auds = [c for c in tabs[0].columns if c.startswith("a") and c[1:].isdigit()]
    allv = np.concatenate([t[faps].to_numpy()[t["valid"]] for t in tabs])
    alla = np.concatenate([t[auds].to_numpy()[t["valid"]] for t in tabs])
    vis = [(t[faps].to_numpy() - allv.mean(0)) / allv.std(0) for t in tabs]
    aud = [(t[auds].to_numpy() - alla.mean(0)) / alla.std(0) for t in tabs]
    return [t["utterance"].iloc[0] for t in tabs], vis, aud, [t["valid"].to_numpy() for t in tabs]


def test_subsets_cover_every_valid_window_or_count_it(small_corpus):
    utts, vis, aud, valid = _standardised(process_corpus(small_corpus, frames.FrontEndConfig()))
    cfg = clustering.SubsetConfig(n_pass1=8, n_pass2=8, n_audio=3, min_windows=15)
    table, qc = clustering.build_subsets(utts, vis, aud, valid, cfg)
    n_windows = sum(len(windows.valid_centres(v)) for v in valid)
    assert qc["windows"] == n_windows
    assert len(table) + qc["windows_dropped"] == n_windows
    assert qc["pass1_windows"] > 0 and qc["pass2_windows"] > 0
    assert set(table.loc[table["pass"] == 1, "visual_class"]) <= set(range(8))
    assert set(table.loc[table["pass"] == 2, "visual_class"]) <= set(range(8, 16))
    sizes = table.groupby("subset").size()
    assert (sizes >= cfg.min_windows).all() and qc["subsets"] == len(sizes)
    # deterministic
    again, _ = clustering.build_subsets(utts, vis, aud, valid, cfg)
    assert again.equals(table)


def test_long_runs():
    lab = np.array([0, 0, 0, 1, 1, 2, 2, 2, 2])
    np.testing.assert_array_equal(clustering.long_runs(lab, 3),
                                  [1, 1, 1, 0, 0, 1, 1, 1, 1])
