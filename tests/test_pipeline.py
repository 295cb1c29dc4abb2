"""The Snakemake workflow: DAG, a small end-to-end run, and reruns limited to what changed."""
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml

from conftest import REPO

SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))


def _snakemake(workdir: Path, *args: str) -> subprocess.CompletedProcess:
    cmd = [SNAKEMAKE, "-s", str(REPO / "Snakefile"), "-d", str(workdir), "--cores", "2", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=900,
                          env={**os.environ, "PYTHONUNBUFFERED": "1"})


def _jobs(out: str) -> dict[str, int]:
    """Job counts from a (dry-)run's summary table."""
    return {m.group(1): int(m.group(2))
            for m in re.finditer(r"^(\w+)\s+(\d+)$", out, flags=re.M) if m.group(1) != "total"}


def _config(workdir: Path, **demo) -> Path:
    cfg = yaml.safe_load((REPO / "config.yaml").read_text())
    cfg["corpus"]["demo"].update(demo)
    (workdir / "config.yaml").write_text(yaml.safe_dump(cfg))
    return workdir / "config.yaml"


def test_dry_run_of_the_default_config_shows_the_dag(tmp_path):
    shutil.copy(REPO / "config.yaml", tmp_path / "config.yaml")
    res = _snakemake(tmp_path, "-n")
    assert res.returncode == 0, res.stderr
    jobs = _jobs(res.stdout + res.stderr)
    assert jobs["demo_corpus"] == 1 and jobs["prepare_utterance"] == 12 * 5 + 3
    assert jobs["prepare_summary"] == 1


def test_small_pipeline_end_to_end_and_targeted_reruns(tmp_path):
    _config(tmp_path, sentences=2, repetitions=3, test_sentences=1)
    res = _snakemake(tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    qc = pd.read_csv(tmp_path / "results" / "qc" / "frames.csv")
    assert len(qc) == 7 and (qc["status"] == "ok").all()
    table = pd.read_parquet(tmp_path / "results" / "frames" / "s001_r1.parquet")
    assert {"utterance", "frame", "time", "valid", "fap51", "a38"} <= set(table.columns)
    assert (tmp_path / "logs" / "prepare" / "s001_r1.log").exists()

    # nothing to do when nothing changed
    res = _snakemake(tmp_path, "-n")
    assert "Nothing to be done" in res.stdout + res.stderr

    # a front-end value reruns the front end, not the corpus
    cfg = yaml.safe_load((tmp_path / "config.yaml").read_text())
    cfg["frontend"]["lowpass_hz"] = 12.0
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg))
    jobs = _jobs(_snakemake(tmp_path, "-n").stdout)
    assert "demo_corpus" not in jobs and jobs["prepare_utterance"] == 7


def test_one_bad_utterance_does_not_stop_the_others(tmp_path):
    _config(tmp_path, sentences=1, repetitions=3, test_sentences=1)
    assert _snakemake(tmp_path, "--until", "demo_corpus").returncode == 0
    (tmp_path / "results" / "corpus" / "wav" / "s001_r2.wav").write_bytes(b"not a wav")
    res = _snakemake(tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    qc = pd.read_csv(tmp_path / "results" / "qc" / "frames.csv").set_index("utterance")
    assert qc.loc["s001_r2", "status"] == "failed"
    assert "s001_r2.wav" in qc.loc["s001_r2", "error"]
    assert (qc.drop("s001_r2")["status"] == "ok").all()
    assert "s001_r2" in res.stderr and "1 failed" in res.stderr
