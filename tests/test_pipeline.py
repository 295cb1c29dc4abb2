"""The Snakemake workflow: DAG, a small end-to-end run, and reruns limited to what changed."""
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import c3d
import numpy as np
import pandas as pd
import pytest
import yaml
from scipy.io import wavfile
from scipy.signal import resample_poly

from avmap.app import cli, modelset
from avmap.demo import generator, speakers
from avmap.frontend import features
from avmap.model import fhmm
from avmap.output import browser, fapfile, rhubarb
from avmap.report import adaptation as adaptation_curve
from avmap.synthesis import methods as registry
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


SMALL_CLUSTERS = {"n_pass1": 6, "n_pass2": 6, "n_audio": 3, "min_windows": 15}


def _config(workdir: Path, methods: str = "core", **demo) -> Path:
    cfg = yaml.safe_load((REPO / "config.yaml").read_text())
    # espeak-ng's voices alone: the same corpus whether or not Festival is installed
    cfg["corpus"]["demo"]["speakers"] = [dict(d) for d in speakers.DEFAULT_SPEAKERS]
    cfg["corpus"]["demo"].update(demo)
    cfg["synthesis"]["methods"] = methods
    cfg["clustering"].update(SMALL_CLUSTERS)
    cfg["fhmm"].update(shard_size=4, n_iter=10)
    cfg["utterances_per_job"] = 3
    (workdir / "config.yaml").write_text(yaml.safe_dump(cfg))
    return workdir / "config.yaml"


