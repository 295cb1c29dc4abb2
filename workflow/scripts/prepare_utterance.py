import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _log  # noqa: E402

from avmap import corpus, frames  # noqa: E402

_log.setup(snakemake)
utt = snakemake.wildcards.utt
row = next(r for r in corpus.read_manifest(snakemake.input.manifest) if r.utterance == utt)
table, qc = frames.process_utterance(utt, row.split, snakemake.input.c3d, snakemake.input.wav,
                                     frames.FrontEndConfig.from_dict(snakemake.params.frontend),
                                     row.offset_s)
frames.write_outputs(table, qc, snakemake.output.table, snakemake.output.qc)
