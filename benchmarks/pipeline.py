"""The whole pipeline from scratch on 2 cores: wall time, per-rule time and peak memory.

    python benchmarks/pipeline.py [--paper-scale] [--workdir DIR] [--set frontend.deltas=causal]
        [--record]

Runs `snakemake --cores 2` on the demo corpus (default size, or the paper's 129 x 5 + 9) in
a fresh working directory, then sums Snakemake's per-job benchmark files by rule.
"""
import argparse
import csv
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).parent))
import _record  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--paper-scale", action="store_true")
    ap.add_argument("--workdir", help="where to run (default: a new temporary folder)")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="change one config value (YAML syntax), e.g. frontend.deltas=causal")
    args = ap.parse_args()
    work = Path(args.workdir or tempfile.mkdtemp(prefix="avmap-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    cfg = yaml.safe_load((REPO / "config.yaml").read_text())
    if args.paper_scale:
        cfg["corpus"]["demo"].update(sentences=129, repetitions=5, test_sentences=9)
    for item in args.set:
        path, _, value = item.partition("=")
        *parents, key = path.split(".")
        node = cfg
        for part in parents:
            node = node[part]
        node[key] = yaml.safe_load(value)
    (work / "config.yaml").write_text(yaml.safe_dump(cfg))
    snakemake = str(Path(sys.executable).with_name("snakemake"))
    t0 = time.perf_counter()
    res = subprocess.run([snakemake, "-s", str(REPO / "Snakefile"), "-d", str(work),
                          "--cores", "2", "-q"], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if res.returncode:
        sys.exit(f"pipeline failed:\n{res.stderr[-3000:]}")
    per_rule = defaultdict(lambda: [0, 0.0, 0.0, [], []])   # jobs, s, max RSS MB, starts, ends
    for tsv in (work / cfg["results"] / "logs" / "benchmarks").rglob("*.tsv"):
        rule = tsv.parent.name if tsv.parent.name != "benchmarks" else tsv.stem
        with open(tsv) as h:
            row = next(csv.DictReader(h, delimiter="\t"))
        entry = per_rule[rule]
        entry[0] += 1
        entry[1] += float(row["s"])
        entry[2] = max(entry[2], float(row["max_rss"]) if row["max_rss"] != "NA" else 0.0)
        end = tsv.stat().st_mtime                  # written when the job ends
        entry[3].append(end - float(row["s"]))
        entry[4].append(end)
    print(f"pipeline ({'paper scale' if args.paper_scale else 'default demo corpus'}) in "
          f"{work}: {wall:.0f} s wall on 2 cores (target 5 min)")
    print(f"{'rule':<20}{'jobs':>6}{'job-seconds':>14}{'wall span s':>13}{'peak RSS MB':>14}")
    for rule, (jobs, secs, rss, starts, ends) in sorted(per_rule.items(),
                                                         key=lambda kv: -kv[1][1]):
        span = max(ends) - min(starts)             # first start to last end of the stage
        print(f"{rule:<20}{jobs:>6}{secs:>14.1f}{span:>13.1f}{rss:>14.0f}")


if __name__ == "__main__":
    with _record.recorded("pipeline-paper-scale" if "--paper-scale" in sys.argv else "pipeline"):
        main()
