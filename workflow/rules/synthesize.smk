rule synthesize:
    input:
        tables=FRAME_TABLES,
        norm=f"{RESULTS}/features/norm.json",
        models=expand(f"{RESULTS}/models/shard{{shard}}.npz", shard=range(N_SHARDS)),
        meta=expand(f"{RESULTS}/models/shard{{shard}}.json", shard=range(N_SHARDS)),
        assignments=f"{RESULTS}/clusters/assignments.parquet",
    output:
        f"{RESULTS}/synthesis/{{split}}.parquet",
    wildcard_constraints:
        split="validation|test",
    params:
        synthesis=config["synthesis"],
        window=config["clustering"]["window"],
    resources:
        mem_mb=3000,
        runtime=60,
    log:
        "logs/synthesize/{split}.log",
    benchmark:
        "logs/benchmarks/synthesize/{split}.tsv"
    script:
        "../scripts/synthesize.py"


rule baselines:
    input:
        tables=FRAME_TABLES,
        norm=f"{RESULTS}/features/norm.json",
    output:
        f"{RESULTS}/synthesis/baselines.parquet",
    params:
        baselines=config["baselines"],
        window=config["clustering"]["window"],
    resources:
        mem_mb=6000,
        runtime=60,
    log:
        "logs/synthesize/baselines.log",
    benchmark:
        "logs/benchmarks/synthesize/baselines.tsv"
    script:
        "../scripts/baselines.py"
