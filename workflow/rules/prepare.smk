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


rule encoder_basis:
    input:
        wav=training_wavs,
        manifest=MANIFEST,
    output:
        f"{RESULTS}/features/encoder_basis.json",
    log:
        f"{LOGS}/prepare/encoder_basis.log",
    benchmark:
        f"{LOGS}/benchmarks/encoder_basis.tsv"
    conda:
        "../envs/avmap.yaml"
    resources:
        mem_mb=2000,
        runtime=60,
    params:
        frontend=config["frontend"],
    script:
        "../scripts/encoder_basis.py"


rule prepare_batch:
    input:
        unpack(batch_inputs),
        manifest=MANIFEST,
        neutral=NEUTRALS,
        basis=ENCODER_BASIS,
    output:
        table=f"{RESULTS}/frames/{{batch}}.parquet",
        qc=f"{RESULTS}/qc/frames/{{batch}}.csv",
    log:
        f"{LOGS}/prepare/{{batch}}.log",
    benchmark:
        f"{LOGS}/benchmarks/prepare/{{batch}}.tsv"
    wildcard_constraints:
        batch="|".join(BATCHES),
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
        basis=ENCODER_BASIS,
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
