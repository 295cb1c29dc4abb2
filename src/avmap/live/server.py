"""``avmap serve``: lips for live audio over a WebSocket, and a page that uses the microphone.

Starlette (routing, the WebSocket and static files) on Uvicorn (the ASGI server, whose
WebSocket protocol is the ``websockets`` package): a standard, small stack that serves the
page and the socket from one port, so the page is same-origin and ``http://localhost`` is a
secure context for ``getUserMedia``.

Routes: ``/`` the live page; ``/player.js`` the drawing code shared with the report's player;
``/live.js``, ``/capture-worklet.js``; ``/status`` (JSON: connections, frames sent and
dropped, tasks, memory); ``/ws`` the stream (message schema in docs/live.md and
:mod:`avmap.live.session`).

Safety: binds to 127.0.0.1 unless told otherwise; a browser connection (one with an
``Origin`` header) must come from the server's own origin or one of ``allowed_origins``;
bad messages, unsupported formats and oversized chunks close the connection with a reason; a
client that reads too slowly has its oldest frames dropped (beyond :data:`QUEUE_FRAMES`
waiting) and counted, and is closed once it has lost :data:`MAX_DROPPED_S` of them; at most ``max_connections`` streams at once. Each
connection owns one synthesiser, freed when it ends; the model set is loaded once. A chunk is
synthesised on the event loop as it arrives (about 0.7 ms per 10 ms of audio on this
project's 2-core test machine): Python runs one synthesis at a time per process, so
``--workers`` processes (one per core) serve more streams. No client input is ever a path.
"""
from __future__ import annotations

import asyncio
import json
import os
import resource
import signal
import socket
import urllib.parse
from importlib import resources

from starlette.applications import Starlette
from starlette.middleware import Middleware
from starlette.middleware.trustedhost import TrustedHostMiddleware
from starlette.responses import HTMLResponse, JSONResponse, Response
from starlette.routing import Route, WebSocketRoute
from starlette.websockets import WebSocket, WebSocketDisconnect, WebSocketState
from uvicorn.protocols.http.h11_impl import H11Protocol

from avmap.app import modelset
from avmap.live.session import decode_chunk, LiveSession, parse_start, ProtocolError

#: Frames (10 ms each) a connection may hold unsent before the oldest are dropped.
QUEUE_FRAMES = 200
#: Seconds of frames a slow reader may lose before it is closed.
MAX_DROPPED_S = 10.0
#: Seconds a connection may wait before its start message, and between two messages after.
START_TIMEOUT_S = 10.0
IDLE_TIMEOUT_S = 30.0
#: Seconds of audio a client may send ahead of real time (counted from its start); beyond
#: them the server reads its audio no faster than real time.
BURST_S = 3.0
#: The Host names the server answers to besides the address it is bound to (a page of
#: another name whose address resolves here, DNS rebinding, is refused).
LOCAL_HOSTS = ("localhost", "127.0.0.1", "::1")
#: Seconds a connection may take to send a request's line and headers (from its opening, or
#: from the end of its previous response); a slower one is closed (a slow-headers attack holds
#: no socket for long).
HEADER_TIMEOUT_S = 10.0
#: Bytes the kernel may hold unsent per connection (it allots twice this): the server's queue,
#: not the kernel's autotuned buffer (up to 4 MB), absorbs a reader that falls behind, so it
#: is seen behind, its frames dropped and counted. A real-time stream sends 30-60 kB/s: this
#: covers a round trip of a second.
SEND_BUFFER_BYTES = 64 * 1024
#: WebSocket close codes used (RFC 6455).
CLOSE = {"normal": 1000, "policy": 1008, "unsupported": 1003, "too_big": 1009,
         "invalid": 1007, "busy": 1013}


class HTTPProtocol(H11Protocol):
    """Uvicorn's h11 protocol with a deadline for a request's head (:data:`HEADER_TIMEOUT_S`)
    and a bounded kernel send buffer (:data:`SEND_BUFFER_BYTES`) on every connection."""

    def connection_made(self, transport) -> None:
        super().connection_made(transport)
        sock = transport.get_extra_info("socket")
        if sock is not None:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SEND_BUFFER_BYTES)
        self._arm_head_deadline()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        self._arm_head_deadline()

    def connection_lost(self, exc) -> None:
        self._head_deadline.cancel()
        super().connection_lost(exc)

    def _arm_head_deadline(self) -> None:
        self._head_deadline = self.loop.call_later(HEADER_TIMEOUT_S, self._head_late, self.cycle)

    def _head_late(self, cycle) -> None:
        """Close the connection if no new request began since the deadline was set (and it
        has not become a WebSocket, whose own protocol then owns the transport)."""
        if (self.cycle is cycle and self.transport.get_protocol() is self
                and not self.transport.is_closing()):
            self.transport.close()


