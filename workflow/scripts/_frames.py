"""Loading of the frames shared by the workflow scripts."""
import json
from pathlib import Path

from avmap.frontend import windows


def frames(snakemake, splits) -> windows.FrameSet:
    norm = json.loads(Path(snakemake.input.norm).read_text())
    return windows.load_frames(snakemake.input.tables, norm, splits=splits)


def training_frames(snakemake) -> windows.FrameSet:
    return frames(snakemake, ("train",))
