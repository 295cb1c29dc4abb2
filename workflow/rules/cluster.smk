_VISUAL_KEYS = ("n_pass1", "n_pass2", "min_run_s", "window", "seed")


rule visual_classes:
    input:
        tables=FRAME_TABLES,
        norm=f"{RESULTS}/features/norm.json",
    output:
        classes=f"{RESULTS}/clusters/visual.parquet",
        qc=f"{RESULTS}/qc/visual_classes.json",
    log:
        f"{LOGS}/cluster/visual_classes.log",
    benchmark:
        f"{LOGS}/benchmarks/visual_classes.tsv"
    priority: 1
    conda:
        "../envs/avmap.yaml"
    resources:
        mem_mb=frames_mem_mb,
        runtime=30,
    params:
        # only the keys the visual passes use, so that other changes do not rerun them
        clustering={k: config["clustering"][k] for k in _VISUAL_KEYS},
    script:
        "../scripts/visual_classes.py"


rule audio_subclasses:
    input:
        tables=FRAME_TABLES,
        norm=f"{RESULTS}/features/norm.json",
        classes=f"{RESULTS}/clusters/visual.parquet",
    output:
        assignments=f"{RESULTS}/clusters/assignments.parquet",
        qc=f"{RESULTS}/qc/clusters.csv",
    log:
        f"{LOGS}/cluster/audio_subclasses.log",
    benchmark:
        f"{LOGS}/benchmarks/audio_subclasses.tsv"
    priority: 1
    conda:
        "../envs/avmap.yaml"
    # One core: it runs beside the baselines job (which starts once the front end is done)
    # instead of waiting for it to free both; at paper scale 38 s instead of 24 s, but the
    # training starts 86 s earlier (pipeline 371 s against 424 s, with 64 utterances per
    # front-end job; k-means of 2 visual classes at once gives the same result).
    threads: 1
    resources:
        mem_mb=frames_mem_mb,
        runtime=30,
    params:
        clustering=config["clustering"],
    script:
        "../scripts/audio_subclasses.py"
