"""Loading of the training frames shared by the clustering and training scripts."""
import json
from pathlib import Path

from avmap import windows


def training_frames(snakemake) -> windows.FrameSet:
    norm = json.loads(Path(snakemake.input.norm).read_text())
    return windows.load_frames(snakemake.input.tables, norm, splits=("train",))