#: Uvicorn's settings: the HTTP protocol above, WebSocket messages up to 2 MiB, a keep-alive
#: ping every 5 s that must be answered within 10 s, and no per-message compression (audio does
#: not compress, and deflating every frame message cost more CPU than the synthesis). A client
#: that stops reading altogether stops answering pings (its library no longer reads the
#: socket) while its kernel still accepts frames (it held 600 kB, 20 s of them, and grows to
#: megabytes): the ping, not the queue, is what frees its slot, within 15 s (close 1011).
UVICORN_OPTIONS = {"http": HTTPProtocol, "ws_max_size": 2 ** 21, "ws_ping_interval": 5,
                   "ws_ping_timeout": 10, "ws_per_message_deflate": False}


def _static(name: str) -> str:
    return resources.files("avmap.live").joinpath("static", name).read_text()


class LiveServer:
    """The shared state of a server: the model set, the limits and the counters."""

    def __init__(self, models, method: str | None = None, allowed_origins=(),
                 max_connections: int = 64, queue_frames: int = QUEUE_FRAMES,
                 max_dropped_s: float = MAX_DROPPED_S, adapt_voice: bool = False,
                 start_timeout_s: float = START_TIMEOUT_S,
                 idle_timeout_s: float = IDLE_TIMEOUT_S, burst_s: float = BURST_S):
        self.ms = modelset.open_model_set(models)
        self.start_timeout_s, self.idle_timeout_s = start_timeout_s, idle_timeout_s
        self.burst_s = burst_s
        self.adapt_voice = adapt_voice
        self.queue_frames, self.max_dropped_s = queue_frames, max_dropped_s
        self.method = method
        self.allowed_origins = {o.rstrip("/") for o in allowed_origins}
        self.max_connections = max_connections
        self.connections = 0
        self.totals = {"connections": 0, "frames_sent": 0, "frames_dropped": 0,
                       "closed_slow": 0, "refused": 0}
        self.rate = int(self.ms.norm["audio_rate"])
        LiveSession(self.ms, method)               # fail now on a model set that cannot stream

    def origin_allowed(self, ws: WebSocket) -> bool:
        """No Origin header (not a browser), the server's own origin (the page it serves:
        ``http://`` + the Host the browser connected to), or one of ``allowed_origins``."""
        origin = ws.headers.get("origin")
        if origin is None:
            return True
        origin = origin.rstrip("/")
        return origin == f"http://{ws.headers.get('host', '')}" or origin in self.allowed_origins

    async def status(self, request) -> JSONResponse:
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return JSONResponse({"pid": os.getpid(), "open": self.connections, **self.totals,
                             "tasks": len(asyncio.all_tasks()), "max_rss_kb": rss,
                             "rss_kb": _current_rss_kb(), "sample_rate": self.rate})

    async def stream(self, ws: WebSocket) -> None:
        refusal = None
        if not self.origin_allowed(ws):
            refusal = (CLOSE["policy"], f"origin {ws.headers.get('origin')} is not allowed "
                                        "(open the page this server serves, or --allow-origin)")
        elif self.connections >= self.max_connections:
            refusal = (CLOSE["busy"], f"the server is full ({self.max_connections} streams): "
                                      "try again later")
        await ws.accept()              # then close: a refusal before it would carry no reason
        if refusal:
            self.totals["refused"] += 1
            await _close(ws, *refusal)
            return
        self.connections += 1
        self.totals["connections"] += 1
        try:
            await self._serve(ws)
        finally:
            self.connections -= 1

    async def _serve(self, ws: WebSocket) -> None:
        queue: asyncio.Queue = asyncio.Queue(self.queue_frames)
        state = {"dropped": 0, "close": None}
        sender = asyncio.create_task(self._send_frames(ws, queue, state))
        loop = asyncio.get_running_loop()
        try:
            first = await _receive(ws, self.start_timeout_s, "no start message within "
                                   f"{self.start_timeout_s:g} s")
            if first.get("type") == "websocket.disconnect":
                return
            if first.get("text") is None:
                raise ProtocolError("the first message must be the start message (JSON text)")
            start = parse_start(first["text"], self.rate)
            session = LiveSession(self.ms, self.method, self.adapt_voice)
            await ws.send_text(json.dumps(session.ready_message(start["format"])))
            began, heard = loop.time(), 0
            while state["close"] is None:
                msg = await _receive(ws, self.idle_timeout_s, "no message for "
                                     f"{self.idle_timeout_s:g} s")
                if msg["type"] == "websocket.disconnect":
                    return
                if msg.get("bytes") is not None:
                    x = decode_chunk(msg["bytes"], start["format"], self.rate)
                    heard += len(x)
                    ahead = heard / self.rate - (loop.time() - began) - self.burst_s
                    if ahead > 0:                    # faster than real time: wait for it
                        await asyncio.sleep(ahead)
                    frames = session.push(x)
                    self._enqueue(queue, frames, state)
                    continue
                stop = _control(msg.get("text"))
                if stop:
                    self._enqueue(queue, session.flush(), state)
                    await queue.put(None)                   # the sender ends the stream
                    await sender
                    return
            await ws.close(*state["close"])
        except ProtocolError as exc:
            await _close(ws, exc.code, str(exc))
        except WebSocketDisconnect:
            pass
        finally:
            sender.cancel()
            await asyncio.gather(sender, return_exceptions=True)

    def _enqueue(self, queue: asyncio.Queue, frames: list, state: dict) -> None:
        """Queue the frames; when the client is behind, drop the oldest and count them."""
        for frame in frames:
            if queue.full():
                queue.get_nowait()
                state["dropped"] += 1
                self.totals["frames_dropped"] += 1
            queue.put_nowait(frame)
        if state["dropped"] > self.max_dropped_s * 100 and state["close"] is None:
            self.totals["closed_slow"] += 1
            state["close"] = (CLOSE["busy"], f"the client reads too slowly: "
                                             f"{state['dropped']} frames dropped")

    async def _send_frames(self, ws: WebSocket, queue: asyncio.Queue, state: dict) -> None:
        """Send the queued frames in batches, then the end message once None arrives."""
        sent = 0
        while True:
            batch = [await queue.get()]
            while not queue.empty() and len(batch) < self.queue_frames:
                batch.append(queue.get_nowait())
            done = batch[-1] is None
            frames = [f for f in batch if f is not None]
            if frames:
                await ws.send_text(json.dumps({"type": "frames", "frames": frames,
                                               "dropped": state["dropped"]}))
                sent += len(frames)
                self.totals["frames_sent"] += len(frames)
            if done:
                await ws.send_text(json.dumps({"type": "end", "frames": sent,
                                               "dropped": state["dropped"]}))
                await ws.close(CLOSE["normal"], "end of stream")
                return


