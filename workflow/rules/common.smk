from pathlib import Path

from snakemake.exceptions import WorkflowError
from snakemake.logging import logger

from avmap import corpus as _corpus
from avmap.demo import generator as _generator

RESULTS = config["results"]
LOGS = f"{RESULTS}/logs"  # every rule's log and benchmark file, beside its outputs
DEMO = not config["corpus"]["manifest"]
DEMO_DIR = f"{RESULTS}/corpus"
MANIFEST = f"{DEMO_DIR}/manifest.csv" if DEMO else config["corpus"]["manifest"]

if DEMO:
    try:
        DEMO_CFG = _generator.DemoConfig.from_dict(config["corpus"]["demo"])
    except ValueError as _err:
        raise WorkflowError(str(_err))
    for _name, _why in DEMO_CFG.speakers_left_out().items():
        logger.warning(f"demo corpus: speaker {_name} left out: {_why}")
    _PLAN = _generator.plan(DEMO_CFG)
    UTTERANCES = {t.utterance: t for t in _PLAN}
    _SPLITS = {t.split for t in _PLAN}
else:
    try:
        UTTERANCES = {r.utterance: r for r in _corpus.read_manifest(MANIFEST)}
    except (OSError, ValueError) as _err:
        raise WorkflowError(f"corpus.manifest: {_err}")
    _SPLITS = {r.split for r in UTTERANCES.values()}

#: The splits synthesised and scored: validation, test and, when the corpus has takes of
#: speakers absent from training, new_speaker; the animations show validation and test.
EVAL_SPLITS = [s for s in _corpus.EVALUATED_SPLITS if s in _SPLITS]
ANIMATED_SPLITS = ["validation", "test"]


#: Browser screenshots of the report (report.screenshots; they need a headless Chromium).
SCREENSHOTS = (
    [f"{RESULTS}/figures/report_top.png", f"{RESULTS}/figures/report_player.png"]
    if config["report"]["screenshots"]
    else []
)


def frames_mem_mb(wildcards, input):
    """Memory (MB) of a job that reads the frame tables, growing with the corpus: 1 GB plus
    20 MB per MB of input (at paper scale the largest, the baselines on 79 MB of frame
    tables, peaked at 1.5 GB of the 2.6 GB this gives)."""
    return int(1000 + 20 * input.size_mb)


#: The front end runs in batches of consecutive utterances of about equal work (one Python
#: start-up per batch, not per take).
BATCHES = _corpus.front_end_batches(
    [(u, t.split) for u, t in UTTERANCES.items()],
    config["utterances_per_job"],
    config["frontend"].get("augment", 0),
)
FRAME_TABLES = expand(f"{RESULTS}/frames/{{batch}}.parquet", batch=BATCHES)
FRAME_QC = expand(f"{RESULTS}/qc/frames/{{batch}}.csv", batch=BATCHES)


def _files(utt):
    """C3D and WAV of one utterance (the demo corpus's layout, or the user's manifest)."""
    row = UTTERANCES[utt]
    if DEMO:
        return f"{DEMO_DIR}/c3d/{utt}.c3d", f"{DEMO_DIR}/wav/{utt}.wav"
    base = Path(MANIFEST).parent
    return str(base / row.c3d), str(base / row.wav)


def batch_inputs(wildcards):
    """C3D and WAV files of the utterances of one front-end batch. A user's file that does
    not exist is left out of the inputs (it would stop the whole DAG): the front end then
    records its take as failed ("file not found") and processes the others."""
    files = [_files(u) for u in BATCHES[wildcards.batch]]
    keep = lambda f: DEMO or Path(f).exists()
    return {
        "c3d": [c for c, _ in files if keep(c)],
        "wav": [w for _, w in files if keep(w)],
    }


#: With frontend.neutral: speaker, each speaker's neutral face, from all of its takes.
NEUTRALS = (
    f"{RESULTS}/qc/neutral.json"
    if config["frontend"].get("neutral") == "speaker"
    else []
)


#: With an encoder front end (frontend.audio), the basis of its states from the training takes.
ENCODER_BASIS = (
    f"{RESULTS}/features/encoder_basis.json"
    if config["frontend"].get("audio", "mfcc") != "mfcc"
    else []
)


def training_wavs(wildcards):
    """The training takes' WAV files (a user's file that does not exist left out)."""
    return [
        w
        for u, row in UTTERANCES.items()
        if row.split == "train"
        for _, w in [_files(u)]
        if DEMO or Path(w).exists()
    ]


def all_c3d(wildcards):
    """Every take's C3D file (a user's file that does not exist left out, as in batch_inputs)."""
    return [c for c, _ in map(_files, UTTERANCES) if DEMO or Path(c).exists()]
