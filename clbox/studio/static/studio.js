// clbox studio: the page. Pictures arrive as binary WebSocket messages (4-byte header length, JSON
// header, JPEG, PNG or unencoded 8-bit RGBA rows); everything else is JSON. The server holds the state: this page sends input and
// shows what comes back. window.clboxStudio exposes counters for the browser tests and the latency script.
"use strict";

const S = window.clboxStudio = {
  frames: 0, log: [], header: null, state: null, lastImage: null, errors: [], messages: [], picks: [],
  shapeChecks: [], sent: 0, maxInflight: 0,
  lastImageBase64() {
    if (!this.lastImage) return null;
    let s = ""; const b = new Uint8Array(this.lastImage);
    for (let i = 0; i < b.length; i += 0x8000) s += String.fromCharCode.apply(null, b.subarray(i, i + 0x8000));
    return btoa(s);
  },
};
const $ = (id) => document.getElementById(id);
const params = new URLSearchParams(location.search);
const [VIEW_W, VIEW_H] = (params.get("view") || "960x540").split("x").map((v) => parseInt(v, 10));
const view = $("view"), overlay = $("overlay"), ctx = view.getContext("2d");
view.width = overlay.width = VIEW_W; view.height = overlay.height = VIEW_H;

const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
ws.binaryType = "arraybuffer";
function send(msg) { if (ws.readyState === 1) { ws.send(JSON.stringify(msg)); S.sent++; } }
S.send = send;
ws.onopen = () => send({ type: "hello", width: VIEW_W, height: VIEW_H });
ws.onclose = () => { $("status").textContent = "disconnected: restart clbox studio and reload"; };
ws.onmessage = (ev) => {
  if (ev.data instanceof ArrayBuffer) { picture(ev.data); return; }
  const msg = JSON.parse(ev.data);
  (HANDLERS[msg.type] || (() => {}))(msg);
};

// -- pictures -------------------------------------------------------------------------------------------
let compiling = "";
async function picture(buf) {
  const n = new DataView(buf).getUint32(0);
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 4, n)));
  const data = buf.slice(4 + n);
  let bitmap;
  try {
    bitmap = header.format === "rgba8"  // the settled picture, unencoded: 8-bit RGBA rows
      ? await createImageBitmap(new ImageData(new Uint8ClampedArray(data), header.width, header.height))
      : await createImageBitmap(new Blob([data], { type: header.format === "png" ? "image/png" : "image/jpeg" }));
  } catch (err) {  // never leave the server waiting: it sends the next picture only after this ack
    send({ type: "ack", seq: header.seq });
    message(`a picture could not be decoded: ${err}`, true);
    return;
  }
  ctx.imageSmoothingEnabled = header.stage !== "final";
  // letterboxed where the scene's shape differs from the view's (equirect 2:1, packed stereo)
  const scale = Math.min(view.width / header.width, view.height / header.height);
  const aspectView = view.width / view.height, aspectPic = header.width / header.height;
  let dw = view.width, dh = view.height;
  if (Math.abs(aspectPic - aspectView) > 0.02) { dw = header.width * scale; dh = header.height * scale; ctx.clearRect(0, 0, view.width, view.height); }
  ctx.drawImage(bitmap, (view.width - dw) / 2, (view.height - dh) / 2, dw, dh);
  bitmap.close();
  S.frames++; S.header = header; S.lastImage = data; S.maxInflight = Math.max(S.maxInflight, header.inflight);
  S.log.push({ seq: header.seq, stage: header.stage, version: header.version, t: performance.now(),
               width: header.width, height: header.height, kernel_ms: header.kernel_ms });
  if (S.log.length > 2000) S.log.splice(0, 1000);
  send({ type: "ack", seq: header.seq });
  showStatus();
  if (playing && S.state && S.state.timeline) {
    const next = (S.state.frame + 1) % S.state.timeline.frames;
    send({ type: "frame", frame: next, preview: true });
  }
}
function showStatus() {
  const h = S.header;
  let text = h ? `${h.width}x${h.height} ${h.stage} · ${h.samples} · kernel ${h.kernel_ms} ms` : "waiting for a picture";
  if (S.state && S.state.kind === "animation") text += ` · frame ${S.state.frame}`;
  if (compiling) text += ` · compiling ${compiling}…`;
  $("status").textContent = text;
}