def _control(text) -> bool:
    """Whether a text message is {"type": "stop"}; anything else is refused."""
    try:
        msg = json.loads(text)
    except (TypeError, ValueError, RecursionError):
        raise ProtocolError("a text message must be JSON ({\"type\": \"stop\"}); audio goes "
                            "in binary messages", 1007) from None
    if not isinstance(msg, dict) or msg.get("type") != "stop":
        raise ProtocolError(f"unknown message {str(text)[:80]!r}: after start, send binary "
                            "audio chunks and {\"type\": \"stop\"}")
    return True


async def _receive(ws: WebSocket, timeout_s: float, reason: str) -> dict:
    """The next message, or a policy close with ``reason`` after ``timeout_s`` without one."""
    try:
        return await asyncio.wait_for(ws.receive(), timeout_s)
    except asyncio.TimeoutError:
        raise ProtocolError(reason, CLOSE["policy"]) from None


async def _close(ws: WebSocket, code: int, reason: str) -> None:
    """Close with a reason of at most 123 bytes (the protocol's limit)."""
    if ws.application_state != WebSocketState.DISCONNECTED:
        try:
            await ws.close(code, reason.encode()[:123].decode(errors="ignore"))
        except RuntimeError:
            pass


def _current_rss_kb() -> int:
    """This process's resident memory (kB), from /proc."""
    try:
        with open("/proc/self/status") as h:
            for line in h:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def allowed_hosts(host: str = "127.0.0.1", allowed_origins=()) -> list[str]:
    """The Host names the server answers to: :data:`LOCAL_HOSTS`, the address it is bound to
    (bound to every interface: this machine's names too) and the hosts of ``allowed_origins``
    (a proxy's public name)."""
    names = set(LOCAL_HOSTS) | {host.strip("[]")}
    if host in ("0.0.0.0", "::", ""):
        names |= {socket.gethostname(), socket.getfqdn()}
        try:
            names |= {a[4][0] for a in socket.getaddrinfo(socket.gethostname(), None)}
        except OSError:
            pass
    names |= {urllib.parse.urlsplit(o).hostname or "" for o in allowed_origins}
    return sorted(n.lower() for n in names if n and n not in ("0.0.0.0", "::"))


