rule animate:
    input:
        tables=FRAME_TABLES,
        synthesis=f"{RESULTS}/synthesis/{{split}}.parquet",
        default=f"{RESULTS}/default_method.json",
        manifest=MANIFEST,
    output:
        gif=report(f"{RESULTS}/animations/{{split}}.gif", caption="../report/animation.rst",
                   category="Animations", subcategory="{split}"),
        strip=report(f"{RESULTS}/figures/fig3_strip_{{split}}.png",
                     caption="../report/fig3.rst", category="Figures"),
    wildcard_constraints:
        split="validation|test",
    params:
        fps=25,
    resources:
        mem_mb=1000,
        runtime=15,
    log:
        "logs/render/{split}.log",
    benchmark:
        "logs/benchmarks/render/{split}.tsv"
    script:
        "../scripts/animate.py"