def _default_batches() -> int:
    """The default config's front-end jobs: ceil(takes / utterances_per_job), the takes of
    the speakers whose voices are installed (125 with espeak-ng's alone, 64 per job: 2)."""
    cfg = yaml.safe_load((REPO / "config.yaml").read_text())
    takes = generator.plan(generator.DemoConfig.from_dict(cfg["corpus"]["demo"]))
    return -(-len(takes) // cfg["utterances_per_job"])


def test_dry_run_of_the_default_config_shows_the_dag(tmp_path):
    shutil.copy(REPO / "config.yaml", tmp_path / "config.yaml")
    res = _snakemake(tmp_path, "-n")
    assert res.returncode == 0, res.stderr
    jobs = _jobs(res.stdout + res.stderr)
    assert jobs["demo_corpus"] == 1 and jobs["prepare_batch"] == _default_batches()
    assert jobs["prepare_summary"] == 1 and jobs["visual_classes"] == 1
    assert jobs["train_shard"] == 8 and jobs["training_summary"] == 1


@pytest.mark.parametrize("profile", ["slurm", "cluster-generic"])
def test_cluster_profiles_build_the_dag(tmp_path, profile):
    shutil.copy(REPO / "config.yaml", tmp_path / "config.yaml")
    res = subprocess.run([SNAKEMAKE, "-s", str(REPO / "Snakefile"), "-d", str(tmp_path),
                          "--profile", str(REPO / "workflow" / "profiles" / profile), "-n"],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    out = res.stdout + res.stderr
    jobs = _jobs(out)
    assert jobs["train_shard"] == 8 and jobs["prepare_batch"] == _default_batches()
    shard = out[out.index("rule train_shard:"):]
    shard = shard[:shard.index("\n\n")]
    assert "runtime=120" in shard and "mem_mb=2000" in shard        # the rule's own resources


@pytest.mark.slow
def test_jobs_submitted_through_the_cluster_generic_executor(tmp_path):
    """The small pipeline through the cluster-generic profile, with a local scheduler
    (tests/local_scheduler.sh) instead of qsub: every job a detached process, its resources
    passed to the submit command, its log written, a failed job retried; every method
    (``synthesis.methods: all``) synthesised and evaluated."""
    _config(tmp_path, "all", sentences=2, repetitions=3, test_sentences=1)
    sched = tmp_path / "scheduler"
    sched.mkdir()
    (sched / "fail_once").write_text("visual_classes")
    script = REPO / "tests" / "local_scheduler.sh"
    res = subprocess.run(
        [SNAKEMAKE, "-s", str(REPO / "Snakefile"), "-d", str(tmp_path),
         "--profile", str(REPO / "workflow" / "profiles" / "cluster-generic"),
         "--cluster-generic-submit-cmd",
         f"{script} submit {sched} {{rule}} {{resources.mem_mb}} {{resources.runtime}}",
         "--cluster-generic-status-cmd", f"{script} status {sched}",
         "--latency-wait", "5", "--jobs", "2", "--seconds-between-status-checks", "1",
         "--until", "evaluate"],
        capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, (res.stdout + res.stderr)[-3000:]
    metrics = pd.read_csv(tmp_path / "results" / "metrics.csv")
    assert set(metrics["method"]) == set(registry.REGISTRY)
    assert metrics[["acc", "mse"]].notna().all().all()
    sub = pd.read_csv(sched / "submitted.tsv", sep="\t", names=["id", "rule", "mem", "runtime"])
    assert (sub["rule"] == "visual_classes").sum() == 2             # failed once, retried
    assert not set(sub["rule"]) & {"prepare_summary", "training_summary", "evaluate"}  # local
    shard = sub[sub["rule"] == "train_shard"]
    assert len(shard) == 3 and (shard["mem"] == 2000).all() and (shard["runtime"] == 120).all()
    assert (sub.loc[sub["rule"] == "prepare_batch", "mem"] == 1000).all()
    frames_mb = sum(f.stat().st_size for f in (tmp_path / "results" / "frames").glob("*")) / 2**20
    mem = sub.loc[sub["rule"] == "baselines", "mem"].iloc[0]   # grows with the frame tables
    assert abs(mem - (1000 + 20 * frames_mb)) < 2
    logs = list(sched.glob("*.log"))
    assert len(logs) == len(sub) - 1                                # every job that ran
    assert (tmp_path / "results" / "logs" / "train" / "shard0.log").exists()


def test_small_pipeline_end_to_end_and_targeted_reruns(tmp_path, capsys):
    _config(tmp_path, sentences=2, repetitions=3, test_sentences=1)
    res = _snakemake(tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    qc = pd.read_csv(tmp_path / "results" / "qc" / "frames.csv")
    assert len(qc) == 15 and (qc["status"] == "ok").all()   # 11 + 2 adaptation takes x 2
    table = pd.read_parquet(tmp_path / "results" / "frames" / "b0000.parquet")
    assert {"utterance", "frame", "time", "valid", "fap51", "a38"} <= set(table.columns)
    # ceil(15 takes / 3 per job) batches of consecutive takes, cut to equal work: a training
    # take with its two augmented copies (1 + 2 x 3.5 units) is a batch of its own
    assert len(list((tmp_path / "results" / "frames").glob("b*.parquet"))) == 5
    assert table["source"].unique().tolist() == ["s001_r1"]
    # each training take with its two copies in other voices (frontend.augment: 2), the same
    # lips, other audio
    train = table[table["split"] == "train"]
    assert train["utterance"].nunique() == 3 * train["source"].nunique()
    copy = train[train["utterance"].str.endswith(".aug1")]
    take = train[train["utterance"] == copy["source"].iloc[0]]
    assert np.array_equal(copy.loc[copy["source"] == take["utterance"].iloc[0], "fap52"],
                          take["fap52"])
    assert not np.allclose(copy.loc[copy["source"] == take["utterance"].iloc[0], "a01"],
                           take["a01"])
    assert (qc.loc[qc["split"] == "train", "augmented"] == 2).all()
    assert (tmp_path / "results" / "logs" / "prepare" / "b0003.log").exists()

    # every subset trained or accounted for, and the stored models are sound
    training = pd.read_csv(tmp_path / "results" / "qc" / "training.csv")
    status = training["status"].str.split().str[0]
    assert set(status) <= {"trained", "merged", "class"} and (status == "trained").sum() >= 3
    trained = training[status == "trained"]
    assert trained[["audio_loglik", "visual_loglik"]].notna().all().all()
    models = {}
    for shard in range(3):
        models.update(fhmm.load(tmp_path / "results" / "models" / f"shard{shard}"))
    assert sorted(models) == sorted(trained["subset"])
    for m in models.values():
        assert all(np.isfinite(a).all() for a in m.to_arrays().values())
        assert np.allclose(np.tril(m.audio_hmm_.transmat_, -1), 0)
    # synthesis, evaluation and the report
    metrics = pd.read_csv(tmp_path / "results" / "metrics.csv")
    assert set(metrics["split"]) == {"validation", "test", "new_speaker"}
    assert set(metrics["method"]) == set(registry.CORE)
    assert metrics[["acc", "mse"]].notna().all().all()
    page = (tmp_path / "results" / "report.html").read_text()
    assert "Fig. 1" in page and "data:image/png;base64," in page
    # the run is on the realistic demo corpus; its realism is measured and reported
    stats = pd.read_csv(tmp_path / "results" / "qc" / "corpus_stats.csv")
    assert len(stats) == 24 and stats.loc[stats["statistic"] == "r_51_52", "value"].iloc[0] < 0.5
    assert "How real is the corpus" in page
    assert page.count("data:image/gif;base64,") == 2            # one animation per split
    # a trained model set drives a face from a WAV: offline (CSV and .fap) and streaming
    wav = tmp_path / "results" / "corpus" / "wav" / "t001_ava.wav"
    models = str(tmp_path / "results" / "models")
    x, rate = features.read_wav(wav)
    out = tmp_path / "t001.csv"
    assert cli.main(["synthesize", "--models", models, "--wav", str(wav), "--out", str(out),
                     "--method", "fhmmi-middle"]) == 0
    offline = pd.read_csv(out)
    assert list(offline.columns[:2]) == ["frame", "time"] and "fap51" in offline
    assert len(offline) == features.frame_count(len(x), rate)
    # the CLI synthesises a take as the pipeline did (same models, settings and features;
    # the pipeline's frame tables store the features as float32, hence the tolerance; its
    # take ends with the mocap, up to a frame earlier, so the last windows differ)
    piped = pd.read_parquet(tmp_path / "results" / "synthesis" / "test.parquet")
    piped = piped[(piped["utterance"] == "t001_ava") & (piped["method"] == "fhmmi-middle")]
    inner = len(piped) - 13
    assert inner > 300 and abs(len(piped) - len(offline)) <= 1
    np.testing.assert_allclose(offline.filter(like="fap")[:inner],
                               piped.filter(like="fap")[:inner], atol=2e-3)
    for out_file, kind in (("t001.tsv", "rhubarb"), ("t001.json", "rhubarb"),
                           ("t001.xml", "rhubarb"), ("t001_arkit.csv", "arkit")):
        assert cli.main(["synthesize", "--models", models, "--wav", str(wav), "--format", kind,
                         "--out", str(tmp_path / out_file)]) == 0
    cues = rhubarb.read_cues(tmp_path / "t001.json")
    assert cues[0][2] == "X" and cues[-1][1] == np.floor(len(x) / rate * 100) / 100
    assert rhubarb.read_cues(tmp_path / "t001.xml") == cues
    assert len({s for _, _, s in cues}) >= 4          # the classifier's shapes, not one
    arkit = pd.read_csv(tmp_path / "t001_arkit.csv").drop(columns=["Timecode",
                                                                   "BlendshapeCount"])
    assert abs(len(arkit) / 60 - len(x) / rate) < 0.05 and arkit["JawOpen"].max() > 0
    assert (arkit["MouthClose"] <= arkit["JawOpen"] + 1e-9).all()
    _rhubarbs_integrations_run_avmap(tmp_path, models, wav, cues)
    agreement = pd.read_csv(tmp_path / "results" / "mouth_cues.csv")
    assert set(agreement["source"]) == {"classifier", "faps-synthesised", "faps-recorded",
                                        "speech-b"}
    assert "Rhubarb mouth cues" in (tmp_path / "results" / "report.html").read_text()
    assert set(agreement["split"]) == {"validation", "test", "new_speaker"}
    assert agreement["agreement"].between(0, 1).all()
    _adaptation_to_a_new_face(tmp_path, models, capsys)
    assert cli.main(["synthesize", "--models", models, "--wav", str(wav),
                     "--out", str(tmp_path / "t001.fap"), "--fps", "30"]) == 0
    fap = fapfile.read(tmp_path / "t001.fap")
    assert fap["fps"] == 30 and abs(len(fap["frames"]) / 30 - len(x) / rate) < 0.05
    # a WAV at another rate is resampled to the models' (MFCCs depend on the rate)
    wav16 = tmp_path / "t001_16k.wav"
    generator.write_wav(wav16, features.to_rate(x, rate, 16000)[0] * 32000, 16000)
    assert cli.main(["synthesize", "--models", models, "--wav", str(wav16),
                     "--out", str(tmp_path / "t001_16k.csv")]) == 0
    assert abs(len(pd.read_csv(tmp_path / "t001_16k.csv")) - len(offline)) <= 1
    # streaming, by default with the model set's best streamable method, equals offline
    voice = json.loads((tmp_path / "results" / "models" / "synthesis.json").read_text())["voice"]
    assert set(voice["unlike"]) == {"validation", "test", "new_speaker"}
    # a new voice's vocal-tract length normalised from its audio
    assert cli.main(["synthesize", "--models", models, "--wav", str(wav.with_name(
        "t001_dee.wav")), "--out", str(tmp_path / "dee.csv"), "--vtln"]) == 0
    assert "vocal-tract length warp" in capsys.readouterr().err
    live = modelset.open_model_set(models).stream_method
    assert live == json.loads((tmp_path / "results" / "models" / "synthesis.json").read_text()
                              )["stream_method"]
    val = metrics[(metrics["fap"] == "mean") & (metrics["split"] == "validation")]
    assert live == val[val["method"].isin(registry.STREAMABLE)].sort_values("mse")["method"].iloc[0]
    assert cli.main(["synthesize", "--models", models, "--wav", str(wav), "--method", live,
                     "--out", str(tmp_path / "t001_live.csv")]) == 0
    assert cli.main(["stream", "--models", models, "--wav", str(wav),
                     "--out", str(tmp_path / "t001_stream.csv")]) == 0
    streamed = pd.read_csv(tmp_path / "t001_stream.csv")
    np.testing.assert_allclose(streamed.filter(like="fap"),
                               pd.read_csv(tmp_path / "t001_live.csv").filter(like="fap"),
                               atol=2e-3)      # equal up to the CSV's 3 decimals
    # the EM's settings reach both paths: one iteration, streamed and offline, alike
    for command, name in (("stream", "t001_stream1.csv"), ("synthesize", "t001_live1.csv")):
        assert cli.main([command, "--models", models, "--wav", str(wav), "--max-iter", "1",
                         "--method", live, "--out", str(tmp_path / name)]) == 0
    one = pd.read_csv(tmp_path / "t001_stream1.csv").filter(like="fap")
    np.testing.assert_allclose(one, pd.read_csv(tmp_path / "t001_live1.csv").filter(like="fap"),
                               atol=2e-3)
    assert np.abs(one - streamed.filter(like="fap")).max().max() > 0.01
    assert cli.main(["render", "--faps", str(tmp_path / "t001.fap"), "--wav", str(wav),
                     "--truth", str(tmp_path / "results" / "frames" / "b0004.parquet"),
                     "--truth-utterance", "t001_ava", "--out", str(tmp_path / "t001.gif"),
                     "--strip", str(tmp_path / "t001.png")]) == 0
    assert (tmp_path / "t001.gif").stat().st_size > 10000
    _silence_gives_the_face_at_rest(tmp_path, models, rate)
    _every_damaged_model_file_is_refused(tmp_path, models, wav, capsys)

    res = _snakemake(tmp_path, "--report", "smk_report.html")
    assert res.returncode == 0 and (tmp_path / "smk_report.html").stat().st_size > 10000

    # nothing to do when nothing changed
    res = _snakemake(tmp_path, "-n")
    assert "Nothing to be done" in res.stdout + res.stderr

    # screenshots by the config alone: the same DAG on every host (the report, which shows
    # the configuration, reruns too); without a browser the rule fails and its log says why
    cfg = yaml.safe_load((tmp_path / "config.yaml").read_text())
    cfg["report"] = {"screenshots": True}
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg))
    assert _jobs(_snakemake(tmp_path, "-n").stdout) == {"report": 1, "report_screenshots": 1,
                                                         "all": 1}
    res = _snakemake(tmp_path)
    log = (tmp_path / "results" / "logs" / "report" / "screenshots.log").read_text()
    if browser.missing():
        assert res.returncode != 0 and "is not installed" in log
    else:
        assert res.returncode == 0, res.stderr[-3000:]
        assert (tmp_path / "results" / "figures" / "report_player.png").stat().st_size > 1000
    cfg["report"] = {"screenshots": False}
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg))

    # a front-end value reruns the front end, not the corpus
    cfg = yaml.safe_load((tmp_path / "config.yaml").read_text())
    cfg["frontend"]["lowpass_hz"] = 12.0
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg))
    jobs = _jobs(_snakemake(tmp_path, "-n").stdout)
    assert "demo_corpus" not in jobs and jobs["prepare_batch"] == 5
    # one neutral face per speaker: measured once from every take, before the front end
    cfg["frontend"]["neutral"] = "speaker"
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg))
    jobs = _jobs(_snakemake(tmp_path, "-n").stdout)
    assert jobs["speaker_neutral"] == 1 and jobs["prepare_batch"] == 5
    cfg["frontend"]["neutral"] = "start"

    # k1 / k2 rerun synthesis, the hybrid's calibration (it measures the inversion's
    # errors), evaluation and the report only
    cfg["frontend"]["lowpass_hz"] = 15.0
    cfg["synthesis"].update(k1=0.6, k2=0.4)
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg))
    jobs = _jobs(_snakemake(tmp_path, "-n").stdout)
    assert "demo_corpus" not in jobs and "prepare_batch" not in jobs
    assert jobs == {"hybrid": 1, "synthesize": 3, "evaluate": 1, "mouth_cues": 1, "animate": 2,
                    "adaptation": 1, "report": 1, "all": 1}

    # the audio sub-cluster count reruns the audio clustering and training only
    cfg["clustering"]["n_audio"] = 2
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg))
    jobs = _jobs(_snakemake(tmp_path, "-n").stdout)
    assert jobs == {"audio_subclasses": 1, "train_shard": 3, "training_summary": 1,
                    "hybrid": 1, "synthesize": 3, "evaluate": 1, "mouth_cues": 1, "animate": 2,
                    "adaptation": 1, "report": 1, "all": 1}


