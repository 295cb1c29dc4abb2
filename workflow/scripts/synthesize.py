import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).parent))
import _frames  # noqa: E402
import _log  # noqa: E402

from avmap.app import modelset  # noqa: E402
from avmap.synthesis import subsets, synthesize, trajectory  # noqa: E402

_log.setup(snakemake)
ms = modelset.open_model_set(Path(snakemake.input.manifest).parent,
                             verify=False)             # the set is complete after evaluate
bank = ms.bank
transitions = subsets.subset_transitions(pd.read_parquet(snakemake.input.assignments),
                                         bank.subsets)
fs = _frames.frames(snakemake, (snakemake.wildcards.split,))
table = synthesize.synthesize_frames(
    bank, fs,
    synthesize.SynthesisConfig.from_dict(snakemake.params.synthesis), snakemake.params.window,
    transitions, lambda done, total, utt: _log.progress(
        snakemake, f"{snakemake.wildcards.split}: {utt} synthesised, {done} of {total}"),
    trajectory.dynamics(ms.norm, fs.visual_columns), snakemake.threads, ms.hybrid())
table.to_parquet(snakemake.output[0], index=False)
