import json
import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).parent))
import _log  # noqa: E402

from avmap import corpus, features, report, synthesis  # noqa: E402

_log.setup(snakemake)
notes = {name: what for name, (what, _) in synthesis.VARIANTS.items()}
notes.update(ridge="ridge regression from the 13-frame audio window",
             mlp="feed-forward network (one ReLU layer) from the audio window's whitened PCA",
             gmm="joint-density GMM regression (MMSE) from the audio window's PCA",
             **{"gmm-mlpg": "GMM mapping with dynamic features: conditional Gaussians of "
                            "[frame, delta, delta-delta], MLPG over the utterance"})
truth = pd.concat([pd.read_parquet(p) for p in snakemake.input.tables], ignore_index=True)
manifest = Path(snakemake.input.manifest)
shown = set(report.shown_utterances(truth).values())
wavs = {row.utterance: features.read_wav(manifest.parent / row.wav)
        for row in corpus.read_manifest(manifest) if row.utterance in shown}
page, pngs = report.build(
    snakemake.params.config, pd.read_csv(snakemake.input.frames_qc),
    pd.read_csv(snakemake.input.training_qc), pd.read_csv(snakemake.input.metrics),
    json.loads(Path(snakemake.input.default).read_text())["default"], truth,
    pd.concat([pd.read_parquet(p) for p in list(snakemake.input.synthesis)
               + [snakemake.input.baselines]], ignore_index=True), notes,
    {Path(p).stem: Path(p).read_bytes() for p in snakemake.input.animations},
    {Path(p).stem.rsplit("_", 1)[-1]: Path(p).read_bytes() for p in snakemake.input.strips},
    pd.read_csv(snakemake.input.corpus_stats), pd.read_csv(snakemake.input.ci), wavs)
Path(snakemake.output.html).write_text(page)
Path(snakemake.output.traces).write_bytes(pngs["traces"])
Path(snakemake.output.bars).write_bytes(pngs["bars"])
