from avmap.model import clustering as _clustering
from avmap.model import training as _training

N_SHARDS = _training.n_shards(
    _clustering.ClusteringConfig.from_dict(config["clustering"]).n_classes,
    config["fhmm"]["shard_size"],
)


rule train_shard:
    input:
        tables=FRAME_TABLES,
        norm=f"{RESULTS}/features/norm.json",
        assignments=f"{RESULTS}/clusters/assignments.parquet",
    output:
        npz=f"{RESULTS}/models/shard{{shard}}.npz",
        meta=f"{RESULTS}/models/shard{{shard}}.json",
        qc=f"{RESULTS}/qc/training/shard{{shard}}.csv",
    log:
        f"{LOGS}/train/shard{{shard}}.log",
    benchmark:
        f"{LOGS}/benchmarks/train/shard{{shard}}.tsv"
    wildcard_constraints:
        shard=r"\d+",
    priority: 1
    conda:
        "../envs/avmap.yaml"
    resources:
        mem_mb=2000,
        runtime=120,
    params:
        fhmm=config["fhmm"],
        window=config["clustering"]["window"],
        n_shards=N_SHARDS,
    script:
        "../scripts/train_shard.py"


rule training_summary:
    input:
        qc=expand(f"{RESULTS}/qc/training/shard{{shard}}.csv", shard=range(N_SHARDS)),
        clusters=f"{RESULTS}/qc/clusters.csv",
        meta=expand(f"{RESULTS}/models/shard{{shard}}.json", shard=range(N_SHARDS)),
        norm=f"{RESULTS}/features/norm.json",
    output:
        qc=report(
            f"{RESULTS}/qc/training.csv",
            caption="../report/training_qc.rst",
            category="Quality control",
        ),
        manifest=f"{RESULTS}/models/manifest.json",
    log:
        f"{LOGS}/train/summary.log",
    benchmark:
        f"{LOGS}/benchmarks/training_summary.tsv"
    conda:
        "../envs/avmap.yaml"
    resources:
        mem_mb=500,
        runtime=5,
    params:
        fhmm=config["fhmm"],
        window=config["clustering"]["window"],
    script:
        "../scripts/training_summary.py"


rule hybrid:
    input:
        tables=FRAME_TABLES,
        norm=f"{RESULTS}/features/norm.json",
        models=expand(f"{RESULTS}/models/shard{{shard}}.npz", shard=range(N_SHARDS)),
        meta=expand(f"{RESULTS}/models/shard{{shard}}.json", shard=range(N_SHARDS)),
        manifest=f"{RESULTS}/models/manifest.json",
        regression=f"{RESULTS}/models/expert_{config['synthesis']['hybrid_expert']}.npz",
        assignments=f"{RESULTS}/clusters/assignments.parquet",
    output:
        npz=f"{RESULTS}/models/hybrid.npz",
        meta=f"{RESULTS}/models/hybrid.json",
    log:
        f"{LOGS}/train/hybrid.log",
    benchmark:
        f"{LOGS}/benchmarks/hybrid.tsv"
    priority: 1
    conda:
        "../envs/avmap.yaml"
    threads: 2
    resources:
        mem_mb=frames_mem_mb,
        runtime=60,
    params:
        synthesis=config["synthesis"],
        fhmm=config["fhmm"],
        window=config["clustering"]["window"],
        n_shards=N_SHARDS,
    script:
        "../scripts/hybrid.py"


rule exports:
    input:
        tables=FRAME_TABLES,
        norm=f"{RESULTS}/features/norm.json",
    output:
        shapes=f"{RESULTS}/models/mouth_shapes.json",
        arkit=f"{RESULTS}/models/arkit.json",
    log:
        f"{LOGS}/train/exports.log",
    benchmark:
        f"{LOGS}/benchmarks/exports.tsv"
    conda:
        "../envs/avmap.yaml"
    resources:
        mem_mb=frames_mem_mb,
        runtime=30,
    params:
        mouth_shapes=config["mouth_shapes"],
        window=config["clustering"]["window"],
    script:
        "../scripts/exports.py"
