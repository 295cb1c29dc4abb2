"""Logging set-up shared by the workflow scripts: the rule's log file gets every message."""
import logging


def setup(snakemake):
    path = snakemake.log[0] if snakemake.log else None
    logging.basicConfig(filename=path, level=logging.INFO, force=True,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
