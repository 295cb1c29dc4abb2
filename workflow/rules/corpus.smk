if DEMO:

    rule demo_corpus:
        output:
            manifest=MANIFEST,
            c3d=expand(f"{DEMO_DIR}/c3d/{{utt}}.c3d", utt=UTTERANCES),
            wav=expand(f"{DEMO_DIR}/wav/{{utt}}.wav", utt=UTTERANCES),
        log:
            f"{LOGS}/corpus/demo_corpus.log",
        benchmark:
            f"{LOGS}/benchmarks/demo_corpus.tsv"
        conda:
            "../envs/avmap.yaml"
        threads: 2
        resources:
            mem_mb=2000,
            runtime=60,
        params:
            settings=config["corpus"]["demo"],
        script:
            "../scripts/demo_corpus.py"
