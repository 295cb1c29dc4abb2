rule speaker_neutral:
    input:
        c3d=all_c3d,
        manifest=MANIFEST,
    output:
        f"{RESULTS}/qc/neutral.json",
    log:
        f"{LOGS}/prepare/speaker_neutral.log",
    benchmark:
        f"{LOGS}/benchmarks/speaker_neutral.tsv"
    conda:
        "../envs/avmap.yaml"
    resources:
        mem_mb=1000,
        runtime=30,
    params:
        frontend=config["frontend"],
    script:
        "../scripts/speaker_neutral.py"


rule prepare_batch:
    input:
        unpack(batch_inputs),
        manifest=MANIFEST,
        neutral=NEUTRALS,
    output:
        table=f"{RESULTS}/frames/{{batch}}.parquet",
        qc=f"{RESULTS}/qc/frames/{{batch}}.csv",
    log:
        f"{LOGS}/prepare/{{batch}}.log",
    benchmark:
        f"{LOGS}/benchmarks/prepare/{{batch}}.tsv"
    conda:
        "../envs/avmap.yaml"
    resources:
        mem_mb=1000,
        runtime=30,
    params:
        utterances=lambda wc: BATCHES[wc.batch],
        frontend=config["frontend"],
    script:
        "../scripts/prepare_batch.py"


rule prepare_summary:
    input:
        tables=FRAME_TABLES,
        qc=FRAME_QC,
    output:
        qc=report(
            f"{RESULTS}/qc/frames.csv",
            caption="../report/frames_qc.rst",
            category="Quality control",
        ),
        norm=f"{RESULTS}/features/norm.json",
    log:
        f"{LOGS}/prepare/summary.log",
    benchmark:
        f"{LOGS}/benchmarks/prepare_summary.tsv"
    conda:
        "../envs/avmap.yaml"
    resources:
        mem_mb=frames_mem_mb,
        runtime=15,
    script:
        "../scripts/prepare_summary.py"


rule corpus_stats:
    input:
        tables=FRAME_TABLES,
        manifest=MANIFEST,
    output:
        report(
            f"{RESULTS}/qc/corpus_stats.csv",
            caption="../report/corpus_stats.rst",
            category="Quality control",
        ),
    log:
        f"{LOGS}/prepare/corpus_stats.log",
    benchmark:
        f"{LOGS}/benchmarks/corpus_stats.tsv"
    conda:
        "../envs/avmap.yaml"
    resources:
        mem_mb=frames_mem_mb,
        runtime=15,
    script:
        "../scripts/corpus_stats.py"
