import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _log  # noqa: E402

from avmap.evaluation import corpus_stats  # noqa: E402

_log.setup(snakemake)
table = corpus_stats.from_files(snakemake.input.tables, snakemake.input.manifest)
table.to_csv(snakemake.output[0], index=False)
_log.progress(snakemake, f"{int(table['close'].sum())} of {len(table)} statistics close to "
                         "real speech")
