"""avmap serve: the WebSocket schema, every bad input refused with a reason, slow readers,
many connections at once and disconnects, on a small model set; the server keeps serving."""
import asyncio
import gc
import json
import socket
import threading
import time

import numpy as np
import pytest
import uvicorn
import websockets

from avmap.app import modelset
from avmap.frontend import features
from avmap.live import server as live_server, session as live_session
from avmap.output import arkit, browser
from avmap.synthesis import stream, synthesize
from conftest import toy_model_set

FAPS = [f"fap{n}" for n in range(51, 61)]


@pytest.fixture(scope="module")
def models(small_corpus, tmp_path_factory):
    """A model set of three toy subsets on one demo take's audio, with an ARKit calibration."""
    out = tmp_path_factory.mktemp("live_models")
    x, rate = toy_model_set(small_corpus / "wav" / "s001_r1.wav", out)
    arkit.save(out, {"speakers": {}, "pooled": {"rest": dict.fromkeys(FAPS, 0.0),
                                                "range": {"V": 300.0, "W": 200.0, "C": 100.0}}})
    modelset.write_checksums(out)
    return out, x, rate


class _Running:
    """The server in a thread of this process, on a free port."""

    def __init__(self, directory, options=None, **kw):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self.live = live_server.LiveServer(directory, **kw)
        self.loop = None
        cfg = uvicorn.Config(live_server.app(self.live), host="127.0.0.1", port=self.port,
                             log_level="warning",
                             **{**live_server.UVICORN_OPTIONS, **(options or {})})
        self.uv = uvicorn.Server(cfg)
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()
        for _ in range(200):
            if self.uv.started:
                break
            time.sleep(0.02)
        self.url = f"ws://127.0.0.1:{self.port}/ws"

    def _run(self):
        self.loop = asyncio.new_event_loop()
        self.loop.run_until_complete(self.uv.serve())

    def tasks(self) -> int:
        return len(asyncio.all_tasks(self.loop))

    def stop(self):
        self.uv.should_exit = True
        self.thread.join(10)


@pytest.fixture(scope="module")
def running(models):
    srv = _Running(models[0], max_connections=60)
    yield srv
    srv.stop()


def _open_after_closing(srv, seconds: float = 5.0) -> int:
    """The server's open connections once they are 0 or ``seconds`` have passed (a handler
    ends just after the close it sent)."""
    deadline = time.perf_counter() + seconds
    while srv.live.connections and time.perf_counter() < deadline:
        time.sleep(0.02)
    return srv.live.connections


def _start(rate, fmt="f32le", **extra):
    return json.dumps({"type": "start", "sample_rate": rate, "format": fmt, **extra})


async def _stream(url, x, rate, chunks, fmt="f32le", **connect):
    """Stream x in the given chunk sizes, then stop; (ready, frames, end message)."""
    async with websockets.connect(url, max_size=2 ** 22, **connect) as ws:
        await ws.send(_start(rate, fmt))
        ready = json.loads(await ws.recv())
        i = 0
        for n in chunks:
            part = x[i:i + n]
            data = (part * 32767).astype("<i2") if fmt == "s16le" else part.astype("<f4")
            await ws.send(data.tobytes())
            i += n
        await ws.send(json.dumps({"type": "stop"}))
        frames, end = [], None
        async for message in ws:
            msg = json.loads(message)
            if msg["type"] == "frames":
                frames += msg["frames"]
            else:
                end = msg
        assert ws.close_code == 1000
    return ready, frames, end


