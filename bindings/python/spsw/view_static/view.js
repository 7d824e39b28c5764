// spsw-view page: sends small JSON messages over one WebSocket, shows the
// frames the server sends back (binary: 4-byte big-endian header length,
// JSON header, JPEG or PNG bytes).  No library, no build step.
"use strict";
(function () {
  const token = new URLSearchParams(location.search).get("token") || "";
  const img = document.getElementById("frame");
  const statusEl = document.getElementById("status");
  const errEl = document.getElementById("error");
  const readout = document.getElementById("readout");
  const simEl = document.getElementById("sim");
  const S = {                       // state readable by tests (window.spswView)
    ws: null, info: null, seq: 0, frames: 0, finals: 0, lastHeader: null,
    lastFinalHeader: null, lastFinalBlob: null, lastFinalUrl: null, errors: [],
    sent: new Map(), shownSeq: 0, latencies: [], dragFrames: 0, dragStart: 0,
    dragTime: 0, displayed: 0, saved: 0, step: null, simTime: null,
  };
  window.spswView = S;
  let url = null, pending = null, dragging = null, wheelTimer = null, errTimer = null;

  function showError(msg) {
    S.errors.push(msg);
    errEl.textContent = msg;
    errEl.style.display = "block";
    clearTimeout(errTimer);
    errTimer = setTimeout(() => { errEl.style.display = "none"; }, 8000);
  }

  // t0: when the first mouse event the message carries happened (latency)
  function send(msg, t0) {
    if (!S.ws || S.ws.readyState !== 1) return;
    msg.seq = ++S.seq;
    S.sent.set(msg.seq, t0 === undefined ? performance.now() : t0);
    S.ws.send(JSON.stringify(msg));
  }
  S.send = send;

  function connect() {
    const proto = location.protocol === "https:" ? "wss:" : "ws:";
    const ws = new WebSocket(proto + "//" + location.host + "/ws?token=" + encodeURIComponent(token));
    ws.binaryType = "arraybuffer";
    S.ws = ws;
    ws.onopen = () => { statusEl.textContent = "connected"; };
    ws.onclose = () => { statusEl.textContent = "disconnected (reload the page)"; };
    ws.onmessage = (ev) => {
      if (typeof ev.data === "string") {
        const m = JSON.parse(ev.data);
        if (m.t === "info") setup(m);
        else if (m.t === "tf") tfChanged(m);
        else if (m.t === "error") showError(m.message);
        return;
      }
      const dv = new DataView(ev.data);
      const n = dv.getUint32(0);
      const head = JSON.parse(new TextDecoder().decode(new Uint8Array(ev.data, 4, n)));
      const blob = new Blob([new Uint8Array(ev.data, 4 + n)],
                            { type: head.format === "png" ? "image/png" : "image/jpeg" });
      show(head, blob);
    };
  }

  // newest frame replaces older: a frame that arrives while one is decoding
  // waits in `pending` and is itself replaced by a newer one
  function show(head, blob) {
    if (pending || img.dataset.busy === "1") { pending = [head, blob]; return; }
    img.dataset.busy = "1";
    const u = URL.createObjectURL(blob);
    img.onload = () => {
      img.style.width = head.size[0] + "px";
      img.style.height = head.size[1] + "px";
      const now = performance.now();
      const answered = [];               // the events this frame is the answer to
      for (const [seq, t] of S.sent) {
        if (seq > head.seq) break;
        if (seq > S.shownSeq && dragging) answered.push(t);
        S.sent.delete(seq);
      }
      // on screen at the next animation frame: event -> frame latency
      if (answered.length) requestAnimationFrame(() => {
        const t1 = performance.now();
        for (const t of answered) S.latencies.push(t1 - t);
      });
      S.shownSeq = Math.max(S.shownSeq, head.seq);
      if (url && url !== S.lastFinalUrl) URL.revokeObjectURL(url);
      url = u;
      S.frames++;
      if (dragging) S.dragFrames++;
      S.lastHeader = head;
      if (head.final) {
        if (S.lastFinalUrl && S.lastFinalUrl !== u) URL.revokeObjectURL(S.lastFinalUrl);
        S.finals++; S.lastFinalHeader = head; S.lastFinalBlob = blob; S.lastFinalUrl = u;
      }
      img.dataset.final = head.final ? "1" : "0";
      img.dataset.version = String(head.version);
      img.dataset.busy = "0";
      S.displayed = now;
      if (head.insitu) {               // a frame of a running simulation
        S.step = head.insitu.step; S.simTime = head.insitu.sim_time;
        simEl.textContent = "step " + head.insitu.step + " · t = " + Number(head.insitu.sim_time).toPrecision(6);
        simEl.dataset.step = String(head.insitu.step);
        simEl.style.display = "block";
      }
      stats(head);
      if (pending) { const p = pending; pending = null; show(p[0], p[1]); }
    };
    img.onerror = () => { img.dataset.busy = "0"; showError("the browser could not decode a frame"); };
    img.src = u;
  }

  function fmt(v) { return (typeof v === "number") ? v.toFixed(1) : "-"; }
  function stats(h) {
    const s = h.stats || {};
    let t = (h.insitu ? "simulation step " + h.insitu.step + ", time " + h.insitu.sim_time +
             " (frame " + h.insitu.frame + ")\n" : "") +
      (h.final ? "full quality PNG" : "interactive JPEG") + "  " + h.width + "x" + h.height + "\n" +
      "frame " + fmt(h.server_ms) + " ms on the render thread" + (h.nodes ? ", " + h.nodes + " nodes" : "") + "\n";
    // the stage timings (Image.stats): in-process factor/render/composite/warp,
    // through a server nodes/render_max/merge_max/warp; then the encoding
    const keys = Object.keys(s).filter((k) => k.endsWith("_ms"));
    let line = " ";
    for (const k of keys) {
      const item = " " + k.slice(0, -3) + " " + fmt(s[k]);
      if (line.length + item.length > 34) { t += line + "\n"; line = " "; }
      line += item;
    }
    t += line + "\n";
    if (S.latencies.length) {
      const a = S.latencies.slice(-200).sort((x, y) => x - y);
      t += "event→frame median " + fmt(a[a.length >> 1]) + " ms\n";
    }
    if (S.dragTime > 0) t += "last drag " + fmt(S.lastDragFps) + " frames/s\n";
    readout.textContent = t;
  }

  function fill(sel, values, current) {
    sel.innerHTML = "";
    for (const v of values) {
      const o = document.createElement("option");
      o.value = String(v); o.textContent = String(v);
      sel.appendChild(o);
    }
    sel.value = String(current);
  }

  function setup(info) {
    S.info = info;
    document.getElementById("file").textContent = info.file + " " + info.dims.join("×");
    const views = document.getElementById("views");
    views.innerHTML = "";
    for (const name of info.views) {
      const b = document.createElement("button");
      b.textContent = name; b.dataset.view = name;
      b.onclick = () => send({ t: "view", name: name, final: true });
      views.appendChild(b);
    }
    const st = info.settings;
    fill(document.getElementById("tf"), ["default"].concat(info.colormaps, info.presets), st.tf);
    fill(document.getElementById("opacity"), info.opacities, st.opacity);
    fill(document.getElementById("mode"), info.modes, st.mode);
    fill(document.getElementById("method"), info.methods, st.method);
    fill(document.getElementById("supersample"), [1, 2, 3, 4], st.supersample);
    const parts = info.nodes ? [info.nodes] : [1, 2, 4, 8, 16];
    fill(document.getElementById("parts"), parts, st.parts);
    document.getElementById("parts").disabled = !!info.nodes || !!info.remote;
    // in situ and with --connect the server decides the method and quality
    document.getElementById("method").disabled = !!info.remote;
    document.getElementById("supersample").disabled = !!info.remote;
    const sizes = ["256x256", "512x512", "768x768", "1024x1024"];
    const cur = st.size[0] + "x" + st.size[1];
    if (!sizes.includes(cur)) sizes.push(cur);
    fill(document.getElementById("size"), sizes, cur);
    img.style.width = st.size[0] + "px"; img.style.height = st.size[1] + "px";
    drawTF();
  }

  // the opacity curve over the value range, the data's histogram behind it
  const curve = document.getElementById("tfcurve");
  let handles = null, dragH = -1;
  const PAD = 3, STRIP = 7;
  function cx(x) { return PAD + x * (curve.width - 2 * PAD); }
  function cy(a) { return PAD + (1 - a) * (curve.height - 2 * PAD - STRIP); }
  function fromCanvas(ev) {
    const r = curve.getBoundingClientRect();
    const x = (ev.clientX - r.left) * curve.width / r.width;
    const y = (ev.clientY - r.top) * curve.height / r.height;
    return [Math.min(1, Math.max(0, (x - PAD) / (curve.width - 2 * PAD))),
            Math.min(1, Math.max(0, 1 - (y - PAD) / (curve.height - 2 * PAD - STRIP)))];
  }
  function alphaAt(x) {                  // the server's opacity samples, interpolated
    const a = S.tf.alpha, f = x * (a.length - 1), i = Math.min(a.length - 2, Math.floor(f));
    return a[i] + (a[i + 1] - a[i]) * (f - i);
  }
  function drawTF() {
    const g = curve.getContext("2d"), W = curve.width, H = curve.height;
    g.fillStyle = "#000"; g.fillRect(0, 0, W, H);
    const h = S.info && S.info.histogram ? S.info.histogram.counts : null;
    if (h) {                             // log counts
      const m = Math.log1p(Math.max.apply(null, h)) || 1, bw = (W - 2 * PAD) / h.length;
      g.fillStyle = "#3b3f4a";
      h.forEach((v, i) => {
        const y = (H - 2 * PAD - STRIP) * Math.log1p(v) / m;
        g.fillRect(PAD + i * bw, H - PAD - STRIP - y, Math.ceil(bw), y);
      });
    }
    if (!S.tf) return;
    const n = S.tf.rgb.length;
    S.tf.rgb.forEach((c, i) => {
      g.fillStyle = "rgb(" + c.map((v) => Math.round(255 * v)).join(",") + ")";
      g.fillRect(cx(i / n), H - PAD - STRIP + 2, Math.ceil((W - 2 * PAD) / n) + 1, STRIP - 2);
    });
    g.strokeStyle = "#fff"; g.lineWidth = 1.5; g.beginPath();
    S.tf.alpha.forEach((a, i) => { const x = cx(i / (n - 1)), y = cy(a); if (i) g.lineTo(x, y); else g.moveTo(x, y); });
    g.stroke();
    if (handles) {
      g.fillStyle = "#fc6";
      for (const [x, a] of handles) { g.beginPath(); g.arc(cx(x), cy(a), 3.5, 0, 2 * Math.PI); g.fill(); }
    }
  }
  function tfChanged(m) {
    S.tf = m;
    if (dragH < 0) handles = (m.opacity === "curve" && m.curve) ? m.curve.map((p) => p.slice()) : null;
    const sel = document.getElementById("opacity");
    if (m.opacity === "curve" && ![...sel.options].some((o) => o.value === "curve")) {
      const o = document.createElement("option"); o.value = o.textContent = "curve"; sel.appendChild(o);
    }
    if (sel.options.length) sel.value = m.opacity;
    drawTF();
  }
  function sendCurve(final) {
    send({ t: "set", settings: { opacity: "curve", curve: handles }, final: !!final });
  }
  curve.addEventListener("pointerdown", (ev) => {
    if (!S.tf || ev.button !== 0) return;
    if (!handles) handles = [0, 1, 2, 3, 4, 5, 6, 7].map((i) => [i / 7, alphaAt(i / 7)]);
    const [x, a] = fromCanvas(ev);
    let best = -1, bd = 1e9;
    handles.forEach(([hx, ha], i) => {
      const d = Math.hypot(cx(hx) - cx(x), cy(ha) - cy(a));
      if (d < bd) { bd = d; best = i; }
    });
    if (bd > 10 && handles.length < 32) {   // a new point between its neighbours
      let i = handles.findIndex(([hx]) => hx > x);
      if (i <= 0) i = handles.length - 1;
      handles.splice(i, 0, [x, a]); best = i;
    }
    dragH = best;
    curve.setPointerCapture(ev.pointerId);
    ev.preventDefault();
  });
  curve.addEventListener("pointermove", (ev) => {
    if (dragH < 0) return;
    let [x, a] = fromCanvas(ev);
    if (dragH === 0) x = 0;
    else if (dragH === handles.length - 1) x = 1;
    else x = Math.min(handles[dragH + 1][0], Math.max(handles[dragH - 1][0], x));
    handles[dragH] = [x, a];
    drawTF();
    sendCurve(false);
  });
  function endCurve() {
    if (dragH < 0) return;
    dragH = -1;
    sendCurve(true);
  }
  curve.addEventListener("pointerup", endCurve);
  curve.addEventListener("pointercancel", endCurve);
  curve.addEventListener("dblclick", () => { handles = [[0, 0], [1, 1]]; sendCurve(true); });

  for (const id of ["tf", "opacity", "mode", "method", "supersample", "parts", "size"]) {
    document.getElementById(id).addEventListener("change", (ev) => {
      let v = ev.target.value;
      if (id === "parts" || id === "supersample") v = parseInt(v, 10);
      if (id === "size") v = v.split("x").map((x) => parseInt(x, 10));
      const settings = {}; settings[id] = v;
      send({ t: "set", settings: settings, final: true });
    });
  }

  // mouse: every move goes out at once (the server applies each to the
  // camera and renders only the newest state, so nothing queues up)
  img.addEventListener("pointerdown", (ev) => {
    if (ev.button !== 0) return;
    img.setPointerCapture(ev.pointerId);
    dragging = { x: ev.clientX, y: ev.clientY };
    S.dragFrames = 0; S.dragStart = performance.now();
    img.classList.add("dragging");
    ev.preventDefault();
  });
  img.addEventListener("pointermove", (ev) => {
    if (!dragging) return;
    const kind = ev.shiftKey ? "pan" : "orbit";
    const dx = ev.clientX - dragging.x, dy = ev.clientY - dragging.y;
    dragging.x = ev.clientX; dragging.y = ev.clientY;
    if (dx || dy) send({ t: kind, dx: dx, dy: dy }, ev.timeStamp);
  });
  function endDrag() {
    if (!dragging) return;
    S.dragTime = (performance.now() - S.dragStart) / 1000;
    S.lastDragFps = S.dragFrames / Math.max(S.dragTime, 1e-3);
    dragging = null;
    img.classList.remove("dragging");
    send({ t: "settle" });
  }
  img.addEventListener("pointerup", endDrag);
  img.addEventListener("pointercancel", endDrag);
  img.addEventListener("wheel", (ev) => {
    ev.preventDefault();
    send({ t: "zoom", factor: Math.min(10, Math.max(0.1, Math.exp(-ev.deltaY * 0.0015))) });
    clearTimeout(wheelTimer);
    wheelTimer = setTimeout(() => send({ t: "settle" }), 200);
  }, { passive: false });
  img.addEventListener("dblclick", () => send({ t: "reset", final: true }));

  document.getElementById("save").addEventListener("click", () => {
    if (!S.lastFinalBlob) { showError("no full-quality frame yet"); return; }
    const a = document.createElement("a");
    a.href = S.lastFinalUrl;
    a.download = "spsw-view.png";
    document.body.appendChild(a); a.click(); a.remove();
    S.saved++;
  });

  connect();
})();
