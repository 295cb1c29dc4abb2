import json
import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).parent))
import _log  # noqa: E402

from avmap import corpus  # noqa: E402
from avmap.frontend import features  # noqa: E402
from avmap.report import document  # noqa: E402

_log.setup(snakemake)
truth = pd.concat([pd.read_parquet(p) for p in snakemake.input.tables], ignore_index=True)
manifest = Path(snakemake.input.manifest)
shown = set(document.shown_utterances(truth).values())
wavs = {row.utterance: features.read_wav(manifest.parent / row.wav)
        for row in corpus.read_manifest(manifest) if row.utterance in shown}
page, pngs = document.build(document.ReportInputs(
    config=snakemake.params.config, frames_qc=pd.read_csv(snakemake.input.frames_qc),
    training_qc=pd.read_csv(snakemake.input.training_qc),
    metrics=pd.read_csv(snakemake.input.metrics),
    default=json.loads(Path(snakemake.input.default).read_text())["default"], truth=truth,
    preds=pd.concat([pd.read_parquet(p) for p in list(snakemake.input.synthesis)
                     + [snakemake.input.baselines]], ignore_index=True),
    animations={Path(p).stem: Path(p).read_bytes() for p in snakemake.input.animations},
    strips={Path(p).stem.rsplit("_", 1)[-1]: Path(p).read_bytes()
            for p in snakemake.input.strips},
    corpus_stats=pd.read_csv(snakemake.input.corpus_stats),
    intervals=pd.read_csv(snakemake.input.ci), wavs=wavs,
    mouth_cues=pd.read_csv(snakemake.input.mouth_cues),
    adaptation=pd.read_csv(snakemake.input.adaptation)))
Path(snakemake.output.html).write_text(page)
Path(snakemake.output.traces).write_bytes(pngs["traces"])
Path(snakemake.output.bars).write_bytes(pngs["bars"])
_log.progress(snakemake, f"report to {snakemake.output.html}")
