// avmap report player: filled lips drawn from FAP streams, in sync with the audio.
// Plain JavaScript, no library, works from file://. Each <div class="avmap-player"> holds its
// data as JSON: {fps, t0, base (8 x 2 mm), map (8 x 2 x F), inner_base (8 x 2), pairs, faps
// [names], tracks {name: [[F values] or null per frame]}, colours {name: css}} (the geometry:
// avmap.output.render.drawing_geometry). The outer contour's control points of frame k are
// base + map . faps[k]; the inner contour follows them (innerPoints); each curve is a closed
// Catmull-Rom spline through its points. window.avmapPlayers[i] exposes each player's current frame, time,
// method and control points, for tests. window.avmapDraw exposes the drawing itself, which the
// live page of avmap serve uses.
(function () {
  "use strict";
  const X0 = -40, X1 = 40, Y0 = -58, Y1 = -12;        // mm shown, as avmap.render

  function controlPoints(data, track, k) {
    const row = (data.tracks[track] || [])[k];
    if (!row || row.some((v) => v === null)) return null;
    return data.base.map((b, p) => [0, 1].map((d) =>
      b[d] + data.map[p][d].reduce((s, a, f) => s + a * row[f], 0)));
  }

  function closedCurve(ctx, pts, toPx) {
    const n = pts.length;
    ctx.beginPath();
    for (let i = 0; i < n; i++) {
      const p0 = pts[(i - 1 + n) % n], p1 = pts[i], p2 = pts[(i + 1) % n], p3 = pts[(i + 2) % n];
      const a = toPx(p1), b = toPx(p2);
      const c1 = toPx([p1[0] + (p2[0] - p0[0]) / 6, p1[1] + (p2[1] - p0[1]) / 6]);
      const c2 = toPx([p2[0] - (p3[0] - p1[0]) / 6, p2[1] - (p3[1] - p1[1]) / 6]);
      if (i === 0) ctx.moveTo(a[0], a[1]);
      ctx.bezierCurveTo(c1[0], c1[1], c2[0], c2[1], b[0], b[1]);
    }
    ctx.closePath();
  }

  // The inner contour (avmap.output.render.inner_points): its rest shape moved as the outer
  // points are, an upper point never below its lower one.
  function innerPoints(data, pts) {
    const inner = data.inner_base.map((b, p) => [b[0] + pts[p][0] - data.base[p][0],
                                                 b[1] + pts[p][1] - data.base[p][1]]);
    data.pairs.forEach(([u, d]) => {
      if (inner[u][1] < inner[d][1]) {
        const meet = (inner[u][1] + inner[d][1]) / 2;
        inner[u][1] = meet;
        inner[d][1] = meet;
      }
    });
    return inner;
  }

  // Filled lips, the dark opening between them and a faint chin, as avmap.output.render.
  function drawLips(canvas, data, panels) {
    const ctx = canvas.getContext("2d"), w = canvas.width / panels.length, h = canvas.height;
    ctx.clearRect(0, 0, canvas.width, h);
    panels.forEach(([label, pts, colour], j) => {
      const s = Math.min(w / (X1 - X0), (h - 24) / (Y1 - Y0));
      const toPx = (p) => [j * w + w / 2 + p[0] * s, 24 + (Y1 - p[1]) * s];
      ctx.lineWidth = 1;
      ctx.strokeStyle = "#bfbfbf";
      ctx.beginPath();
      for (let i = 0; i <= 80; i++) {
        const t = Math.PI * (1.05 + 0.9 * i / 80), p = toPx([36 * Math.cos(t), -22 + 34 * Math.sin(t)]);
        if (i === 0) ctx.moveTo(p[0], p[1]); else ctx.lineTo(p[0], p[1]);
      }
      ctx.stroke();
      ctx.strokeStyle = "#d9d9d9";
      closedCurve(ctx, data.base, toPx);
      ctx.stroke();
      if (pts) {
        ctx.fillStyle = "#c9757d";
        closedCurve(ctx, pts, toPx);
        ctx.fill();
        if (data.inner_base) {
          ctx.fillStyle = "#3b1416";
          closedCurve(ctx, innerPoints(data, pts), toPx);
          ctx.fill();
        }
        ctx.lineWidth = 2;
        ctx.strokeStyle = colour;
        closedCurve(ctx, pts, toPx);
        ctx.stroke();
      }
      ctx.fillStyle = "#222";
      ctx.font = "13px sans-serif";
      ctx.fillText(label, j * w + 8, 16);
    });
  }

  function drawTrace(canvas, data, method, k, fapIndex) {
    const ctx = canvas.getContext("2d"), w = canvas.width, h = canvas.height;
    ctx.clearRect(0, 0, w, h);
    const n = data.tracks["ground truth"].length;
    const series = [["ground truth", "#000"], [method, data.colours[method] || "#c00"]];
    let lo = Infinity, hi = -Infinity;
    series.forEach(([name]) => (data.tracks[name] || []).forEach((r) => {
      if (r && r[fapIndex] !== null) { lo = Math.min(lo, r[fapIndex]); hi = Math.max(hi, r[fapIndex]); }
    }));
    if (!(hi > lo)) { lo -= 1; hi += 1; }
    const px = (i, v) => [i / Math.max(1, n - 1) * w, h - 4 - (v - lo) / (hi - lo) * (h - 8)];
    series.forEach(([name, colour]) => {
      ctx.beginPath();
      ctx.strokeStyle = colour;
      ctx.lineWidth = name === "ground truth" ? 2 : 1.5;
      let pen = false;
      (data.tracks[name] || []).forEach((r, i) => {
        if (!r || r[fapIndex] === null) { pen = false; return; }
        const [x, y] = px(i, r[fapIndex]);
        if (pen) ctx.lineTo(x, y); else ctx.moveTo(x, y);
        pen = true;
      });
      ctx.stroke();
    });
    const cx = px(k, lo)[0];
    ctx.strokeStyle = "#d33";
    ctx.lineWidth = 1;
    ctx.beginPath();
    ctx.moveTo(cx, 0);
    ctx.lineTo(cx, h);
    ctx.stroke();
    ctx.fillStyle = "#222";
    ctx.font = "12px sans-serif";
    ctx.fillText(data.faps[fapIndex].toUpperCase() + " (FAPU)", 6, 14);
  }

  function setUp(el, index) {
    const data = JSON.parse(el.querySelector("script[type='application/json']").textContent);
    const audio = el.querySelector("audio"), select = el.querySelector("select");
    const lips = el.querySelector("canvas.lips"), trace = el.querySelector("canvas.trace");
    const fapIndex = Math.max(0, data.faps.indexOf("fap52"));
    const state = { frame: 0, time: 0, method: select.value, points: {} };
    window.avmapPlayers = window.avmapPlayers || [];
    window.avmapPlayers[index] = state;
    const frames = data.tracks["ground truth"].length;

    function render() {
      const t = audio.currentTime;
      const k = Math.min(frames - 1, Math.max(0, Math.round((t - data.t0) * data.fps)));
      state.frame = k;
      state.time = t;
      state.method = select.value;
      state.points = { "ground truth": controlPoints(data, "ground truth", k),
                       [select.value]: controlPoints(data, select.value, k) };
      drawLips(lips, data, [["ground truth", state.points["ground truth"], "#000"],
                            [select.value, state.points[select.value],
                             data.colours[select.value] || "#c00"]]);
      drawTrace(trace, data, select.value, k, fapIndex);
      el.querySelector(".clock").textContent = t.toFixed(2) + " s, frame " + k;
    }
    function loop() { render(); if (!audio.paused) requestAnimationFrame(loop); }
    audio.addEventListener("play", () => requestAnimationFrame(loop));
    ["seeked", "timeupdate", "pause", "loadedmetadata"].forEach((e) => audio.addEventListener(e, render));
    select.addEventListener("change", render);
    el.querySelectorAll("button[data-rate]").forEach((b) => b.addEventListener("click", () => {
      audio.playbackRate = parseFloat(b.dataset.rate);
    }));
    render();
  }

  // the drawing, shared with the live page (avmap serve)
  window.avmapDraw = { controlPoints, innerPoints, closedCurve, drawLips };
  document.querySelectorAll(".avmap-player").forEach(setUp);
})();
