import json
import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).parent))
import _frames  # noqa: E402
import _log  # noqa: E402

from avmap.app import modelset  # noqa: E402
from avmap.evaluation import scoring  # noqa: E402
from avmap.synthesis import guard, methods as registry, synthesize  # noqa: E402

_log.setup(snakemake)
truth = pd.concat([pd.read_parquet(p) for p in snakemake.input.tables], ignore_index=True)
preds = pd.concat([pd.read_parquet(p) for p in
                   list(snakemake.input.synthesis) + [snakemake.input.baselines]],
                  ignore_index=True)
faps = [c for c in preds.columns if c.startswith("fap")]
table = scoring.metrics(preds, truth, faps)
cfg = synthesize.SynthesisConfig.from_dict(snakemake.params.synthesis)
half, deltas, audio = snakemake.params.window // 2, snakemake.params.deltas, snakemake.params.audio
table["delay_ms"] = table["method"].map(lambda m: registry.get(m).delay_ms(half, deltas, audio))
default, stream_default = scoring.default_methods(table, cfg, half, deltas, audio)
table.to_csv(snakemake.output.metrics, index=False)
baseline = scoring.best_baseline(table)
ci = scoring.bootstrap(preds, truth, faps, dict.fromkeys(snakemake.params.splits, baseline))
ci.insert(2, "reference", baseline)
ci.to_csv(snakemake.output.ci, index=False)
Path(snakemake.output.default).write_text(json.dumps({"default": default}, indent=1))
models = Path(snakemake.output.synthesis).parent
voice = guard.voice_range(modelset.open_model_set(models, verify=False).bank,
                          _frames.frames(snakemake, ["train"] + snakemake.params.splits))
modelset.write_synthesis(models, snakemake.params.synthesis, default, stream_default, voice)
modelset.write_checksums(Path(snakemake.output.checksums).parent)
_log.progress(snakemake, f"{table['method'].nunique()} methods evaluated; default {default}, "
                         f"streaming default {stream_default}, best baseline {baseline}; "
                         f"voice guard: takes below every training voice "
                         + ", ".join(f"{k} {v:.0%}" for k, v in voice["unlike"].items()))
