"""Logging set-up shared by the workflow scripts: the rule's log file gets every message.

Importing it also puts the repository's src/ first on the module path, so that the scripts
find avmap in a rule's conda environment (workflow/envs/avmap.yaml) as in the venv.
"""
import logging
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "src"))

_START = time.perf_counter()


def setup(snakemake):
    path = snakemake.log[0] if snakemake.log else None
    logging.basicConfig(filename=path, level=logging.INFO, force=True,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")


def progress(snakemake, message: str) -> None:
    """One progress line on the console (stderr, shown by Snakemake) and in the rule's log."""
    line = f"[{snakemake.rule}] {message} ({time.perf_counter() - _START:.1f} s)"
    logging.info(line)
    print(line, file=sys.stderr, flush=True)


def fail(snakemake, message: str) -> None:
    """Log ``message`` as an error in the rule's log and stop the job with it."""
    logging.error(message)
    raise SystemExit(f"[{snakemake.rule}] {message}")
