import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _log  # noqa: E402

from avmap import corpus  # noqa: E402
from avmap.frontend import frames  # noqa: E402

_log.setup(snakemake)
wanted = snakemake.params.utterances
manifest = Path(snakemake.input.manifest)
rows = {r.utterance: r for r in corpus.read_manifest(manifest)}
cfg = frames.FrontEndConfig.from_dict(snakemake.params.frontend)
cfg.audio_rate = cfg.audio_rate or frames.corpus_rate(rows.values(), manifest.parent)
neutrals = json.loads(Path(snakemake.input.neutral).read_text()) if snakemake.input.neutral else None
basis = json.loads(Path(snakemake.input.basis).read_text()) if snakemake.input.basis else None
table, qc = frames.process_batch([rows[u] for u in wanted], manifest.parent, cfg, neutrals,
                                 basis)
table.to_parquet(snakemake.output.table, index=False)
qc.to_csv(snakemake.output.qc, index=False)
ok = int((qc["status"] == "ok").sum())
_log.progress(snakemake, f"{snakemake.wildcards.batch}: {len(qc)} takes, {ok} ok, "
                         f"{len(qc) - ok} failed, {len(table)} frames")
