if DEMO:

    rule demo_corpus:
        output:
            manifest=MANIFEST,
            c3d=expand(f"{DEMO_DIR}/c3d/{{utt}}.c3d", utt=UTTERANCES),
            wav=expand(f"{DEMO_DIR}/wav/{{utt}}.wav", utt=UTTERANCES),
        params:
            settings=config["corpus"]["demo"],
        threads: 2
        resources:
            mem_mb=2000,
            runtime=60,
        log:
            "logs/corpus/demo_corpus.log",
        benchmark:
            "logs/benchmarks/demo_corpus.tsv"
        script:
            "../scripts/demo_corpus.py"