def app(server: LiveServer, host: str = "127.0.0.1") -> Starlette:
    """The ASGI application of ``server`` bound to ``host``: requests and WebSockets whose
    Host header names another host are refused (400; :func:`allowed_hosts`)."""
    page = _static("live.html")
    scripts = {"/live.js": _static("live.js"), "/capture-worklet.js": _static(
        "capture-worklet.js"), "/player.js": resources.files("avmap.output").joinpath(
        "player.js").read_text()}

    async def index(request):
        return HTMLResponse(page)

    def script(text):
        async def endpoint(request):
            return Response(text, media_type="text/javascript")
        return endpoint

    routes = [Route("/", index), Route("/status", server.status),
              WebSocketRoute("/ws", server.stream)]
    routes += [Route(path, script(text)) for path, text in scripts.items()]
    hosts = allowed_hosts(host, server.allowed_origins)
    return Starlette(routes=routes, middleware=[Middleware(TrustedHostMiddleware,
                                                           allowed_hosts=hosts)])


def _listening_socket(host: str, port: int, reuse_port: bool) -> socket.socket:
    """A listening TCP socket; with ``reuse_port`` several processes bind the same port and
    the kernel spreads new connections over them (SO_REUSEPORT)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    if reuse_port:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
    sock.bind((host, port))
    sock.listen(512)
    return sock


def port_free(host: str, port: int) -> None:
    """OSError in one line when ``host``:``port`` cannot be listened on (in use, or not an
    address of this machine), before any worker starts."""
    try:
        _listening_socket(host, port, reuse_port=False).close()
    except OSError as exc:
        raise OSError(f"cannot listen on {host}:{port}: {exc.strerror or exc} (another "
                      "server there? choose --port)") from None


def _worker(settings: dict, reuse_port: bool, ready=None) -> None:
    """One server process: its own model set, its own socket on the shared port; sets the
    event ``ready`` once it listens."""
    import uvicorn
    from threadpoolctl import threadpool_limits

    # one synthesis at a time per worker: idle BLAS threads would spin between the chunks
    # (with the live encoder a whole core per worker, measured by benchmarks/live.py)
    threadpool_limits(1)
    server = LiveServer(settings["models"], settings["method"], settings["allowed_origins"],
                        settings["max_connections"], adapt_voice=settings["adapt_voice"])
    sock = _listening_socket(settings["host"], settings["port"], reuse_port)
    if ready is not None:
        ready.set()
    config = uvicorn.Config(app(server, settings["host"]), log_level="warning",
                            **UVICORN_OPTIONS)
    uvicorn.Server(config).run(sockets=[sock])


def serve(models, host: str = "127.0.0.1", port: int = 8765, method: str | None = None,
          allowed_origins=(), max_connections: int = 64, workers: int = 1,
          adapt_voice: bool = False) -> None:
    """Run the server until interrupted. ``workers`` processes each load the model set and
    bind the port with SO_REUSEPORT, the kernel spreading connections over them (Python runs
    one synthesis at a time per process); each takes up to ``max_connections`` streams, with
    ``adapt_voice`` each adapting to its voice as it listens."""
    import multiprocessing

    server = LiveServer(models, method, allowed_origins, max_connections,
                        adapt_voice=adapt_voice)                             # checks it all
    port_free(host, port)
    line = (f"avmap serve: http://{host}:{port}/ (the live page), ws://{host}:{port}/ws; "
            f"{server.rate} Hz audio, method {server.method or server.ms.stream_method}, "
            f"{workers} worker process{'es' if workers > 1 else ''}")
    settings = {"models": str(models), "method": method, "allowed_origins": list(allowed_origins),
                "max_connections": max_connections, "host": host, "port": port,
                "adapt_voice": adapt_voice}
    del server
    if workers == 1:
        print(line, flush=True)
        _worker(settings, reuse_port=False)
        return
    ctx = multiprocessing.get_context("spawn")
    ready = [ctx.Event() for _ in range(workers)]
    procs = [ctx.Process(target=_worker, args=(settings, True, r), daemon=True) for r in ready]
    for proc in procs:
        proc.start()
    for r, proc in zip(ready, procs):                # every worker listens before we say so
        while not r.wait(0.5):
            if not proc.is_alive():
                raise RuntimeError(f"a server worker stopped (exit code {proc.exitcode})")
    print(line, flush=True)

    def stop(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)          # a terminated server ends its workers too
    try:
        for proc in procs:
            proc.join()
    except KeyboardInterrupt:
        pass
    finally:
        for proc in procs:
            proc.terminate()
        for proc in procs:
            proc.join(5)
