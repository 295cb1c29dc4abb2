import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).parent))
import _log  # noqa: E402

from avmap import corpus  # noqa: E402
from avmap.frontend import features  # noqa: E402
from avmap.output import render  # noqa: E402

_log.setup(snakemake)
method = json.loads(Path(snakemake.input.default).read_text())["default"]
preds = pd.read_parquet(snakemake.input.synthesis)
utt = sorted(preds["utterance"].unique())[0]          # the report's Fig. 1 sentence
truth = pd.concat([pd.read_parquet(p) for p in snakemake.input.tables], ignore_index=True)
manifest = Path(snakemake.input.manifest)
row = next(r for r in corpus.read_manifest(manifest) if r.utterance == utt)
tracks = [("ground truth", *render.table_tracks(truth, utt)),
          (f"synthesis ({method})", *render.table_tracks(preds, f"{utt}:{method}"))]
wav = features.read_wav(manifest.parent / row.wav)
n = render.animate(tracks, snakemake.output.gif, snakemake.params.fps, wav)
render.animate(tracks, snakemake.output.mp4, snakemake.params.fps, wav)
end = min(t[-1] for _, t, _ in tracks)
render.strip(tracks, snakemake.output.strip, np.linspace(0.4, min(end, 1.6), 10))
_log.progress(snakemake, f"{utt}: {n} animation frames to {snakemake.output.gif} and, with "
                         f"its sound, {snakemake.output.mp4}")
