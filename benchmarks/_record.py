"""``--record``: a benchmark's printed figures also go to docs/benchmarks/<script>.md, with the
command, the machine and the date, for the documentation site to include.

    python benchmarks/streaming.py --results results --record
"""
import contextlib
import datetime
import io
import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


class _Tee(io.TextIOBase):
    def __init__(self, *streams):
        self.streams = streams

    def write(self, text):
        for s in self.streams:
            s.write(text)
        return len(text)

    def flush(self):
        for s in self.streams:
            s.flush()


def machine() -> str:
    """CPU model, cores, whether it has AVX-512, and the OS."""
    model, avx512 = platform.processor() or "unknown CPU", False
    try:
        info = Path("/proc/cpuinfo").read_text()
        model = next(line.split(":", 1)[1].strip() for line in info.splitlines()
                     if line.startswith("model name"))
        avx512 = "avx512f" in info
    except (OSError, StopIteration):
        pass
    return (f"{model}, {os.cpu_count()} cores, {'with' if avx512 else 'without'} AVX-512, "
            f"{platform.system()} {platform.release()}, Python {platform.python_version()}")


@contextlib.contextmanager
def recorded(name: str):
    """Run the benchmark; with ``--record`` on the command line (removed before the benchmark
    parses it), write what it printed to docs/benchmarks/``name``.md."""
    if "--record" not in sys.argv:
        yield
        return
    sys.argv.remove("--record")
    command = "python " + shlex.join([f"benchmarks/{Path(sys.argv[0]).name}"] + sys.argv[1:])
    buf = io.StringIO()
    with contextlib.redirect_stdout(_Tee(sys.stdout, buf)):
        yield
    commit = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"],
                            capture_output=True, text=True).stdout.strip() or "unknown"
    out = REPO / "docs" / "benchmarks" / f"{name}.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(f"`{command}`, on {datetime.date.today().isoformat()} at commit {commit}; "
                   f"{machine()}:\n\n```text\n{buf.getvalue().rstrip()}\n```\n")