// -- replies ----------------------------------------------------------------------------------------------
function message(text, isError) {
  const m = $("message"); m.textContent = text; m.className = isError ? "error" : "";
  (isError ? S.errors : S.messages).push(text);
}
const HANDLERS = {
  state: (m) => { S.state = m; showState(m); },
  values: (m) => {  // a navigation step: the changed values only
    if (!S.state) return;
    Object.assign(S.state, { sets: m.sets, dirty: m.dirty, undo: m.undo, redo: m.redo, version: m.version });
    if (m.camera) S.state.camera = m.camera;
    if ("path" in m) S.state.path = m.path;
    const changed = new Set(m.sets.map((s) => s.split("=")[0]));
    for (const c of S.state.controls) {
      if (c.key in m.values) { c.value = m.values[c.key]; updateControl(c, changed.has(c.key)); }
    }
    $("file").textContent = S.state.file + (m.dirty ? " *" : "");
    $("undo").disabled = !m.undo; $("redo").disabled = !m.redo;
    $("set-line").textContent = m.sets.map((s) => `--set '${s}'`).join(" ");
    drawPath(S.state);
  },
  applied: (m) => { clearError(m.key); $("set-line").dataset.last = m.set; },
  error: (m) => {
    if (m.key && showError(m.key, m.message)) { S.errors.push(m.message); return; }
    message(m.message, true);
  },
  shape_check: (m) => {
    S.shapeChecks.push(m);
    if (m.ok) { clearError(m.key); applyShape(m.key); } else showError(m.key, m.message);
  },
  picked: (m) => {
    S.picks.push(m);
    $("pick-info").textContent = m.hit
      ? `point ${m.point.map((v) => v.toFixed(5)).join(", ")}` + (m.de != null ? ` · DE ${m.de.toExponential(3)}` : "")
        + (m.depth != null ? ` · depth ${m.depth.toFixed(4)}` : "")
      : "no surface under the cursor";
  },
  status: (m) => { if ("compiling" in m) { compiling = m.compiling; showStatus(); } },
  info: (m) => message(m.message, false),
  saved: (m) => message(m.message, false),
  job: (m) => {
    S.job = m;
    $("stop-render").hidden = !m.running;
    if (m.running) message(`rendering ${m.what}: ${m.done || 0} of ${m.total || "?"} frames → ${m.output || ""}`, false);
    else if (m.error) message(`render failed: ${m.error}`, true);
    else if (m.stopped) message(`render stopped after ${m.done} of ${m.total} frames (render again to resume)`, false);
    else message(`rendered ${m.what}: ${m.output}${m.video ? " and " + m.video : ""} (${m.seconds} s)`, false);
  },
};

