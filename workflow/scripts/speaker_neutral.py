import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _log  # noqa: E402

from avmap import corpus  # noqa: E402
from avmap.frontend import frames  # noqa: E402

_log.setup(snakemake)
manifest = Path(snakemake.input.manifest)
rows = corpus.read_manifest(manifest)
cfg = frames.FrontEndConfig.from_dict(snakemake.params.frontend)
neutrals = frames.speaker_neutrals(rows, manifest.parent, cfg)
Path(snakemake.output[0]).write_text(json.dumps(neutrals, indent=1))
_log.progress(snakemake, ", ".join(f"{s}: {n['takes']} takes ({len(n['skipped'])} skipped)"
                                   for s, n in neutrals.items()))