def _adaptation_to_a_new_face(tmp_path: Path, models: str, capsys) -> None:
    """The pipeline's adaptation curve, and avmap adapt on a new speaker's adaptation takes."""
    curve = pd.read_csv(tmp_path / "results" / "adaptation.csv")
    # two adaptation takes per new speaker: the curve's 3 and 10 are left out
    assert set(curve["speaker"]) == {"dee", "eli"} and set(curve["takes"]) == {0, 1}
    assert set(curve["adaptation"]) == {"none", "lips", "voice"}
    assert set(curve["method"]) == set(adaptation_curve.adapted_methods("core"))
    assert curve["acc"].notna().all()
    assert (curve.loc[curve["adaptation"] == "lips", "tau"] > 0).all()
    assert "Adaptation to a new face" in (tmp_path / "results" / "report.html").read_text()
    manifest = str(tmp_path / "results" / "corpus" / "manifest.csv")
    out = tmp_path / "adapted_dee"
    capsys.readouterr()
    assert cli.main(["adapt", "--models", models, "--corpus", manifest, "--out", str(out)]) == 2
    assert "adaptation takes of 2 speakers (dee, eli): say which with --speaker" in \
        capsys.readouterr().err
    assert cli.main(["adapt", "--models", models, "--corpus", manifest, "--speaker", "dee",
                     "--out", str(out)]) == 0
    assert "adapted to dee: 2 of 2 takes" in capsys.readouterr().out
    trained, adapted = modelset.open_model_set(models), modelset.open_model_set(out)
    assert adapted.manifest["adaptation"]["takes"] == ["a001_dee", "a002_dee"]
    assert adapted.manifest["adaptation"]["subsets_adapted"] > 0
    trust = adapted.manifest["adaptation"]["trust"]           # measured on held-out windows
    assert len(trust["adapted"]) == 10 and trust["adapted"] != trust["trained"]
    assert np.allclose(adapted.hybrid().trust, trust["adapted"])
    moved = [s for s in trained.models if not np.array_equal(
        trained.models[s].visual_hmm_.means_, adapted.models[s].visual_hmm_.means_)]
    assert 0 < len(moved) == adapted.manifest["adaptation"]["subsets_adapted"]
    assert all(np.array_equal(trained.models[s].audio_hmm_.means_,
                              adapted.models[s].audio_hmm_.means_) for s in trained.models)
    assert not np.array_equal(trained.hybrid().regression.layers[-1][0],
                              adapted.hybrid().regression.layers[-1][0])
    # ARKit weights in the new face's units: its rest pose and ranges
    face = json.loads((out / "arkit.json").read_text())
    assert face["adapted_to"] == ["dee"]
    own = face["speakers"]["dee"]
    assert face["pooled"]["range"] == own["range"]
    assert face["pooled"]["rest"] == pytest.approx(own["rest"], rel=1e-12)
    wav = str(tmp_path / "results" / "corpus" / "wav" / "t001_dee.wav")
    for name, m in (("dee_trained.csv", models), ("dee_adapted.csv", str(out))):
        assert cli.main(["synthesize", "--models", m, "--wav", wav,
                         "--out", str(tmp_path / name)]) == 0
    a, b = (pd.read_csv(tmp_path / n).filter(like="fap") for n in ("dee_trained.csv",
                                                                   "dee_adapted.csv"))
    assert a.shape == b.shape and np.abs(a - b).max().max() > 0.1
    # to a voice alone, from its recordings: an audio transform, the models untouched
    voiced = tmp_path / "voiced_dee"
    wavs = [str(tmp_path / "results" / "corpus" / "wav" / f"a00{k}_dee.wav") for k in (1, 2)]
    assert cli.main(["adapt", "--models", models, "--wav", *wavs, "--out", str(voiced)]) == 0
    said = capsys.readouterr().out
    assert "adapted to voice: 2 of 2 takes" in said and "audio transform fmllr-diag" in said
    heard = modelset.open_model_set(voiced)
    a_t = np.asarray(heard.norm["audio_transform"]["A"])
    assert a_t.shape == (39, 39) and np.count_nonzero(a_t - np.diag(np.diag(a_t))) == 0
    assert heard.hybrid().regression.layers[-1][0].tolist() == \
        trained.hybrid().regression.layers[-1][0].tolist()
    assert cli.main(["synthesize", "--models", str(voiced), "--wav", wav,
                     "--out", str(tmp_path / "dee_voiced.csv")]) == 0