// -- controls, generated from the scene model ----------------------------------------------------------
let builtFor = "";
const pendingShape = {};
function showState(m) {
  $("file").textContent = m.file + (m.dirty ? " *" : "");
  $("undo").disabled = !m.undo; $("redo").disabled = !m.redo;
  $("make-animation").hidden = m.kind !== "scene";
  $("render-animation").hidden = m.kind !== "animation";
  $("set-line").textContent = m.sets.map((s) => `--set '${s}'`).join(" ");
  if (document.activeElement !== $("speed")) $("speed").value = m.speed;
  const signature = m.dim + m.kind + m.controls.map((c) => c.key).join(",");
  if (signature !== builtFor) { buildControls(m.controls); builtFor = signature; }
  const changed = new Set(m.sets.map((s) => s.split("=")[0]));
  for (const c of m.controls) updateControl(c, changed.has(c.set_key || c.key));
  showTimeline(m);
  drawPath(m);
  showStatus();
}
function buildControls(list) {
  const root = $("controls"); root.textContent = "";
  const sections = {};
  for (const c of list) {
    if (!sections[c.section]) {
      const d = document.createElement("details");
      d.open = ["fractal", "camera", "view", "slice", "params"].includes(c.section);
      const s = document.createElement("summary"); s.textContent = c.section; d.appendChild(s);
      root.appendChild(d); sections[c.section] = d;
    }
    sections[c.section].appendChild(controlRow(c));
  }
}
function tomlNumber(v, type) { return type === "int" ? String(Math.round(v)) : String(v); }
function controlRow(c) {
  const row = document.createElement("div"); row.className = "control"; row.dataset.key = c.key;
  const label = document.createElement("label"); label.textContent = c.name; label.title = c.key;
  row.appendChild(label);
  const holder = document.createElement("div"); row.appendChild(holder);
  const setValue = (text) => send({ type: "set", key: c.key, value: text });
  if (c.type === "float" || c.type === "int") {
    const num = document.createElement("input"); num.type = "number"; num.name = c.key;
    num.step = c.type === "int" ? "1" : "any";
    const slider = document.createElement("input"); slider.type = "range"; slider.min = 0; slider.max = 1000;
    slider.dataset.role = "slider";
    num.addEventListener("change", () => setValue(tomlNumber(parseFloat(num.value), c.type)));
    slider.addEventListener("input", () => {
      const [lo, hi] = c.slider, u = slider.value / 1000;
      const v = c.log ? lo * Math.pow(hi / lo, u) : lo + (hi - lo) * u;
      num.value = c.type === "int" ? Math.round(v) : Number(v.toPrecision(7));
      setValue(tomlNumber(parseFloat(num.value), c.type));
    });
    holder.append(num, slider);
  } else if (c.type === "bool") {
    const box = document.createElement("input"); box.type = "checkbox"; box.name = c.key;
    box.addEventListener("change", () => setValue(box.checked ? "true" : "false"));
    holder.appendChild(box);
  } else if (c.type === "choice") {
    const sel = document.createElement("select"); sel.name = c.key;
    for (const v of c.choices) { const o = document.createElement("option"); o.value = JSON.stringify(v); o.textContent = v; sel.appendChild(o); }
    sel.addEventListener("change", () => setValue(sel.value));
    holder.appendChild(sel);
  } else if (c.type === "vector") {
    const box = document.createElement("span"); box.className = "vector";
    const n = Math.max(c.len || 0, Array.isArray(c.value) ? c.value.length : 0);
    for (let i = 0; i < n; i++) {
      const e = document.createElement("input"); e.type = "number"; e.step = "any"; e.name = `${c.key}[${i}]`;
      e.addEventListener("change", () => {
        const vals = [...box.querySelectorAll("input")].map((x) => parseFloat(x.value));
        setValue("[" + vals.map((v) => String(v)).join(", ") + "]");
      });
      box.appendChild(e);
    }
    holder.appendChild(box);
  } else if (c.type === "shape") {
    const ta = document.createElement("textarea"); ta.name = c.key; ta.rows = 2; ta.spellcheck = false;
    let timer = 0;
    ta.addEventListener("input", () => {
      clearTimeout(timer);
      timer = setTimeout(() => { pendingShape[c.key] = ta.value; send({ type: "check_shape", key: c.key, text: ta.value }); }, 60);
    });
    holder.appendChild(ta);
  } else {
    const t = document.createElement("input"); t.type = "text"; t.name = c.key;
    t.addEventListener("change", () => setValue(JSON.stringify(t.value)));
    holder.appendChild(t);
  }
  const err = document.createElement("div"); err.className = "err"; err.id = "err-" + c.key; row.appendChild(err);
  return row;
}
function applyShape(key) {
  const el = document.querySelector(`textarea[name="${CSS.escape(key)}"]`);
  if (el && pendingShape[key] === el.value) send({ type: "set", key, value: JSON.stringify(el.value) });
}
function updateControl(c, changed) {
  const row = document.querySelector(`.control[data-key="${CSS.escape(c.key)}"]`);
  if (!row) return;
  row.classList.toggle("changed", changed);
  const focused = row.contains(document.activeElement);
  if (focused) return;  // never overwrite what the user is typing
  if (c.type === "float" || c.type === "int") {
    row.querySelector("input[type=number]").value = c.value;
    const [lo, hi] = c.slider, s = row.querySelector("input[type=range]");
    const u = c.log ? Math.log(c.value / lo) / Math.log(hi / lo) : (c.value - lo) / (hi - lo);
    s.value = Math.max(0, Math.min(1000, Math.round(u * 1000)));
  } else if (c.type === "bool") row.querySelector("input").checked = c.value;
  else if (c.type === "choice") row.querySelector("select").value = JSON.stringify(c.value);
  else if (c.type === "vector") row.querySelectorAll("input").forEach((e, i) => { e.value = c.value[i] ?? ""; });
  else if (c.type === "shape") row.querySelector("textarea").value = c.value;
  else row.querySelector("input").value = c.value;
}
function showError(key, text) {
  const el = document.getElementById("err-" + key);
  if (!el) return false;
  el.textContent = text; return true;
}
function clearError(key) { const el = document.getElementById("err-" + key); if (el) el.textContent = ""; }

