"""The pipeline through a real Slurm (Debian's slurm-wlm), with the profile users get.

A one-node cluster is brought up by tests/slurm/up.sh where that can run (root, apt-get; CI
does it); elsewhere these tests skip with its reason. The partition, the account and the job
status command this cluster needs are given on the command line, as a user of another cluster
would give theirs, not edited into the profile.
"""
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO
from test_pipeline import _config

SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))
SITE = ["--default-resources", "slurm_partition=main", "--slurm-no-account",
        "--slurm-status-command", "squeue",
        # a quiet one-node cluster answers at once: poll it often (site tuning, not profile)
        "--slurm-init-seconds-before-status-checks", "1", "--seconds-between-status-checks",
        "2"]


@pytest.fixture(scope="module")
def cluster():
    """A running one-node Slurm cluster, or a skip saying why there is none; stopped again
    after the module's tests when this fixture started it (one that was up before is left
    as it was)."""
    res = subprocess.run(["bash", str(REPO / "tests" / "slurm" / "up.sh")],
                         capture_output=True, text=True, timeout=600)
    if res.returncode == 77:
        pytest.skip(res.stderr.strip())
    assert res.returncode == 0, res.stdout + res.stderr
    yield res.stdout.strip()
    if not res.stdout.startswith("slurm cluster already up"):
        subprocess.run(["bash", str(REPO / "tests" / "slurm" / "down.sh")],
                       capture_output=True, text=True, timeout=120)


def _through_slurm(workdir: Path, *args: str, snakefile: Path = REPO / "Snakefile"):
    return subprocess.run([SNAKEMAKE, "-s", str(snakefile), "-d", str(workdir), "--profile",
                           str(REPO / "workflow" / "profiles" / "slurm"), *SITE, *args],
                          capture_output=True, text=True, timeout=1800)


def _declared(log: str) -> dict[str, dict]:
    """Per submitted Slurm job id: its rule and the resources Snakemake gave it, from the
    run's log (one "rule X:" block per job, then "submitted with SLURM jobid J")."""
    blocks, out = {}, {}
    for block in re.split(r"\n(?=\[[A-Z][a-z]{2} [A-Z][a-z]{2} )", log):
        rule = re.search(r"^(?:local)?rule (\w+):", block, re.M)
        job = re.search(r"^\s+jobid: (\d+)", block, re.M)
        res = re.search(r"^\s+resources: (.*)$", block, re.M)
        if rule and job and res:
            threads = re.search(r"^\s+threads: (\d+)", block, re.M)
            values = dict(kv.split("=", 1) for kv in res.group(1).split(", "))
            blocks[job.group(1)] = {"rule": rule.group(1), "mem_mb": int(values["mem_mb"]),
                                    "runtime": int(values["runtime"]),
                                    "threads": int(threads.group(1)) if threads else 1}
    for job, slurm_id in re.findall(r"Job (\d+) has been submitted with SLURM jobid (\d+)", log):
        out[slurm_id] = blocks[job]
    return out


def _scontrol(job_id: str) -> dict[str, str]:
    text = subprocess.run(["scontrol", "show", "job", "-o", job_id], capture_output=True,
                          text=True, check=True).stdout
    return dict(kv.split("=", 1) for kv in text.split() if "=" in kv)


@pytest.mark.slow
def test_the_pipeline_through_slurm_equals_a_local_run(cluster, tmp_path):
    slurm, local = tmp_path / "slurm", tmp_path / "local"
    for d in (slurm, local):
        d.mkdir()
        _config(d, sentences=2, repetitions=3, test_sentences=1)
    res = _through_slurm(slurm, "--until", "evaluate")
    assert res.returncode == 0, (res.stdout + res.stderr)[-3000:]
    jobs = _declared(res.stdout + res.stderr)
    rules = {j["rule"] for j in jobs.values()}
    assert {"demo_corpus", "prepare_batch", "visual_classes", "audio_subclasses",
            "train_shard", "baselines", "hybrid", "synthesize"} <= rules
    assert not rules & {"prepare_summary", "training_summary", "evaluate"}     # localrules
    for slurm_id, want in jobs.items():          # each rule's resources reached Slurm
        got = _scontrol(slurm_id)
        assert got["JobState"] == "COMPLETED" and got["Comment"].startswith(
            f"rule_{want['rule']}"), got
        hours, minutes, _ = map(int, got["TimeLimit"].split(":"))
        assert hours * 60 + minutes == want["runtime"], (want, got["TimeLimit"])
        assert got["MinMemoryNode"] == f"{want['mem_mb']}M", (want, got["MinMemoryNode"])
        assert int(got["NumCPUs"]) == want["threads"], (want, got["NumCPUs"])
    assert (slurm / "results" / "logs" / "train" / "shard0.log").stat().st_size > 0
    res = subprocess.run([SNAKEMAKE, "-s", str(REPO / "Snakefile"), "-d", str(local),
                          "--cores", "2", "--until", "evaluate"], capture_output=True,
                         text=True, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    assert (slurm / "results" / "metrics.csv").read_bytes() == \
        (local / "results" / "metrics.csv").read_bytes()


@pytest.mark.slow
def test_a_job_over_its_time_limit_is_ended_by_slurm_and_retried_once(cluster, tmp_path):
    shutil.copy(REPO / "tests" / "slurm" / "time_limit.smk", tmp_path / "Snakefile")
    res = _through_slurm(tmp_path, snakefile=tmp_path / "Snakefile")
    out = res.stdout + res.stderr
    assert res.returncode != 0 and not (tmp_path / "slept.txt").exists()
    ids = re.findall(r"has been submitted with SLURM jobid (\d+)", out)
    assert len(ids) == 2                                 # the profile's retries: 1
    for job_id in ids:
        got = _scontrol(job_id)
        assert got["JobState"] == "TIMEOUT" and got["TimeLimit"] == "00:01:00", got
    assert out.count("SLURM status is: 'TIMEOUT'") == 2
