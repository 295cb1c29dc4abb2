rule evaluate:
    input:
        tables=FRAME_TABLES,
        synthesis=expand(f"{RESULTS}/synthesis/{{split}}.parquet", split=EVAL_SPLITS),
        baselines=f"{RESULTS}/synthesis/baselines.parquet",
        norm=f"{RESULTS}/features/norm.json",
        models=expand(f"{RESULTS}/models/shard{{shard}}.npz", shard=range(N_SHARDS)),
        manifest=f"{RESULTS}/models/manifest.json",
        exports=rules.exports.output,
    output:
        metrics=report(
            f"{RESULTS}/metrics.csv",
            caption="../report/metrics.rst",
            category="Results",
        ),
        ci=report(
            f"{RESULTS}/metrics_ci.csv",
            caption="../report/metrics_ci.rst",
            category="Results",
        ),
        default=f"{RESULTS}/default_method.json",
        synthesis=f"{RESULTS}/models/synthesis.json",
        checksums=f"{RESULTS}/models/checksums.json",
    log:
        f"{LOGS}/evaluate/evaluate.log",
    benchmark:
        f"{LOGS}/benchmarks/evaluate.tsv"
    conda:
        "../envs/avmap.yaml"
    resources:
        mem_mb=frames_mem_mb,
        runtime=15,
    params:
        synthesis=config["synthesis"],
        window=config["clustering"]["window"],
        deltas=config["frontend"]["deltas"],
        audio=config["frontend"]["audio"],
        splits=EVAL_SPLITS,
    script:
        "../scripts/evaluate.py"


rule mouth_cues:
    input:
        tables=FRAME_TABLES,
        norm=f"{RESULTS}/features/norm.json",
        synthesis=expand(f"{RESULTS}/synthesis/{{split}}.parquet", split=EVAL_SPLITS),
        default=f"{RESULTS}/default_method.json",
        exports=rules.exports.output,
        manifest=f"{RESULTS}/models/manifest.json",
    output:
        agreement=report(
            f"{RESULTS}/mouth_cues.csv",
            caption="../report/mouth_cues.rst",
            category="Results",
        ),
        confusion=f"{RESULTS}/mouth_cues_confusion.csv",
    log:
        f"{LOGS}/evaluate/mouth_cues.log",
    benchmark:
        f"{LOGS}/benchmarks/mouth_cues.tsv"
    conda:
        "../envs/avmap.yaml"
    resources:
        mem_mb=frames_mem_mb,
        runtime=10,
    params:
        window=config["clustering"]["window"],
        splits=EVAL_SPLITS,
    script:
        "../scripts/mouth_cues.py"


rule adaptation:
    input:
        tables=FRAME_TABLES,
        norm=f"{RESULTS}/features/norm.json",
        checksums=f"{RESULTS}/models/checksums.json",
    output:
        curve=report(
            f"{RESULTS}/adaptation.csv",
            caption="../report/adaptation.rst",
            category="Results",
        ),
    log:
        f"{LOGS}/evaluate/adaptation.log",
    benchmark:
        f"{LOGS}/benchmarks/adaptation.tsv"
    conda:
        "../envs/avmap.yaml"
    threads: 2
    resources:
        mem_mb=frames_mem_mb,
        runtime=15,
    params:
        adaptation=config["adaptation"],
        methods=config["synthesis"]["methods"],
    script:
        "../scripts/adaptation.py"
