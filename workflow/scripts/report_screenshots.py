import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _log  # noqa: E402

from avmap.output import browser  # noqa: E402

_log.setup(snakemake)
missing = browser.missing()
if missing:
    _log.fail(snakemake, f"report.screenshots is on but {missing} is not installed "
                         "(apt-get install chromium chromium-driver, or set "
                         "report.screenshots: false)")
browser.screenshots(snakemake.input[0], snakemake.output.top, snakemake.output.player)
_log.progress(snakemake, f"screenshots to {snakemake.output.top}, {snakemake.output.player}")
