import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).parent))
import _frames  # noqa: E402
import _log  # noqa: E402

from avmap import inversion  # noqa: E402

_log.setup(snakemake)
bank = inversion.ModelBank.from_models(_frames.models(snakemake))
transitions = inversion.subset_transitions(pd.read_parquet(snakemake.input.assignments),
                                           bank.subsets)
table = inversion.synthesize_frames(
    bank, _frames.frames(snakemake, (snakemake.wildcards.split,)),
    inversion.SynthesisConfig.from_dict(snakemake.params.synthesis), snakemake.params.window,
    transitions, lambda done, total, utt: _log.progress(
        snakemake, f"{snakemake.wildcards.split}: {utt} synthesised, {done} of {total}"))
table.to_parquet(snakemake.output[0], index=False)
