# avmap: speech-driven lip animation by Fused HMM inversion.
# Rules only wire files; the logic lives in src/avmap/.
from pathlib import Path

import yaml
from snakemake.exceptions import WorkflowError
from snakemake.utils import min_version, validate

from avmap.settings import config_errors

min_version("9.0")


configfile: "config.yaml"


report: "workflow/report/workflow.rst"


# one line per problem, naming the key; then snakemake's own validation fills in defaults
SCHEMA = Path(workflow.basedir) / "workflow" / "schemas" / "config.schema.yaml"
_problems = config_errors(config, yaml.safe_load(SCHEMA.read_text()))
if _problems:
    raise WorkflowError("invalid config: " + "; ".join(_problems))
validate(config, str(SCHEMA))


include: "workflow/rules/common.smk"
include: "workflow/rules/corpus.smk"
include: "workflow/rules/prepare.smk"
include: "workflow/rules/cluster.smk"
include: "workflow/rules/train.smk"
include: "workflow/rules/synthesize.smk"
include: "workflow/rules/evaluate.smk"
include: "workflow/rules/render.smk"
include: "workflow/rules/report.smk"


# small aggregation rules run where snakemake runs, not as cluster jobs
localrules:
    all,
    prepare_summary,
    training_summary,
    evaluate,
    report_screenshots,


rule all:
    input:
        f"{RESULTS}/qc/frames.csv",
        f"{RESULTS}/qc/corpus_stats.csv",
        f"{RESULTS}/features/norm.json",
        f"{RESULTS}/qc/training.csv",
        f"{RESULTS}/metrics.csv",
        f"{RESULTS}/mouth_cues.csv",
        f"{RESULTS}/adaptation.csv",
        f"{RESULTS}/report.html",
        SCREENSHOTS,
