from pathlib import Path

from avmap import corpus as _corpus

RESULTS = config["results"]
DEMO = not config["corpus"]["manifest"]
DEMO_DIR = f"{RESULTS}/corpus"
MANIFEST = f"{DEMO_DIR}/manifest.csv" if DEMO else config["corpus"]["manifest"]

if DEMO:
    DEMO_CFG = _corpus.CorpusConfig.from_dict(config["corpus"]["demo"])
    UTTERANCES = {u: None for u in _corpus.utterance_ids(DEMO_CFG)}
else:
    UTTERANCES = {r.utterance: r for r in _corpus.read_manifest(MANIFEST)}


def utterance_inputs(wildcards):
    """C3D and WAV of one utterance (the demo corpus's layout, or the user's manifest)."""
    row = UTTERANCES[wildcards.utt]
    if row is None:
        return {"c3d": f"{DEMO_DIR}/c3d/{wildcards.utt}.c3d",
                "wav": f"{DEMO_DIR}/wav/{wildcards.utt}.wav"}
    base = Path(MANIFEST).parent
    return {"c3d": str(base / row.c3d), "wav": str(base / row.wav)}