// -- the timeline -----------------------------------------------------------------------------------------
let playing = false, selected = null;
function showTimeline(m) {
  const t = m.timeline;
  $("timeline").hidden = !t;
  if (!t) return;
  const slider = $("frame");
  slider.max = t.frames - 1;
  if (document.activeElement !== slider) slider.value = m.frame;
  $("frame-label").textContent = `${m.frame} / ${t.frames - 1}`;
  const root = $("tracks"); root.textContent = "";
  const rows = t.tracks.map((x) => ({ key: x.key, frames: x.frames, interpolation: x.interpolation }));
  if (t.camera) rows.unshift({ key: "camera", frames: t.camera.frames, interpolation: null });
  for (const r of rows) {
    const row = document.createElement("div"); row.className = "track"; row.dataset.key = r.key;
    const name = document.createElement("span"); name.textContent = r.key; row.appendChild(name);
    const lane = document.createElement("div"); lane.className = "lane";
    for (const f of r.frames) {
      const mark = document.createElement("span"); mark.className = "mark"; mark.dataset.frame = f;
      mark.style.left = `${(100 * f) / Math.max(1, t.frames - 1)}%`; mark.title = `${r.key} @ ${f}`;
      if (selected && selected.key === r.key && selected.frame === f) mark.classList.add("selected");
      mark.addEventListener("mousedown", (ev) => {
        ev.preventDefault(); ev.stopPropagation();
        selected = { key: r.key, frame: f };
        markDrag = { key: r.key, frame: f, lane, mark, to: f, frames: t.frames };
      });
      lane.appendChild(mark);
    }
    row.appendChild(lane);
    if (r.interpolation !== null) {
      const sel = document.createElement("select"); sel.name = `interpolation:${r.key}`;
      for (const n of t.interpolations) { const o = document.createElement("option"); o.value = o.textContent = n; sel.appendChild(o); }
      if (!t.interpolations.includes(r.interpolation)) { const o = document.createElement("option"); o.value = o.textContent = r.interpolation; sel.appendChild(o); }
      sel.value = r.interpolation;
      sel.addEventListener("change", () => send({ type: "key", op: "interpolation", key: r.key, interpolation: sel.value }));
      row.appendChild(sel);
    }
    root.appendChild(row);
  }
}
let markDrag = null;
window.addEventListener("mousemove", (ev) => {
  if (!markDrag) return;
  const r = markDrag.lane.getBoundingClientRect();
  const u = Math.max(0, Math.min(1, (ev.clientX - r.left) / r.width));
  markDrag.to = Math.round(u * (markDrag.frames - 1));
  markDrag.mark.style.left = `${(100 * markDrag.to) / Math.max(1, markDrag.frames - 1)}%`;
});
window.addEventListener("mouseup", () => {
  if (!markDrag) return;
  const d = markDrag; markDrag = null;
  if (d.to !== d.frame) { selected = { key: d.key, frame: d.to }; send({ type: "key", op: "move", key: d.key, frame: d.frame, to: d.to }); }
  else send({ type: "frame", frame: d.frame });
});
function deleteSelected() {
  if (selected) send({ type: "key", op: "delete", key: selected.key, frame: selected.frame });
  selected = null;
}
$("delete-key").addEventListener("click", deleteSelected);
$("frame").addEventListener("input", () => send({ type: "frame", frame: parseInt($("frame").value, 10), preview: true }));
$("frame").addEventListener("change", () => send({ type: "frame", frame: parseInt($("frame").value, 10) }));
$("add-key").addEventListener("click", () => send({ type: "add_key" }));
$("play").addEventListener("click", () => {
  playing = !playing; $("play").textContent = playing ? "Stop" : "Play";
  if (playing && S.state) send({ type: "frame", frame: (S.state.frame + 1) % S.state.timeline.frames, preview: true });
});
function drawPath(m) {
  const o = overlay.getContext("2d"); o.clearRect(0, 0, overlay.width, overlay.height);
  if (!m.path) return;
  o.strokeStyle = "rgba(255, 200, 80, 0.9)"; o.lineWidth = 2; o.beginPath();
  let pen = false;
  for (const p of m.path) {
    if (!p) { pen = false; continue; }
    const x = p[0] * overlay.width, y = p[1] * overlay.height;
    if (pen) o.lineTo(x, y); else o.moveTo(x, y);
    pen = true;
  }
  o.stroke();
}