def test_frames_follow_the_schema_and_equal_the_streaming_synthesiser(models, running):
    directory, x, rate = models
    x = x[:rate * 2]
    sizes = np.random.default_rng(3).integers(1, 5000, size=200).tolist()
    ready, frames, end = asyncio.run(_stream(running.url, x, rate, sizes))
    assert ready["type"] == "ready" and ready["sample_rate"] == rate and ready["faps"] == FAPS
    assert ready["method"] == "fhmmi-causal" and ready["delay_ms"] == pytest.approx(112.5)
    assert ready["arkit"] == list(arkit.SHAPES) and len(ready["geometry"]["base"]) == 8
    ms = modelset.open_model_set(directory)
    synth = stream.StreamingSynthesizer(ms.bank, ms.norm, rate, synthesize.SynthesisConfig(),
                                        "fhmmi-causal")
    want = synth.push(x.astype(np.float32).astype(float)) + synth.flush()
    assert [f["index"] for f in frames] == [t for t, _ in want] and end == {
        "type": "end", "frames": len(want), "dropped": 0}
    np.testing.assert_allclose([f["faps"] for f in frames], [v for _, v in want], atol=0.006)
    assert frames[3]["t"] == pytest.approx(features.frame_times(4)[-1])
    assert all(len(f["arkit"]) == len(arkit.SHAPES) and f["shape"] in "ABCDEFGHX"
               for f in frames)
    received = np.array([f["faps"] for f in frames])
    np.testing.assert_allclose([f["arkit"] for f in frames], arkit.weight_table(
        dict(zip(FAPS, received.T)), ms.arkit), atol=1e-3)      # the offline mapping's
    # 16-bit PCM: the same frames within its quantisation
    _, pcm, _ = asyncio.run(_stream(running.url, x, rate, [441] * (len(x) // 441 + 1), "s16le"))
    assert len(pcm) == len(frames)
    assert np.abs(np.array([f["faps"] for f in pcm]) - [f["faps"] for f in frames]).max() < 5


async def _refused(url, messages, **connect):
    """Send ``messages`` (str or bytes) and return the close code and reason."""
    try:
        async with websockets.connect(url, **connect) as ws:
            try:
                for m in messages:
                    await ws.send(m)
                    if isinstance(m, str) and m.startswith('{"type": "start"'):
                        await asyncio.wait_for(ws.recv(), 5)
                while True:
                    await asyncio.wait_for(ws.recv(), 5)
            except websockets.ConnectionClosed:
                pass
            return ws.close_code, ws.close_reason
    except websockets.InvalidStatus as exc:            # refused before the handshake ends
        return exc.response.status_code, ""


@pytest.mark.parametrize("name, messages, code, reason", [
    ("not json", ["hello"], 1007, "must be JSON"),
    ("audio first", [b"\x00\x00\x00\x00"], 1008, "first message must be the start"),
    ("other type", ['{"type": "go"}'], 1008, "must be {\"type\": \"start\""),
    ("format", ["F:u8"], 1003, "format 'u8' is not supported"),
    ("rate", ["R:48000"], 1003, "sample rate 48000 Hz is not supported"),
    ("stereo", ["C:2"], 1003, "2 channels: send mono"),
    ("oversized", ["S", b"\x00" * (4 * 44100 * 2)], 1009, "exceeds"),
    ("partial sample", ["S", b"\x00" * 7], 1007, "not a whole number"),
    ("NaN", ["S", np.array([0.0, np.nan], "<f4").tobytes()], 1007, "NaN"),
    ("unknown text", ["S", '{"type": "pause"}'], 1008, "unknown message"),
    ("deep nesting", ["[" * 100000], 1007, "must be JSON"),
    ("nested stop", ["S", "[" * 100000], 1007, "must be JSON"),
    ("format list", ['{"type": "start", "sample_rate": 16000, "format": ["f32le"]}'], 1003,
     "format ['f32le'] is not supported"),
    ("channels text", ["C:x"], 1003, "'x' channels: send mono"),
])
def test_every_bad_input_is_closed_with_a_reason(models, running, name, messages, code,
                                                 reason):
    rate = models[2]
    start = {"S": _start(rate), "F:u8": _start(rate, "u8"), "R:48000": _start(48000),
             "C:2": _start(rate, channels=2), "C:x": _start(rate, channels="x")}
    got = asyncio.run(_refused(running.url, [start.get(m, m) if isinstance(m, str) else m
                                             for m in messages]))
    assert got[0] == code and reason in got[1], got
    # ... and the server goes on serving others
    _, frames, _ = asyncio.run(_stream(running.url, models[1][:rate // 2], rate, [rate // 2]))
    assert frames


def test_browser_origins_are_checked(models, running):
    rate = models[2]
    code, reason = asyncio.run(_refused(running.url, [_start(rate)],
                                        origin="http://evil.example"))
    assert code == 1008 and "origin http://evil.example is not allowed" in reason
    own = f"http://127.0.0.1:{running.port}"
    _, frames, _ = asyncio.run(_stream(running.url, models[1][:rate // 2], rate, [rate // 2],
                                       origin=own))
    assert frames


def test_a_foreign_host_is_refused_and_the_own_page_is_served(models, running):
    """DNS rebinding: a page of evil.example whose name resolves to 127.0.0.1 sends
    Host: evil.example and its own origin; the server answers only its own names."""
    import http.client

    rate = models[2]
    code, _ = asyncio.run(_refused(running.url, [_start(rate)],
                                   additional_headers={"Host": f"evil.example:{running.port}"},
                                   origin=f"http://evil.example:{running.port}"))
    assert code == 400
    for host in (f"evil.example:{running.port}", f"localhost:{running.port}"):
        conn = http.client.HTTPConnection("127.0.0.1", running.port, timeout=5)
        conn.request("GET", "/status", headers={"Host": host})
        status = conn.getresponse().status
        conn.close()
        assert status == (400 if host.startswith("evil") else 200)


@pytest.mark.parametrize("workers", [1, 2])
def test_serving_on_a_busy_port_is_one_line(models, running, capsys, workers):
    from avmap.app import cli

    code = cli.main(["serve", "--models", str(models[0]), "--port", str(running.port),
                     "--workers", str(workers)])
    err = capsys.readouterr().err
    assert code == 2 and f"cannot listen on 127.0.0.1:{running.port}" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_a_client_that_never_starts_or_goes_silent_is_closed(models):
    rate = models[2]
    srv = _Running(models[0], start_timeout_s=0.5, idle_timeout_s=1.0)
    try:
        code, reason = asyncio.run(_refused(srv.url, []))
        assert code == 1008 and "no start message within 0.5 s" in reason
        code, reason = asyncio.run(_refused(srv.url, [_start(rate)]))
        assert code == 1008 and "no message for 1 s" in reason
        assert _open_after_closing(srv) == 0
    finally:
        srv.stop()


def test_a_client_faster_than_real_time_is_held_to_it(models):
    """A client may run ahead of real time by a burst; beyond it the server reads its audio
    no faster than real time (other streams get the event loop in between)."""
    _, x, rate = models
    srv = _Running(models[0], burst_s=0.5)
    try:
        audio = np.resize(x, int(rate * 2.5))
        t0 = time.perf_counter()
        _, frames, end = asyncio.run(_stream(srv.url, audio, rate, [rate // 10] * 25))
        took = time.perf_counter() - t0
        assert end["frames"] == len(frames) > 240
        assert took > 2.5 - 0.5 - 0.2, took
    finally:
        srv.stop()


def test_a_slow_reader_loses_counted_frames_and_is_closed(models):
    """A client that stops reading: the server's queue holds 20 frames, older ones are dropped
    and counted, and after 2 s of them the connection closes with a reason (the client's
    small receive buffer keeps the kernel from absorbing the flood)."""
    directory, x, rate = models
    srv = _Running(directory, queue_frames=20, max_dropped_s=2.0)

    async def flood():
        sock = socket.socket()
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        sock.connect(("127.0.0.1", srv.port))
        async with websockets.connect(srv.url, sock=sock, max_queue=1,
                                      max_size=2 ** 22) as ws:
            await ws.send(_start(rate))
            await ws.recv()
            audio = np.resize(x, rate * 30).astype("<f4")
            try:
                for i in range(0, len(audio), rate // 4):
                    await ws.send(audio[i:i + rate // 4].tobytes())
                await asyncio.sleep(2)               # still not reading
                while True:
                    await asyncio.wait_for(ws.recv(), 10)
            except websockets.ConnectionClosed:
                pass
            return ws.close_code, ws.close_reason

    try:
        code, reason = asyncio.run(flood())
        assert code == 1013 and "reads too slowly" in reason
        assert srv.live.totals["frames_dropped"] > 200 and srv.live.totals["closed_slow"] == 1
        assert _open_after_closing(srv) == 0
    finally:
        srv.stop()


def test_a_flood_to_a_reader_that_stalls_is_dropped_and_closed(models):
    """A client with a client library's defaults that stops reading while the server has
    frames in hand: the kernel must not absorb them (unbounded, its send buffer held them
    all), so the server's queue sees it behind, drops and counts, and closes it with 1013;
    read again, the client gets the reason."""
    directory, x, rate = models
    srv = _Running(directory, queue_frames=20, max_dropped_s=2.0, burst_s=60.0)

    async def stall():
        async with websockets.connect(srv.url, max_size=2 ** 22) as ws:
            await ws.send(_start(rate))
            await ws.recv()
            audio = np.resize(x, rate * 24).astype("<f4")
            t0 = time.perf_counter()
            for i in range(0, len(audio), rate // 10):
                await ws.send(audio[i:i + rate // 10].tobytes())
            for _ in range(60):                      # not reading: until the server closes
                if srv.live.totals["closed_slow"]:
                    break
                await asyncio.sleep(0.1)
            took = time.perf_counter() - t0
            try:
                while True:
                    await asyncio.wait_for(ws.recv(), 10)
            except websockets.ConnectionClosed:
                pass
            return ws.close_code, ws.close_reason, took

    try:
        code, reason, took = asyncio.run(stall())
        assert srv.live.totals["closed_slow"] == 1 and took < 6, took
        assert code == 1013 and "reads too slowly" in reason, (code, reason)
        assert srv.live.totals["frames_dropped"] > 200
        assert _open_after_closing(srv) == 0
    finally:
        srv.stop()


def test_a_client_that_stops_reading_frees_its_slot_at_the_keepalive(models):
    """A real-time client that never reads (its kernel keeps accepting frames, so no queue
    fills): it stops answering pings and the server closes it within the ping interval plus
    its timeout; the defaults keep that under 16 s."""
    opts = live_server.UVICORN_OPTIONS
    assert opts["ws_ping_interval"] + opts["ws_ping_timeout"] <= 15
    directory, x, rate = models
    srv = _Running(directory, options={"ws_ping_interval": 0.5, "ws_ping_timeout": 1.0})

    async def never_read():
        async with websockets.connect(srv.url, max_size=2 ** 22, ping_interval=None,
                                      close_timeout=0.5) as ws:
            await ws.send(_start(rate))
            await ws.recv()
            t0 = time.perf_counter()
            audio = np.resize(x, rate * 10).astype("<f4")
            try:
                for i in range(0, len(audio), rate // 100):
                    await ws.send(audio[i:i + rate // 100].tobytes())
                    await asyncio.sleep(0.01)
                    if srv.live.connections == 0:
                        break
            except websockets.ConnectionClosed:
                pass
            return time.perf_counter() - t0

    try:
        took = asyncio.run(never_read())
        assert took < 3.0 and srv.live.connections == 0, took
    finally:
        srv.stop()


def test_a_connection_that_never_finishes_its_request_is_closed(models, monkeypatch):
    """Slow headers: raw TCP connections that send part of a request line are closed after
    the header timeout, and a real client is served while they are open."""
    monkeypatch.setattr(live_server, "HEADER_TIMEOUT_S", 0.5)
    directory, x, rate = models
    srv = _Running(directory)
    socks = []
    try:
        for _ in range(50):
            s = socket.create_connection(("127.0.0.1", srv.port))
            s.sendall(b"GET / HT")
            socks.append(s)
        _, frames, _ = asyncio.run(_stream(srv.url, x[:rate // 2], rate, [rate // 2]))
        assert frames
        time.sleep(1.0)
        for s in socks:
            s.settimeout(2)
            try:
                assert s.recv(1024) == b""                       # closed by the server
            except ConnectionResetError:
                pass
    finally:
        for s in socks:
            s.close()
        srv.stop()


def test_fifty_connections_at_once_then_disconnects_free_everything(models, running):
    _, x, rate = models
    baseline = running.tasks()

    async def many():
        return await asyncio.gather(*(_stream(running.url, x[:rate], rate, [rate // 10] * 10)
                                      for _ in range(50)))

    results = asyncio.run(many())
    assert all(end["frames"] == len(frames) > 90 for _, frames, end in results)

    async def drop_mid_stream():
        ws = await websockets.connect(running.url)
        await ws.send(_start(rate))
        await ws.recv()
        await ws.send(x[:rate].astype("<f4").tobytes())
        ws.transport.abort()                         # gone without a close handshake

    for _ in range(5):
        asyncio.run(drop_mid_stream())
    for _ in range(100):
        if running.live.connections == 0 and running.tasks() <= baseline:
            break
        time.sleep(0.05)
    assert running.live.connections == 0 and running.tasks() <= baseline
    gc.collect()
    assert not [o for o in gc.get_objects() if isinstance(o, live_session.LiveSession)]


def test_a_full_server_says_so(models):
    srv = _Running(models[0], max_connections=2)
    try:
        rate = models[2]

        async def three():
            a = await websockets.connect(srv.url)
            b = await websockets.connect(srv.url)
            code = await _refused(srv.url, [_start(rate)])
            await a.close()
            await b.close()
            return code

        code, reason = asyncio.run(three())
        assert code == 1013 and "the server is full (2 streams)" in reason
    finally:
        srv.stop()


def test_the_start_message_and_chunks_are_checked_without_a_server():
    assert live_session.parse_start(_start(16000, "s16le"), 16000) == {"sample_rate": 16000,
                                                                       "format": "s16le"}
    with pytest.raises(live_session.ProtocolError, match="sample rate True"):
        live_session.parse_start(json.dumps({"type": "start", "sample_rate": True,
                                             "format": "f32le"}), 16000)
    x = live_session.decode_chunk(np.array([0, 16384, -32768], "<i2").tobytes(), "s16le", 16000)
    np.testing.assert_array_equal(x, [0.0, 0.5, -1.0])


@pytest.mark.skipif(bool(browser.missing()),
                    reason=f"no headless browser here: {browser.missing()}")
def test_the_live_page_streams_a_microphone_and_draws_moving_lips(models, running, small_corpus,
                                                                  tmp_path):
    """Headless Chromium with a fake microphone playing a demo WAV: the page connects, frames
    arrive, the drawn lips move, and the FAPs received follow avmap stream's of the same WAV
    (the browser resamples the fake device's audio, and the capture starts at a moment of its
    own: compared after the best alignment)."""
    directory, _, rate = models
    wav = small_corpus / "wav" / "s001_r1.wav"
    driver = browser.chrome(height=900, extra_args=browser.fake_microphone(wav))
    try:
        driver.get(f"http://127.0.0.1:{running.port}/?record=1")
        driver.find_element("id", "start").click()
        live, points = {}, []
        for _ in range(300):
            live = driver.execute_script("return window.avmapLive;")
            if len(live["frames"]) > 60:
                points.append(np.array(live["points"]))       # the lips drawn, in mid-speech
            if len(points) >= 8:
                break
            time.sleep(0.1)
        assert live["state"] == "streaming" and live["ready"]["sample_rate"] == rate, live["error"]
        assert max(np.abs(p - points[0]).max() for p in points) > 0.05      # the lips move
        for _ in range(300):
            live = driver.execute_script("return window.avmapLive;")
            if len(live["frames"]) > 250 and live["drawn"] > 20:
                break
            time.sleep(0.1)
        lat = np.array(live["latencies"])
        assert len(lat) > 10 and np.isfinite(lat).all() and (lat > 0).all()
        driver.save_screenshot(str(tmp_path / "live.png"))
        sent = np.array(driver.execute_script("return window.avmapLive.sent;"))
        live = driver.execute_script("return window.avmapLive;")
    finally:
        driver.quit()
    # the frames received are avmap stream's of the samples the page sent ...
    ms = modelset.open_model_set(directory)
    synth = stream.StreamingSynthesizer(ms.bank, ms.norm, rate, synthesize.SynthesisConfig(),
                                        ms.stream_method)
    want = np.array([v for _, v in synth.push(sent.astype(np.float32).astype(float))])
    got = np.array([f["faps"] for f in live["frames"]])
    n = min(len(got), len(want))
    assert n > 250
    np.testing.assert_allclose(got[:n], want[:n], atol=0.006)       # the messages' 2 decimals
    # ... and those follow the WAV's (the browser's capture starts at a moment of its own and
    # may resample): FAP 52 against the WAV's, at the best alignment
    x, _ = features.read_wav(wav)
    synth = stream.StreamingSynthesizer(ms.bank, ms.norm, rate, synthesize.SynthesisConfig(),
                                        ms.stream_method)
    offline = np.array([v for _, v in synth.push(x) + synth.flush()])
    assert max(_aligned(got[:, 1], offline[:, 1], lag)[0] for lag in range(-20, 21)) > 0.9


@pytest.mark.skipif(bool(browser.missing()),
                    reason=f"no headless browser here: {browser.missing()}")
def test_the_live_page_keeps_a_bounded_number_of_frames(running, small_corpus):
    """Without ?record=1 the page keeps the last ?keep=N frames and counts the rest."""
    wav = small_corpus / "wav" / "s001_r1.wav"
    driver = browser.chrome(height=900, extra_args=browser.fake_microphone(wav))
    try:
        driver.get(f"http://127.0.0.1:{running.port}/?keep=40")
        driver.find_element("id", "start").click()
        live = {}
        for _ in range(300):
            live = driver.execute_script("return window.avmapLive;")
            if live["received"] > 120:
                break
            time.sleep(0.1)
    finally:
        driver.quit()
    assert live["received"] > 120 and len(live["frames"]) == 40, live["error"]
    assert live["frames"][-1]["index"] == live["received"] - 1


def _overlap(a: np.ndarray, b: np.ndarray, lag: int):
    """a[lag:] and b beside each other (a lagging b by ``lag`` frames), cut to one length."""
    a, b = a[max(0, lag):], b[max(0, -lag):]
    n = min(len(a), len(b))
    return a[:n], b[:n]


def _aligned(a, b, lag):
    """(correlation, largest difference) of a and b at ``lag``."""
    a, b = _overlap(a, b, lag)
    if a.std() == 0 or b.std() == 0:
        return (-1.0, np.inf)
    return (float(np.corrcoef(a, b)[0, 1]), float(np.abs(a - b).max()))
