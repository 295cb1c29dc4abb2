"""Shared fixtures: small demo corpora generated once per test session."""
import json
from pathlib import Path

import numpy as np
import pytest

from avmap import corpus
from avmap.demo import generator
from avmap.frontend import frames

REPO = Path(__file__).resolve().parents[1]
VENDOR = REPO.parent / "shared" / "fixtures" / "c3d-vendor"

SMALL = dict(seed=7, sentences=2, repetitions=3, test_sentences=1, realism="clean")


@pytest.fixture(scope="session")
def small_corpus(tmp_path_factory):
    """15 utterances of 5 speakers (4 adaptation takes), full marker set, 75 Hz mocap, 44.1 kHz
    audio."""
    out = tmp_path_factory.mktemp("corpus_full")
    generator.generate(out, generator.DemoConfig(**SMALL, long_gap_fraction=0.5))
    return out


@pytest.fixture(scope="session")
def reduced_corpus(tmp_path_factory):
    """Reduced marker set (8.1-8.4, no head markers), 250 Hz mocap, 48 kHz audio."""
    out = tmp_path_factory.mktemp("corpus_reduced")
    generator.generate(out, generator.DemoConfig(**SMALL, marker_set="reduced", mocap_rate=250.0,
                                             audio_rate=48000))
    return out


def process_corpus(root: Path, cfg: frames.FrontEndConfig):
    """Run the front end on every utterance; returns [(row, table, qc, truth npz)]."""
    out = []
    for row in corpus.read_manifest(root / "manifest.csv"):
        table, qc = frames.process_utterance(row.utterance, row.split, root / row.c3d,
                                             root / row.wav, cfg)
        out.append((row, table, qc, np.load(root / "truth" / f"{row.utterance}.npz")))
    return out


def toy_model_set(wav: Path, out: Path):
    """A model set in ``out`` of three toy subsets (random-walk lips) on the audio of ``wav``,
    its manifest written, no checksums yet; returns (samples, rate) of the WAV."""
    from avmap.app import modelset
    from avmap.frontend import features, windows
    from avmap.model import fhmm
    x, rate = features.read_wav(wav)
    feats = features.mfcc39(x, rate, "centred")
    mean, std = feats.mean(axis=0), feats.std(axis=0)
    z = (feats - mean) / std
    faps = [f"fap{n}" for n in range(51, 61)]
    visual = np.cumsum(np.random.default_rng(0).normal(size=(len(z), len(faps))), axis=0) * 0.1
    c = windows.valid_centres(np.ones(len(z), bool))
    aw, vw = windows.stack(z, c, 13), windows.stack(visual, c, 13)
    fhmm.save({s: fhmm.FusedHMM(n_iter=3, random_state=s).fit(aw[s::3], vw[s::3])
               for s in range(3)}, out / "shard0")
    norm = {"columns": faps + list(features.FEATURE_COLUMNS),
            "mean": [0.0] * len(faps) + mean.tolist(), "std": [50.0] * len(faps) + std.tolist(),
            "deltas": "centred", "audio_rate": rate}
    modelset.write_manifest(out, {"shard0": [0, 1, 2]}, {}, 13, norm)
    return x, rate


def float32_tolerance(values: np.ndarray, terms: int) -> float:
    """Absolute tolerance on results that went through float32 sums of ``terms`` products
    (the window MLP): the standard rounding bound, terms x float32's machine epsilon, times
    the results' magnitude. Which bits round depends on the BLAS kernel the CPU selects and
    on the arrays' shapes, so two computations of the same float32 product may differ by
    that much, never more."""
    return terms * float(np.finfo(np.float32).eps) * float(np.max(np.abs(values)))


def truth_meta(root: Path, utt: str) -> dict:
    return json.loads((root / "truth" / f"{utt}.json").read_text())