def _rhubarbs_integrations_run_avmap(tmp_path: Path, models: str, wav: Path, cues) -> None:
    """The rhubarb command, run with the command lines Rhubarb's integrations build, gives
    what they parse: the Blender add-on's (JSON on stdout, read after exit), the Spine tool's
    (stderr JSON lines until "success", then the output), the After Effects script's (-o and
    a fatal-only log file that stays empty), and Moho's DAT."""
    exe = str(Path(sys.executable).with_name("rhubarb"))
    env = {**os.environ, "AVMAP_MODELS": models}
    (tmp_path / "dialog.txt").write_text("the dialog text the add-on writes\n")
    blender = [exe, "-f", "json", "--machineReadable", "--extendedShapes", "GHX", "-r",
               "pocketSphinx", str(wav), "--dialogFile", str(tmp_path / "dialog.txt")]
    res = subprocess.run(blender, capture_output=True, text=True, env=env)
    assert res.returncode == 0, res.stderr
    body = json.loads(res.stdout)
    assert [(c["start"], c["end"], c["value"]) for c in body["mouthCues"]] == cues
    assert body["metadata"]["soundFile"] == str(wav.resolve())
    events = [json.loads(line) for line in res.stderr.splitlines()]
    assert events[0]["type"] == "start" and events[-1]["type"] == "success"
    assert any(e["type"] == "progress" for e in events)
    assert any("dialog.txt ignored" in e["log"]["message"] for e in events if e["type"] == "log")
    spine = [exe, "--machineReadable", "--recognizer", "phonetic", "--exportFormat", "json",
             "--extendedShapes", "GX", str(wav)]
    res = subprocess.run(spine, capture_output=True, text=True, env=env)
    assert res.returncode == 0 and "H" not in {c["value"] for c in
                                               json.loads(res.stdout)["mouthCues"]}
    log, out = tmp_path / "ae_log.txt", tmp_path / "ae.json"
    after_effects = [exe, "--dialogFile", str(tmp_path / "dialog.txt"), "--recognizer",
                     "pocketSphinx", "--extendedShapes", "GHX", "--exportFormat", "json",
                     "--logFile", str(log), "--logLevel", "fatal", "--output", str(out),
                     str(wav)]
    assert subprocess.run(after_effects, capture_output=True, env=env).returncode == 0
    assert log.read_text().strip() == "" and json.loads(out.read_text())["mouthCues"]
    dat = subprocess.run([exe, "-f", "dat", "--datUsePrestonBlair", "-q", str(wav)],
                         capture_output=True, text=True, env=env)
    assert dat.stdout.splitlines()[0] == "MohoSwitch1" and dat.stdout.splitlines()[1] == \
        "1 rest"
    # quiet: warnings only (this tiny model set finds the take's voice unlike its training
    # voices, and says so as avmap synthesize does)
    assert all(line.startswith("[Warn] ") for line in dat.stderr.splitlines())
    assert cli.main(["rhubarb", "--models", models, "-o", str(tmp_path / "cli.tsv"),
                     str(wav)]) == 0
    assert [c[2] for c in rhubarb.read_cues(tmp_path / "cli.tsv")] == [c[2] for c in cues]


