import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _log  # noqa: E402

from avmap import corpus  # noqa: E402
from avmap.demo import generator  # noqa: E402

_log.setup(snakemake)
manifest = generator.generate(Path(snakemake.output.manifest).parent,
                           generator.DemoConfig.from_dict(snakemake.params.settings),
                           processes=snakemake.threads)
_log.progress(snakemake, f"{len(corpus.read_manifest(manifest))} utterances written")
