rule prepare_utterance:
    input:
        unpack(utterance_inputs),
        manifest=MANIFEST,
    output:
        table=f"{RESULTS}/frames/{{utt}}.parquet",
        qc=f"{RESULTS}/qc/frames/{{utt}}.json",
    params:
        frontend=config["frontend"],
    log:
        "logs/prepare/{utt}.log",
    benchmark:
        "logs/benchmarks/prepare/{utt}.tsv"
    script:
        "../scripts/prepare_utterance.py"


rule prepare_summary:
    input:
        tables=expand(f"{RESULTS}/frames/{{utt}}.parquet", utt=UTTERANCES),
        qc=expand(f"{RESULTS}/qc/frames/{{utt}}.json", utt=UTTERANCES),
    output:
        qc=report(f"{RESULTS}/qc/frames.csv", caption="../report/frames_qc.rst",
                  category="Quality control"),
        norm=f"{RESULTS}/features/norm.json",
    log:
        "logs/prepare/summary.log",
    script:
        "../scripts/prepare_summary.py"
