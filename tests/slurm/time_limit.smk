# One job that outlives its time limit (1 minute): Slurm must end it, and the run report it.
rule all:
    input:
        "slept.txt",


rule sleeper:
    output:
        "slept.txt",
    resources:
        runtime=1,
        mem_mb=100,
    shell:
        "sleep 300 && touch {output}"