def _silence_gives_the_face_at_rest(tmp_path: Path, models: str, rate: int) -> None:
    """Digital silence and a low noise floor synthesise to the rest face (every FAP 0), in
    every output format, offline and streaming: a pause is a normal input."""
    rng = np.random.default_rng(0)
    for name, x in (("zeros", np.zeros(2 * rate)), ("hiss", rng.normal(0, 3e-5, 2 * rate))):
        wav = tmp_path / f"{name}.wav"
        generator.write_wav(wav, x * 32767, rate)
        for command, out in (("synthesize", f"{name}.csv"), ("stream", f"{name}_live.csv")):
            assert cli.main([command, "--models", models, "--wav", str(wav),
                             "--out", str(tmp_path / out)]) == 0
            faps = pd.read_csv(tmp_path / out).filter(like="fap")
            assert len(faps) == features.frame_count(len(x), rate) and (faps == 0).all().all()
        assert cli.main(["synthesize", "--models", models, "--wav", str(wav), "--format",
                         "rhubarb", "--out", str(tmp_path / f"{name}.tsv")]) == 0
        assert {s for _, _, s in rhubarb.read_cues(tmp_path / f"{name}.tsv")} == {"X"}
        assert cli.main(["synthesize", "--models", models, "--wav", str(wav), "--format",
                         "arkit", "--out", str(tmp_path / f"{name}_arkit.csv")]) == 0
        weights = pd.read_csv(tmp_path / f"{name}_arkit.csv").iloc[:, 2:]
        assert (weights.abs() < 1e-6).all().all()


