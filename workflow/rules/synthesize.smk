rule synthesize:
    input:
        tables=FRAME_TABLES,
        norm=f"{RESULTS}/features/norm.json",
        models=expand(f"{RESULTS}/models/shard{{shard}}.npz", shard=range(N_SHARDS)),
        meta=expand(f"{RESULTS}/models/shard{{shard}}.json", shard=range(N_SHARDS)),
        manifest=f"{RESULTS}/models/manifest.json",
        hybrid=f"{RESULTS}/models/hybrid.npz",
        assignments=f"{RESULTS}/clusters/assignments.parquet",
    output:
        f"{RESULTS}/synthesis/{{split}}.parquet",
    log:
        f"{LOGS}/synthesize/{{split}}.log",
    benchmark:
        f"{LOGS}/benchmarks/synthesize/{{split}}.tsv"
    wildcard_constraints:
        split="|".join(EVAL_SPLITS),
    priority: 1
    conda:
        "../envs/avmap.yaml"
    # One thread: the three splits' jobs run beside the side jobs still running (the exports)
    # instead of waiting for both cores; --set-threads synthesize=N gives each N.
    threads: 1
    resources:
        mem_mb=frames_mem_mb,
        runtime=60,
    params:
        synthesis=config["synthesis"],
        window=config["clustering"]["window"],
    script:
        "../scripts/synthesize.py"


rule baselines:
    input:
        tables=FRAME_TABLES,
        norm=f"{RESULTS}/features/norm.json",
    output:
        table=f"{RESULTS}/synthesis/baselines.parquet",
        ridge=f"{RESULTS}/models/expert_ridge.npz",
        mlp=f"{RESULTS}/models/expert_mlp.npz",
    log:
        f"{LOGS}/synthesize/baselines.log",
    benchmark:
        f"{LOGS}/benchmarks/synthesize/baselines.tsv"
    # Scheduling: the longest single job, which the hybrid waits for, first once the frames
    # exist; then the Fused HMM's chain (priority 1); the reports' side jobs (0) fill in.
    priority: 2
    conda:
        "../envs/avmap.yaml"
    resources:
        mem_mb=frames_mem_mb,
        runtime=60,
    params:
        baselines=config["baselines"],
        methods=config["synthesis"]["methods"],
        window=config["clustering"]["window"],
        splits=EVAL_SPLITS,
    script:
        "../scripts/baselines.py"
