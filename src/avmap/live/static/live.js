// avmap live page: microphone -> AudioWorklet -> WebSocket (/ws) -> lip frames -> canvas.
// The AudioContext runs at the models' sample rate (the browser resamples the microphone);
// samples go out in 10 ms chunks of little-endian float32. Each frame's latency is the time
// from the arrival on this page of the last sample it needs (its time stamp + the algorithmic
// delay) to its drawing. window.avmapLive exposes the state, for tests; with ?record=1 in the
// address it also keeps every sample sent (avmapLive.sent) and every frame received, which a
// test compares. Otherwise the page keeps the last ?keep=N frames (default 3000, 30 s), so
// a page left open for hours holds bounded memory; avmapLive.received counts them all.
(function () {
  "use strict";
  const live = (window.avmapLive = { state: "not connected", frames: [], latencies: [],
                                     drawn: 0, points: null, ready: null, error: "" });
  const query = new URLSearchParams(location.search);
  const record = query.get("record") === "1";
  const keep = Math.max(1, parseInt(query.get("keep") || "3000", 10) || 3000);
  live.received = 0;
  if (record) live.sent = [];
  const $ = (id) => document.getElementById(id);
  let ws = null, ctx = null, media = null, latest = null, drawnIndex = -1;
  let pending = [], pendingLen = 0;
  const arrivals = [];                  // [last sample index + 1, performance.now()] per quantum

  function setState(s) { live.state = s; $("state").textContent = s; }

  function captureTime(sample) {
    for (let i = arrivals.length - 1; i >= 0; i--) {
      if (arrivals[i][0] <= sample) return i + 1 < arrivals.length ? arrivals[i + 1][1] : null;
    }
    return arrivals.length ? arrivals[0][1] : null;
  }

  function percentile(xs, q) {
    if (!xs.length) return NaN;
    const s = xs.slice().sort((a, b) => a - b);
    return s[Math.min(s.length - 1, Math.floor(q * s.length))];
  }

  function draw() {
    if (latest && latest.index !== drawnIndex && live.ready) {
      const r = live.ready, data = Object.assign({ tracks: { live: [latest.faps] } },
                                                 r.geometry);
      live.points = window.avmapDraw.controlPoints(data, "live", 0);
      window.avmapDraw.drawLips($("lips"), data, [["live", live.points, "#c00"]]);
      drawnIndex = latest.index;
      live.drawn += 1;
      const now = performance.now();                 // drawn (the canvas call returned)
      const needed = Math.round((latest.t + r.delay_ms / 1000) * r.sample_rate);
      const at = captureTime(needed);
      if (at !== null) {
        live.latencies.push(now - at);
        if (live.latencies.length > 3000) live.latencies.shift();
        const recent = live.latencies.slice(-300);
        $("latency").textContent = "+ latency p50 " + percentile(recent, 0.5).toFixed(0) +
          " ms, p95 " + percentile(recent, 0.95).toFixed(0) + " ms";
      }
      $("shape").textContent = "shape: " + latest.shape;
      $("frames").textContent = "frames: " + live.received;
    }
    if (live.state === "streaming" || live.state === "connected") requestAnimationFrame(draw);
  }

  function flushChunk(force) {
    const hop = Math.round(live.ready.sample_rate / 100);
    while (pendingLen >= hop || (force && pendingLen > 0)) {
      const n = Math.min(hop, pendingLen), out = new Float32Array(n);
      let k = 0;
      while (k < n) {
        const head = pending[0], take = Math.min(head.length, n - k);
        out.set(head.subarray(0, take), k);
        k += take;
        if (take === head.length) pending.shift(); else pending[0] = head.subarray(take);
      }
      pendingLen -= n;
      if (record) out.forEach((v) => live.sent.push(v));
      ws.send(out.buffer);
    }
  }

  async function start() {
    $("start").disabled = true;
    try {
      const status = await (await fetch("/status")).json();
      ctx = new AudioContext({ sampleRate: status.sample_rate });
      await ctx.audioWorklet.addModule("/capture-worklet.js");
      media = await navigator.mediaDevices.getUserMedia({ audio: {
        channelCount: 1, echoCancellation: false, noiseSuppression: false,
        autoGainControl: false } });
      const source = ctx.createMediaStreamSource(media);
      const node = new AudioWorkletNode(ctx, "avmap-capture");
      const mute = ctx.createGain();
      mute.gain.value = 0;
      source.connect(node).connect(mute).connect(ctx.destination);
      ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
      ws.binaryType = "arraybuffer";
      setState("connecting");
      let total = 0;
      node.port.onmessage = (e) => {          // audio before the server is ready waits
        if (ws.readyState > WebSocket.OPEN) return;
        total += e.data.length;
        arrivals.push([total, performance.now()]);
        if (arrivals.length > 20000) arrivals.splice(0, 5000);
        pending.push(e.data);
        pendingLen += e.data.length;
        if (live.ready) flushChunk(false);
      };
      ws.onopen = () => {
        setState("connected");
        ws.send(JSON.stringify({ type: "start", sample_rate: ctx.sampleRate, format: "f32le",
                                 channels: 1 }));
      };
      ws.onmessage = (e) => {
        const msg = JSON.parse(e.data);
        if (msg.type === "ready") {
          live.ready = msg;
          flushChunk(false);
          $("delay").textContent = "algorithmic delay " + msg.delay_ms.toFixed(1) + " ms";
          setState("streaming");
          $("stop").disabled = false;
          requestAnimationFrame(draw);
        } else if (msg.type === "frames") {
          msg.frames.forEach((f) => live.frames.push(f));
          live.received += msg.frames.length;
          if (!record && live.frames.length > keep) live.frames.splice(0, live.frames.length - keep);
          latest = msg.frames[msg.frames.length - 1];
        } else if (msg.type === "end") {
          setState("ended (" + msg.frames + " frames, " + msg.dropped + " dropped)");
        }
      };
      ws.onclose = (e) => {
        if (!live.state.startsWith("ended")) setState("closed: " + (e.reason || e.code));
        live.error = e.reason;
        $("start").disabled = false;
        $("stop").disabled = true;
      };
    } catch (err) {
      live.error = String(err);
      setState("error: " + err);
      $("start").disabled = false;
    }
  }

  function stop() {
    if (ws && ws.readyState === WebSocket.OPEN) {
      flushChunk(true);
      ws.send(JSON.stringify({ type: "stop" }));
    }
    if (media) media.getTracks().forEach((t) => t.stop());
    $("stop").disabled = true;
  }

  $("start").addEventListener("click", start);
  $("stop").addEventListener("click", stop);
  window.avmapDraw.drawLips($("lips"), { base: [[0, 0]] }, []);   // the empty canvas
})();