def _every_damaged_model_file_is_refused(tmp_path: Path, models: str, wav: Path,
                                         capsys) -> None:
    """One flipped bit in any file of a model set: synthesize and stream refuse it in one
    line naming the file."""
    files = json.loads((Path(models) / "checksums.json").read_text())["files"]
    kinds = {Path(n).suffix for n in files} | {"expert" for n in files if "expert" in n}
    assert {".npz", ".json", "expert"} <= kinds and "hybrid.npz" in files
    assert {"mouth_shapes.npz", "mouth_shapes.json", "arkit.json"} <= set(files)
    damaged = tmp_path / "damaged_models"
    shutil.copytree(models, damaged)
    capsys.readouterr()
    for name in list(files) + ["checksums.json"]:
        original = (damaged / name).read_bytes()
        data = bytearray(original)
        data[len(data) // 3] ^= 0x10
        (damaged / name).write_bytes(bytes(data))
        for command in ("synthesize", "stream"):
            assert cli.main([command, "--models", str(damaged), "--wav", str(wav),
                             "--out", str(tmp_path / "damaged.csv")]) == 2
            err = capsys.readouterr().err.strip()
            assert err.startswith("avmap: error: ") and len(err.splitlines()) == 1, err
            assert str(damaged / name) in err or (
                name == "checksums.json" and str(damaged) in err), err
        (damaged / name).write_bytes(original)


@pytest.mark.slow
def test_a_run_killed_mid_training_resumes_to_the_same_metrics(tmp_path):
    """A run killed during training leaves Snakemake's lock (and any running job's outputs
    incomplete): the next run is refused until --unlock, and --rerun-incomplete then finishes it with a metrics.csv byte-identical to
    an uninterrupted run's (the troubleshooting page says so)."""
    ref, run = tmp_path / "ref", tmp_path / "killed"
    for d in (ref, run):
        d.mkdir()
        _config(d, sentences=2, repetitions=3, test_sentences=1)
    assert _snakemake(ref, "--until", "evaluate").returncode == 0
    proc = subprocess.Popen([SNAKEMAKE, "-s", str(REPO / "Snakefile"), "-d", str(run),
                             "--cores", "2", "--until", "evaluate"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    logs = run / "results" / "logs" / "train"
    deadline = time.monotonic() + 600
    while not (logs.exists() and any(logs.glob("shard*.log"))):
        assert proc.poll() is None and time.monotonic() < deadline, "training never started"
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGKILL)                 # snakemake and its jobs, at once
    proc.wait()
    assert not (run / "results" / "metrics.csv").exists()
    res = _snakemake(run, "--until", "evaluate")
    # refused: for the lock, or (Snakemake checks this first) for the outputs of a job that
    # was running beside training, depending on which jobs the kill caught
    out = res.stdout + res.stderr
    assert res.returncode != 0 and ("cannot be locked" in out or "Incomplete files" in out)
    assert _snakemake(run, "--unlock").returncode == 0
    res = _snakemake(run, "--until", "evaluate", "--rerun-incomplete")
    assert res.returncode == 0, res.stderr[-3000:]
    assert (run / "results" / "metrics.csv").read_bytes() == \
        (ref / "results" / "metrics.csv").read_bytes()


@pytest.mark.slow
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


def test_damaged_corpus_fails_exactly_its_bad_takes(tmp_path):
    """A user's corpus with a missing WAV, a missing C3D, a truncated C3D and a silent WAV,
    and a take at another audio rate: the run goes on, the QC table names exactly the bad takes
    and why, and the other-rate take is resampled to the corpus rate and counted."""
    root = tmp_path / "my_corpus"
    manifest = generator.generate(root, generator.DemoConfig(seed=5, sentences=3, repetitions=3,
                                                             test_sentences=1))
    (root / "wav" / "s001_r1.wav").unlink()
    (root / "c3d" / "s002_r1.c3d").unlink()
    c3d_bytes = (root / "c3d" / "s001_r2.c3d").read_bytes()
    (root / "c3d" / "s001_r2.c3d").write_bytes(c3d_bytes[:700])
    generator.write_wav(root / "wav" / "s002_r2.wav", np.zeros(44100, np.int16), 44100)
    x = wavfile.read(root / "wav" / "s003_r1.wav")[1].astype(float)
    generator.write_wav(root / "wav" / "s003_r1.wav", resample_poly(x, 160, 147), 48000)
    _config(tmp_path)
    cfg = yaml.safe_load((tmp_path / "config.yaml").read_text())
    cfg["corpus"]["manifest"] = str(manifest)
    cfg["frontend"]["audio_rate"] = None                 # the training WAVs' usual rate
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg))
    res = _snakemake(tmp_path, "--until", "prepare_summary")
    assert res.returncode == 0, res.stderr[-3000:]
    qc = pd.read_csv(tmp_path / "results" / "qc" / "frames.csv").set_index("utterance")
    bad = {"s001_r1": "WAV file not found", "s002_r1": "C3D file not found",
           "s001_r2": "s001_r2.c3d", "s002_r2": "silent"}
    assert set(qc.index[qc["status"] == "failed"]) == set(bad)
    for utt, why in bad.items():
        assert why in qc.loc[utt, "error"], (utt, qc.loc[utt, "error"])
    # 3 x 3 + 1 x 5, and the 2 new speakers' 3 adaptation takes
    assert len(qc) == 20 and (qc.drop(list(bad))["status"] == "ok").all()
    assert qc.loc["s003_r1", "wav_rate"] == 48000 and qc.loc["s003_r1", "audio_rate"] == 44100
    assert qc["wav_notes"].fillna("").str.contains("resampled").sum() == 1
    assert "1 with WAV notes" in res.stderr
    norm = json.loads((tmp_path / "results" / "features" / "norm.json").read_text())
    assert norm["audio_rate"] == 44100


