"""The live server: end-to-end delay of one stream, and how many real-time streams it sustains.

    python benchmarks/live.py [--results results] [--streams 1,8,16,24,32] [--seconds 20]
        [--method M] [--record]
    python benchmarks/live.py --soak 10 [--streams 8]    # N streams for 10 minutes

Starts ``avmap serve`` on the model set of a finished run (a subprocess on a free port), then
streams the test takes' WAVs as a microphone would: 10 ms chunks of float32, each sent at its
real time. For every frame received, two delays, from the capture time of a sample (stream
start + its time in the stream, as a microphone would record it; a chunk leaves when its last
sample is captured):

- *delay*: from the capture of the sample at the frame's time stamp to the frame's arrival
  (the algorithmic delay + chunking + what the server and the network add; target:
  algorithmic + 30 ms at p95);
- *overhead*: from the capture of the last sample the frame needs to its arrival.

Capacity: N clients streaming at once (one client process, asyncio); N is sustained when
every client's overhead stays below 100 ms at p95, no frame is dropped and no client falls
behind (its overhead over the last 5 s no more than 50 ms above the first 5 s). For each N,
the server's CPU (user + system over wall time, 100 % = one core) and resident memory, and the
clients' CPU, which the same cores must give. The drawing of a browser is not included here;
the live page shows its own figure.

Soak (``--soak MINUTES``): the first count of ``--streams`` streams at real time for that long;
per minute, every stream's overhead (p50 / p95), the frames dropped and the server's resident
memory at the minute's end. Flat when the last minute's p95 is within 20 ms of the first's
and the memory grew by less than 20 MB from the end of the first minute.
"""
import argparse
import asyncio
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import _record  # noqa: E402

import numpy as np  # noqa: E402
import websockets  # noqa: E402

from avmap import corpus  # noqa: E402
from avmap.frontend import features  # noqa: E402

OVERHEAD_LIMIT_MS = 100.0
DRIFT_LIMIT_MS = 50.0
SOAK_P95_DRIFT_MS = 20.0
SOAK_RSS_GROWTH_MB = 20.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _tree(pid: int) -> list[int]:
    """``pid`` and its descendants (the server's worker processes)."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        for task in Path(f"/proc/{p}/task").iterdir():
            children = task / "children"
            if children.exists():
                todo += [int(c) for c in children.read_text().split()]
    return out


def _cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of the server and its workers."""
    total = 0.0
    for p in _tree(pid):
        fields = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()
        total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return total


def _own_cpu() -> float:
    """User + system CPU seconds of this process (the clients)."""
    t = os.times()
    return t.user + t.system


