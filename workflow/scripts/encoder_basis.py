import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _log  # noqa: E402

from avmap import corpus  # noqa: E402
from avmap.frontend import frames  # noqa: E402

_log.setup(snakemake)
manifest = Path(snakemake.input.manifest)
cfg = frames.FrontEndConfig.from_dict(snakemake.params.frontend)
basis = frames.encoder_basis(corpus.read_manifest(manifest), manifest.parent, cfg)
Path(snakemake.output[0]).write_text(json.dumps(basis))
_log.progress(snakemake, f"{cfg.audio} basis: {basis['states']} states of {basis['takes']} "
                         f"training takes ({len(basis['skipped'])} skipped), {len(basis['mean'])}"
                         f" -> {len(basis['components'])} dims keeping "
                         f"{sum(basis['explained']):.3f} of the variance")