@pytest.mark.slow
def test_own_corpus_unlike_the_demo_end_to_end(tmp_path):
    """examples/own_corpus.yaml on a corpus with other labels, 4 markers, no head markers,
    120 Hz motion capture and 16 kHz audio, in a layout of its own."""
    labels = {"8.1": "UpperLip", "8.2": "LowerLip", "8.3": "LMouth", "8.4": "RMouth"}
    manifest = generator.generate(tmp_path / "my_corpus", generator.DemoConfig(
        sentences=2, repetitions=3, test_sentences=1, marker_set="reduced", mocap_rate=120.0,
        audio_rate=16000, labels=labels))
    reader = c3d.Reader(open(tmp_path / "my_corpus" / "c3d" / "s001_r1.c3d", "rb"))
    assert [lb.strip() for lb in reader.point_labels] == list(labels.values())
    assert reader.header.frame_rate == 120.0
    own = yaml.safe_load((REPO / "examples" / "own_corpus.yaml").read_text())
    own["corpus"]["manifest"] = str(manifest)
    own.update(clustering=SMALL_CLUSTERS, fhmm={"shard_size": 4, "n_iter": 10})
    (tmp_path / "own.yaml").write_text(yaml.safe_dump(own))
    shutil.copy(REPO / "config.yaml", tmp_path / "config.yaml")
    res = _snakemake(tmp_path, "--configfile", str(tmp_path / "own.yaml"))
    assert res.returncode == 0, res.stderr[-3000:]
    out = tmp_path / "results_own"
    qc = pd.read_csv(out / "qc" / "frames.csv")
    assert len(qc) == 15 and (qc["status"] == "ok").all()   # 11 + 2 adaptation takes x 2
    assert (qc["head_compensation"] == "skipped").all() and (qc["mocap_rate"] == 120).all()
    assert set(qc["faps"]) == {"fap51 fap52 fap53 fap54 fap59 fap60"}
    metrics = pd.read_csv(out / "metrics.csv")
    mean = metrics[(metrics["fap"] == "mean") & (metrics["split"] == "test")]
    assert {"fhmmi-middle", "ridge", "gmm-mlpg"} <= set(mean["method"])
    assert mean[["acc", "mse"]].notna().all().all()
    assert (out / "report.html").exists() and not (tmp_path / "results").exists()


