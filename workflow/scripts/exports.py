import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _frames  # noqa: E402
import _log  # noqa: E402

from avmap.model import mouth_shapes  # noqa: E402
from avmap.output import arkit  # noqa: E402

_log.setup(snakemake)
out = Path(snakemake.output.shapes).parent
fs = _frames.training_frames(snakemake)
arkit.save(out, arkit.calibrate(fs))
cfg = mouth_shapes.ShapeConfig.from_dict(snakemake.params.mouth_shapes)
est, takes = mouth_shapes.train(fs, snakemake.params.window, cfg)
mouth_shapes.save(out, est, takes)
_log.progress(snakemake, f"exports: ARKit calibration; mouth shapes: {mouth_shapes.describe(out)}")