// -- navigation ---------------------------------------------------------------------------------------------
let drag = null, queued = null, wheelQueued = 0, wheelAt = null;
function frac(ev) { const r = view.getBoundingClientRect(); return [(ev.clientX - r.left) / r.width, (ev.clientY - r.top) / r.height]; }
view.addEventListener("contextmenu", (ev) => ev.preventDefault());
view.addEventListener("mousedown", (ev) => {
  view.focus();
  const [x, y] = frac(ev);
  drag = { x: ev.clientX, y: ev.clientY, moved: 0, op: ev.button === 2 || ev.shiftKey ? "look" : "orbit", fx: x, fy: y };
  if (drag.op === "orbit" && S.state && S.state.dim >= 3) send({ type: "pick", x, y, action: "orbit" });
});
window.addEventListener("mousemove", (ev) => {
  if (!drag) return;
  const dx = ev.clientX - drag.x, dy = ev.clientY - drag.y;
  drag.x = ev.clientX; drag.y = ev.clientY; drag.moved += Math.abs(dx) + Math.abs(dy);
  if (drag.moved < 3) return;
  if (!queued) { queued = { type: "nav", op: drag.op, dx: 0, dy: 0 }; requestAnimationFrame(flush); }
  queued.dx += dx; queued.dy += dy;
});
window.addEventListener("mouseup", () => {
  if (drag && drag.moved < 3) send({ type: "pick", x: drag.fx, y: drag.fy, action: $("pick-action").value });
  drag = null;
});
function flush() { if (queued) send(queued); queued = null; }
view.addEventListener("wheel", (ev) => {
  ev.preventDefault();
  wheelAt = frac(ev); wheelQueued += -ev.deltaY / 100;
  if (wheelQueued !== 0) requestAnimationFrame(() => {
    if (!wheelQueued) return;
    send({ type: "nav", op: "dolly", x: wheelAt[0], y: wheelAt[1], amount: wheelQueued }); wheelQueued = 0;
  });
}, { passive: false });
const FLY = { w: [0, 0, 1], s: [0, 0, -1], a: [-1, 0, 0], d: [1, 0, 0], r: [0, 1, 0], f: [0, -1, 0] };
const TURN = { ArrowLeft: [-1, 0], ArrowRight: [1, 0], ArrowUp: [0, 1], ArrowDown: [0, -1] };
window.addEventListener("keydown", (ev) => {
  const tag = (document.activeElement && document.activeElement.tagName) || "";
  if (["INPUT", "TEXTAREA", "SELECT"].includes(tag)) return;
  const k = ev.key.length === 1 ? ev.key.toLowerCase() : ev.key;
  if ((ev.ctrlKey || ev.metaKey) && k === "z") { send({ type: ev.shiftKey ? "redo" : "undo" }); ev.preventDefault(); return; }
  if ((ev.ctrlKey || ev.metaKey) && k === "s") { send({ type: "save" }); ev.preventDefault(); return; }
  if (ev.ctrlKey || ev.metaKey || ev.altKey) return;
  if (FLY[k]) send({ type: "nav", op: "fly", move: FLY[k] });
  else if (TURN[k]) send({ type: "nav", op: "turn", yaw: TURN[k][0], pitch: TURN[k][1] });
  else if (k === "q" || k === "e") send({ type: "nav", op: "roll", amount: k === "q" ? -1 : 1 });
  else if (k === "k") send({ type: "add_key" });
  else if (k === "Delete" || k === "Backspace") deleteSelected();
  else if (k === "+" || k === "=") send({ type: "speed", speed: (S.state ? S.state.speed : 1) * 1.1 });
  else if (k === "-") send({ type: "speed", speed: (S.state ? S.state.speed : 1) * 0.9 });
  else return;
  ev.preventDefault();
});
$("speed").addEventListener("change", () => send({ type: "speed", speed: parseFloat($("speed").value) }));
$("undo").addEventListener("click", () => send({ type: "undo" }));
$("redo").addEventListener("click", () => send({ type: "redo" }));
$("save").addEventListener("click", () => send({ type: "save" }));
$("make-animation").addEventListener("click", () => send({ type: "make_animation" }));
$("render-frame").addEventListener("click", () => send({ type: "render", what: "frame" }));
$("render-animation").addEventListener("click", () => send({ type: "render", what: "animation" }));
$("stop-render").addEventListener("click", () => send({ type: "stop_render" }));
