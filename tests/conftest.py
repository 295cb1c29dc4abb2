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


def float32_tolerance(values: np.ndarray, terms: int) -> float:
    """Absolute tolerance on results that went through float32 sums of ``terms`` products
    (the window MLP): the standard rounding bound, terms x float32's machine epsilon, times
    the results' magnitude. Which bits round depends on the BLAS kernel the CPU selects and
    on the arrays' shapes, so two computations of the same float32 product may differ by
    that much, never more."""
    return terms * float(np.finfo(np.float32).eps) * float(np.max(np.abs(values)))


def truth_meta(root: Path, utt: str) -> dict:
    return json.loads((root / "truth" / f"{utt}.json").read_text())
