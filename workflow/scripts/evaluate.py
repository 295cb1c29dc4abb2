import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).parent))
import _log  # noqa: E402

from avmap import evaluate, modelset, stream, synthesis  # noqa: E402

_log.setup(snakemake)
truth = pd.concat([pd.read_parquet(p) for p in snakemake.input.tables], ignore_index=True)
preds = pd.concat([pd.read_parquet(p) for p in
                   list(snakemake.input.synthesis) + [snakemake.input.baselines]],
                  ignore_index=True)
faps = [c for c in preds.columns if c.startswith("fap")]
table = evaluate.metrics(preds, truth, faps)
cfg = synthesis.SynthesisConfig.from_dict(snakemake.params.synthesis)
half = snakemake.params.window // 2
look = {name: ahead(half) for name, (_, ahead) in synthesis.VARIANTS.items()}
look.update({"ridge": half, "mlp": half, "gmm": half, "gmm-mlpg": None})
table["delay_ms"] = table["method"].map(lambda m: evaluate.delay_ms(look[m],
                                                                     snakemake.params.deltas))
budget = np.inf if cfg.max_delay_ms is None else cfg.max_delay_ms
within = [m for m in synthesis.CANDIDATES
          if evaluate.delay_ms(look[m], snakemake.params.deltas) <= budget + 1e-9]
if cfg.assembly == "auto" and not within:
    raise ValueError(f"synthesis.max_delay_ms = {budget} ms: no FHMM variant is that fast")
default = evaluate.best_method(table, within) if cfg.assembly == "auto" else cfg.assembly
streamable = [m for m in within if m in stream.STREAMABLE]
stream_default = default if default in stream.STREAMABLE or not streamable else \
    evaluate.best_method(table, streamable)
table.to_csv(snakemake.output.metrics, index=False)
baseline = evaluate.best_method(table, evaluate.BASELINES, by="acc")
ci = evaluate.bootstrap(preds, truth, faps, {"validation": baseline, "test": baseline})
ci.insert(2, "reference", baseline)
ci.to_csv(snakemake.output.ci, index=False)
Path(snakemake.output.default).write_text(json.dumps({"default": default}, indent=1))
modelset.write_synthesis(Path(snakemake.output.synthesis).parent, snakemake.params.synthesis,
                         default, stream_default)
