import json
import logging
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _log  # noqa: E402

from avmap.frontend import frames  # noqa: E402

_log.setup(snakemake)
basis = json.loads(Path(snakemake.input.basis).read_text()) if snakemake.input.basis else None
qc, stats = frames.summarise(snakemake.input.qc, snakemake.input.tables, basis)
qc.to_csv(snakemake.output.qc, index=False)
Path(snakemake.output.norm).write_text(json.dumps(stats, indent=1))
failed = qc[qc["status"] != "ok"]
for _, row in failed.iterrows():
    logging.error("utterance %s failed: %s", row["utterance"], row["error"])
noted = qc["wav_notes"].fillna("").ne("")
_log.progress(snakemake, f"front end: {len(qc) - len(failed)} of {len(qc)} utterances "
                         f"processed, {len(failed)} failed, {int(noted.sum())} with WAV notes "
                         f"(resampled, truncated, beyond +/-1; listed in {snakemake.output.qc})")
