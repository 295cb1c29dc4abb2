rule report:
    input:
        tables=FRAME_TABLES,
        frames_qc=f"{RESULTS}/qc/frames.csv",
        corpus_stats=f"{RESULTS}/qc/corpus_stats.csv",
        training_qc=f"{RESULTS}/qc/training.csv",
        metrics=f"{RESULTS}/metrics.csv",
        ci=f"{RESULTS}/metrics_ci.csv",
        mouth_cues=f"{RESULTS}/mouth_cues.csv",
        adaptation=f"{RESULTS}/adaptation.csv",
        default=f"{RESULTS}/default_method.json",
        synthesis=expand(f"{RESULTS}/synthesis/{{split}}.parquet", split=EVAL_SPLITS),
        baselines=f"{RESULTS}/synthesis/baselines.parquet",
        animations=expand(f"{RESULTS}/animations/{{split}}.gif", split=ANIMATED_SPLITS),
        strips=expand(
            f"{RESULTS}/figures/fig3_strip_{{split}}.png", split=ANIMATED_SPLITS
        ),
        manifest=MANIFEST,
    output:
        html=f"{RESULTS}/report.html",
        traces=report(
            f"{RESULTS}/figures/fig1_traces.png",
            caption="../report/fig1.rst",
            category="Figures",
        ),
        bars=report(
            f"{RESULTS}/figures/fig2_bars.png",
            caption="../report/fig2.rst",
            category="Figures",
        ),
    log:
        f"{LOGS}/report/report.log",
    benchmark:
        f"{LOGS}/benchmarks/report.tsv"
    conda:
        "../envs/avmap.yaml"
    resources:
        mem_mb=frames_mem_mb,
        runtime=15,
    params:
        config=config,
    script:
        "../scripts/report.py"


rule report_screenshots:
    input:
        f"{RESULTS}/report.html",
    output:
        top=report(
            f"{RESULTS}/figures/report_top.png",
            caption="../report/screenshots.rst",
            category="Report",
        ),
        player=report(
            f"{RESULTS}/figures/report_player.png",
            caption="../report/screenshots.rst",
            category="Report",
        ),
    log:
        f"{LOGS}/report/screenshots.log",
    benchmark:
        f"{LOGS}/benchmarks/report_screenshots.tsv"
    conda:
        "../envs/avmap.yaml"
    resources:
        mem_mb=1500,
        runtime=5,
    script:
        "../scripts/report_screenshots.py"
