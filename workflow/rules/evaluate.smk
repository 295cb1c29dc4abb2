rule evaluate:
    input:
        tables=FRAME_TABLES,
        synthesis=expand(f"{RESULTS}/synthesis/{{split}}.parquet", split=["validation", "test"]),
        baselines=f"{RESULTS}/synthesis/baselines.parquet",
    output:
        metrics=report(f"{RESULTS}/metrics.csv", caption="../report/metrics.rst",
                       category="Results"),
        default=f"{RESULTS}/default_method.json",
    params:
        synthesis=config["synthesis"],
        window=config["clustering"]["window"],
        deltas=config["frontend"]["deltas"],
    resources:
        mem_mb=2000,
        runtime=15,
    log:
        "logs/evaluate/evaluate.log",
    benchmark:
        "logs/benchmarks/evaluate.tsv"
    script:
        "../scripts/evaluate.py"