@pytest.mark.slow
def test_encoder_front_end_end_to_end(tmp_path, capsys):
    """frontend.audio: mfcc+whisper-base through the whole DAG on a tiny corpus with one
    unreadable training WAV: the basis is fitted on the other training takes (the bad one
    counted as skipped, and failed in the QC table), every core method is scored, the model
    set carries the basis, `avmap synthesize` reads a WAV through it and `avmap stream`
    refuses it."""
    cfg_path = _config(tmp_path, sentences=1, repetitions=3, test_sentences=1)
    cfg = yaml.safe_load(cfg_path.read_text())
    cfg["frontend"]["audio"] = "mfcc+whisper-base"
    cfg["frontend"]["encoder_dims"] = 16
    cfg_path.write_text(yaml.safe_dump(cfg))
    assert _snakemake(tmp_path, "--until", "demo_corpus").returncode == 0
    (tmp_path / "results" / "corpus" / "wav" / "s001_r2.wav").write_bytes(b"not a wav")
    res = _snakemake(tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    basis = json.loads((tmp_path / "results" / "features" / "encoder_basis.json").read_text())
    assert list(basis["skipped"]) == ["s001_r2"] and len(basis["components"]) == 16
    qc = pd.read_csv(tmp_path / "results" / "qc" / "frames.csv").set_index("utterance")
    assert qc.loc["s001_r2", "status"] == "failed"
    metrics = pd.read_csv(tmp_path / "results" / "metrics.csv")
    assert {"ridge", "fhmmi-hybrid-trajectory"} <= set(metrics["method"])
    assert metrics["acc"].notna().all()
    models = str(tmp_path / "results" / "models")
    ms = modelset.open_model_set(models)
    assert ms.audio == "mfcc+whisper-base" and ms.norm["encoder"]["sha256"] == basis["sha256"]
    wav = tmp_path / "results" / "corpus" / "wav" / "t001_ava.wav"
    out = tmp_path / "ava.csv"
    assert cli.main(["synthesize", "--models", models, "--wav", str(wav), "--out",
                     str(out)]) == 0
    faps = pd.read_csv(out)
    rate, samples = wavfile.read(wav)
    assert abs(len(faps) - 100 * len(samples) / rate) <= 2
    assert np.isfinite(faps.filter(like="fap").to_numpy()).all()
    assert cli.main(["stream", "--models", models, "--wav", str(wav), "--out",
                     str(tmp_path / "s.csv")]) == 2
    assert "synthesise offline" in capsys.readouterr().err
