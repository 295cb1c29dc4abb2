"""Long inputs: peak memory and time of ``avmap synthesize`` and ``rhubarb`` on 1, 10 and 60
minutes of audio.

    python benchmarks/long_audio.py [--results results] [--minutes 1,10,60]
        [--against OTHER/src] [--record]

The audio: the test takes of a finished run (its corpus WAVs, at the corpus's rate), one after
another and repeated to each length, written as 16-bit WAVs in a temporary folder. Each
command runs as its own process on the run's model set; its peak resident memory (the
kernel's maximum RSS of that process) and wall time are printed, with the memory growth per
minute of audio between the shortest and the longest input. With ``--against`` each command
runs a second time on another checkout's package (``PYTHONPATH=OTHER/src``) in the same run,
its figures beside this one's and whether the two wrote the same bytes.
"""
import argparse
import filecmp
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _record  # noqa: E402

import numpy as np  # noqa: E402
import soundfile  # noqa: E402

from avmap import corpus  # noqa: E402
from avmap.frontend import features  # noqa: E402


def _write(path: Path, takes: list[np.ndarray], rate: int, minutes: float) -> None:
    """``minutes`` of the takes one after another, repeated, as a 16-bit WAV (written a take
    at a time)."""
    left = int(minutes * 60 * rate)
    with soundfile.SoundFile(path, "w", rate, 1, subtype="PCM_16") as f:
        while left > 0:
            for x in takes:
                f.write(x[:left])
                left -= len(x[:left])
                if left <= 0:
                    break


#: Runs the command in a child of a small process and prints the child's peak RSS (kB): a
#: process spawned by this one (vfork) would report this process's peak as its own.
_MEASURE = """
import os, sys
pid = os.fork()
if pid == 0:
    os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
    os.execv(sys.argv[1], sys.argv[1:])
_, status, usage = os.wait4(pid, 0)
print(usage.ru_maxrss)
sys.exit(os.waitstatus_to_exitcode(status))
"""


def _run(cmd: list[str], src: str | None = None) -> tuple[float, float]:
    """(wall s, peak RSS MB) of a command run as a child process (on the package in ``src``
    when given); fails loudly on an error."""
    env = {**os.environ, "PYTHONPATH": src} if src else None
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", _MEASURE, *cmd], capture_output=True,
                          text=True, env=env)
    wall = time.perf_counter() - t0
    if proc.returncode:
        raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr}")
    return wall, int(proc.stdout.split()[-1]) / 1024


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--results", default="results")
    ap.add_argument("--minutes", default="1,10,60")
    ap.add_argument("--against", help="another checkout's src folder, run beside this one")
    args = ap.parse_args()
    results = Path(args.results)
    manifest = results / "corpus" / "manifest.csv"
    rows = [r for r in corpus.read_manifest(manifest) if r.split == "test"]
    read = [features.read_wav(manifest.parent / r.wav) for r in rows]
    rate = read[0][1]
    takes = [x for x, r in read if r == rate]
    models = str(results / "models")
    bin_dir = Path(sys.executable).parent
    avmap, rhubarb = str(bin_dir / "avmap"), str(bin_dir / "rhubarb")
    commands = {
        "synthesize (FAP CSV)": lambda wav, out: [avmap, "synthesize", "--models", models,
                                                  "--wav", wav, "--out", f"{out}.csv"],
        "synthesize --format arkit": lambda wav, out: [avmap, "synthesize", "--models", models,
                                                       "--wav", wav, "--out", f"{out}_a.csv",
                                                       "--format", "arkit"],
        "rhubarb (TSV)": lambda wav, out: [rhubarb, "--models", models, "-o", f"{out}.tsv",
                                           wav],
    }
    minutes = [float(m) for m in args.minutes.split(",")]
    print(f"{len(takes)} test takes at {rate} Hz repeated to {args.minutes} min; peak RSS of "
          "each command's process and its wall time")
    variants = {"this": None} | ({"against": args.against} if args.against else {})
    with tempfile.TemporaryDirectory() as tmp:
        table = {(name, v): [] for name in commands for v in variants}
        for m in minutes:
            wav = str(Path(tmp) / f"long{m:g}.wav")
            _write(Path(wav), takes, rate, m)
            for name, cmd in commands.items():
                written = []
                for v, src in variants.items():
                    out = Path(tmp) / v / f"out{m:g}"
                    out.parent.mkdir(exist_ok=True)
                    wall, rss = _run(cmd(wav, str(out)), src)
                    table[name, v].append((rss, wall))
                    written.append(sorted(out.parent.glob(f"{out.name}*")))
                    print(f"{m:5g} min, {name:26s} {v:7s}: peak RSS {rss:6.0f} MB, "
                          f"{wall:6.1f} s ({m * 60 / wall:.0f}x real time)", flush=True)
                if len(written) > 1:
                    # compared a block at a time: this process's memory stays small (a child
                    # spawned by vfork reports its parent's resident memory as its own peak)
                    same = [filecmp.cmp(a, b, shallow=False) for a, b in zip(*written)]
                    print(f"{m:5g} min, {name:26s}: the same bytes written: "
                          f"{'yes' if all(same) and same else 'NO'}", flush=True)
                    for files in written:
                        for f in files:
                            f.unlink()
            os.remove(wav)
        if len(minutes) > 1:
            for (name, v), rows in table.items():
                growth = (rows[-1][0] - rows[0][0]) / (minutes[-1] - minutes[0])
                print(f"{name:26s} {v:7s}: {growth:+.1f} MB per minute of audio "
                      f"({minutes[0]:g} -> {minutes[-1]:g} min)")


if __name__ == "__main__":
    with _record.recorded(Path(__file__).stem):
        main()
