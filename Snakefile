# avmap: speech-driven lip animation by Fused HMM inversion.
# Rules only wire files; the logic lives in src/avmap/.
from snakemake.utils import min_version, validate

min_version("9.0")


configfile: "config.yaml"


validate(config, "workflow/schemas/config.schema.yaml")


include: "workflow/rules/common.smk"
include: "workflow/rules/corpus.smk"
include: "workflow/rules/prepare.smk"
include: "workflow/rules/cluster.smk"
include: "workflow/rules/train.smk"
include: "workflow/rules/synthesize.smk"
include: "workflow/rules/evaluate.smk"
include: "workflow/rules/render.smk"
include: "workflow/rules/report.smk"


rule all:
    input:
        f"{RESULTS}/qc/frames.csv",
        f"{RESULTS}/features/norm.json",
        f"{RESULTS}/qc/training.csv",
        f"{RESULTS}/metrics.csv",
        f"{RESULTS}/report.html",