def _rss_mb(pid: int) -> float:
    """Resident memory (MB) of the server and its workers."""
    total = 0
    for p in _tree(pid):
        for line in Path(f"/proc/{p}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                total += int(line.split()[1])
    return total / 1024


async def _client(url: str, audio: np.ndarray, rate: int, start: float, seconds: float):
    """Stream ``seconds`` of ``audio`` (looped) in real time from wall time ``start``;
    returns (delays ms, overheads ms, frame times s, dropped)."""
    n = int(seconds * rate)
    x = np.resize(audio, n).astype("<f4")
    hop = rate // 100
    delays, overheads, times, dropped = [], [], [], 0
    async with websockets.connect(url, max_size=2 ** 22, compression=None) as ws:
        await ws.send(json.dumps({"type": "start", "sample_rate": rate, "format": "f32le"}))
        ready = json.loads(await ws.recv())
        delay_s = ready["delay_ms"] / 1000

        async def read():
            nonlocal dropped
            async for message in ws:
                msg = json.loads(message)
                now = time.perf_counter()
                if msg["type"] != "frames":
                    continue
                dropped = msg["dropped"]
                for f in msg["frames"]:
                    stamp = start + f["t"]           # when the stamp's sample was sent
                    last = min(stamp + delay_s, start + n / rate)
                    delays.append((now - stamp) * 1000)
                    overheads.append((now - last) * 1000)
                    times.append(f["t"])

        reader = asyncio.create_task(read())
        for k, i in enumerate(range(0, n, hop)):
            wait = start + (i + hop) / rate - time.perf_counter()   # the chunk's last sample
            if wait > 0:
                await asyncio.sleep(wait)
            await ws.send(x[i:i + hop].tobytes())
        await ws.send(json.dumps({"type": "stop"}))
        await reader
    return np.array(delays), np.array(overheads), np.array(times), dropped


async def _run(url, audio, rate, streams, seconds):
    start = time.perf_counter() + 0.5
    return await asyncio.gather(*(_client(url, audio[k % len(audio)], rate, start, seconds)
                                  for k in range(streams)))


async def _soak(url, audio, rate, streams, minutes, pid):
    """``streams`` real-time streams for ``minutes``; (their results, the server's RSS (MB)
    at the end of each minute)."""
    rss = []

    async def sample():
        for _ in range(int(minutes)):
            await asyncio.sleep(60)
            rss.append(_rss_mb(pid))

    sampler = asyncio.create_task(sample())
    out = await _run(url, audio, rate, streams, minutes * 60)
    await sampler
    return out, rss


def _report_soak(out, rss, minutes) -> None:
    p = lambda v, q: float(np.percentile(v, q)) if len(v) else float("nan")
    rows = []
    for m in range(int(minutes)):
        over = np.concatenate([o[(t >= 60 * m) & (t < 60 * (m + 1))] for _, o, t, _ in out])
        rows.append((p(over, 50), p(over, 95)))
        print(f"minute {m + 1:2d}: overhead p50 {rows[-1][0]:.1f} ms, p95 {rows[-1][1]:.1f} ms; "
              f"server RSS {rss[m]:.0f} MB")
    dropped = sum(d for _, _, _, d in out)
    drift, growth = rows[-1][1] - rows[0][1], rss[-1] - rss[0]
    flat = abs(drift) <= SOAK_P95_DRIFT_MS and growth < SOAK_RSS_GROWTH_MB and dropped == 0
    print(f"{len(out)} streams for {minutes:g} min: p95 drift {drift:+.1f} ms (limit "
          f"{SOAK_P95_DRIFT_MS:g}), memory {growth:+.1f} MB after the first minute (limit "
          f"{SOAK_RSS_GROWTH_MB:g}), {dropped} frames dropped -> {'flat' if flat else 'NOT flat'}")


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--results", default="results")
    ap.add_argument("--streams", default="1,8,16,24,32")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--method")
    ap.add_argument("--workers", type=int, default=2, help="server processes (default 2)")
    ap.add_argument("--soak", type=float, metavar="MINUTES",
                    help="the first --streams count of streams for MINUTES (whole minutes)")
    args = ap.parse_args()
    results = Path(args.results)
    manifest = results / "corpus" / "manifest.csv"
    norm = json.loads((results / "models" / "manifest.json").read_text())["norm"]
    takes = [features.to_rate(*features.read_wav(manifest.parent / r.wav), norm["audio_rate"])
             for r in corpus.read_manifest(manifest) if r.split == "test"][:8]
    rate = takes[0][1]                   # the models' rate, as a client resamples to it
    audio = [x for x, _ in takes]
    port = _free_port()
    cmd = [sys.executable, "-m", "avmap.app.cli", "serve", "--models", str(results / "models"),
           "--port", str(port), "--max-connections", "256", "--workers", str(args.workers)]
    if args.method:
        cmd += ["--method", args.method]
    server = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        print(server.stdout.readline().strip())
        url = f"ws://127.0.0.1:{port}/ws"
        for _ in range(100):
            try:
                socket.create_connection(("127.0.0.1", port), 0.2).close()
                break
            except OSError:
                time.sleep(0.1)
        asyncio.run(_run(url, audio, rate, 1, 3.0))               # warm the kernels up
        if args.soak:
            n = int(args.streams.split(",")[0])
            print(f"soak: {n} streams, 10 ms chunks in real time, for {args.soak:g} min; "
                  f"{args.workers} worker process(es)")
            out, rss = asyncio.run(_soak(url, audio, rate, n, int(args.soak), server.pid))
            _report_soak(out, rss, int(args.soak))
            return
        print(f"{args.seconds:g} s per stream, 10 ms chunks sent in real time; delays in ms "
              f"(p50 / p95 / p99); server CPU (100 % = one core) and memory")
        for n in (int(s) for s in args.streams.split(",")):
            cpu0, own0, t0 = _cpu_seconds(server.pid), _own_cpu(), time.perf_counter()
            out = asyncio.run(_run(url, audio, rate, n, args.seconds))
            wall = time.perf_counter() - t0
            cpu = (_cpu_seconds(server.pid) - cpu0) / wall * 100
            clients = (_own_cpu() - own0) / wall * 100
            delays = np.concatenate([d for d, _, _, _ in out])
            over = np.concatenate([o for _, o, _, _ in out])
            dropped = sum(d for _, _, _, d in out)
            drift = max(np.median(o[t > t.max() - 5]) - np.median(o[t < 5]) for _, o, t, _ in out)
            ok = (max(np.percentile(o, 95) for _, o, _, _ in out) < OVERHEAD_LIMIT_MS
                  and dropped == 0 and drift < DRIFT_LIMIT_MS)
            p = lambda v: " / ".join(f"{np.percentile(v, q):.1f}" for q in (50, 95, 99))
            print(f"{n:3d} streams: delay {p(delays)}; overhead {p(over)}; drift "
                  f"{drift:+.1f} ms; dropped {dropped}; server CPU {cpu:.0f} %, RSS "
                  f"{_rss_mb(server.pid):.0f} MB; clients' CPU {clients:.0f} % -> "
                  f"{'sustained' if ok else 'NOT sustained'}")
        status = json.loads(subprocess.run(["curl", "-s", f"http://127.0.0.1:{port}/status"],
                                           capture_output=True, text=True).stdout or "{}")
        print(f"one worker after the runs (its /status): {status.get('open')} open connections, "
              f"{status.get('tasks')} tasks, {status.get('frames_sent')} frames sent, "
              f"{status.get('frames_dropped')} dropped")
    finally:
        server.terminate()
        server.wait(10)


if __name__ == "__main__":
    with _record.recorded("live_soak" if "--soak" in sys.argv else Path(__file__).stem):
        main()
