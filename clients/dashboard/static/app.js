// app.js: the dashboard page. One WebSocket to the gateway: JSON messages (hello, status,
// stress batches, events, replies) and binary snapshot frames. The page acknowledges each
// frame once it has drawn it, so the gateway never sends faster than this tab draws (a
// hidden tab draws nothing and is sent nothing). It reconnects by itself and says so.
"use strict";

const $ = id => document.getElementById(id);
const MAX_POINTS = 20000;   // stress samples kept; beyond, every other one is dropped (uniformly)
const T1_WINDOW = 20;       // samples over which the T1 rate is measured
const PLOT_MS = 200;        // the plots are redrawn at most this often

// Everything the page knows, on window.dashboard for the curious (and the tests).
const D = window.dashboard = {
  conn: {ws: "connecting", opened: 0, reconnects: 0, serverOk: null, note: ""},
  fields: [], cols: {}, seen: 0, stride: 1, kept: [], dropped: 0, status: null, params: {}, events: [],
  lastReply: null, modes: {}, framesReceived: 0, framesSkipped: 0, lastFrameSeq: null,
  view: new TissueView($("tissue")),
  stressPlot: new Plot($("stress"), "strain \u03b3", "stress"),
  t1Plot: new Plot($("t1"), "strain \u03b3", "T1 / (cell \u00b7 time)"),
};

let ws = null, nextId = 1, pendingFrame = null, drawScheduled = false, plotsDirty = false;
let lastPlot = 0, plotTimer = null, lastInfo = 0, infoTimer = null;
const waiting = new Map();  // request id -> what it was, for the message line

// ---- stress samples, column-wise ----

function clearSamples() {
  D.cols = {};
  for (const f of D.fields) D.cols[f] = [];
  D.seen = 0;        // rows received since the last clear
  D.stride = 1;      // only rows whose number is a multiple of this are kept
  D.kept = [];       // the numbers of the rows kept
  D.hasSe = false;   // some row carries sxy_se (an ensemble's): the plot draws its band
  D.t1rate = [];     // the T1 rate of each row kept (t1Rate), appended as rows come
  plotsDirty = true;
}

// Keep the whole trace at one resolution: past MAX_POINTS the stride doubles, for the rows
// already kept and for those to come, so that old and new parts are equally dense.
function addRows(rows) {
  const names = D.fields;
  const se = names.indexOf("sxy_se");
  for (const r of rows) {
    if (D.seen++ % D.stride) continue;
    D.kept.push(D.seen - 1);
    for (let i = 0; i < names.length; i++) D.cols[names[i]].push(r[i]);
    if (se >= 0 && r[se] !== null) D.hasSe = true;
  }
  if (D.kept.length > MAX_POINTS) {
    D.stride *= 2;
    const keep = D.kept.map(k => k % D.stride === 0);
    for (const f of names) D.cols[f] = D.cols[f].filter((v, i) => keep[i]);
    D.kept = D.kept.filter((v, i) => keep[i]);
  }
  plotsDirty = true;
  schedule();
}

// The T1 rate over the last T1_WINDOW rows kept, per cell, for each row: D.t1rate grows with
// the rows (the plot reads only its new entries); a new column (thinned or cleared) or a
// new cell count computes it again.
function t1Rate() {
  const t = D.cols.time || [], c = D.cols.t1_count || [];
  const cells = D.status && D.status.fixed ? D.status.fixed.n_cells : 1;
  if (D.t1of !== t || D.t1cells !== cells || D.t1rate.length > t.length) {
    D.t1rate = []; D.t1of = t; D.t1cells = cells;
  }
  const out = D.t1rate;
  for (let i = out.length; i < t.length; i++) {
    const dt = i >= T1_WINDOW ? t[i] - t[i - T1_WINDOW] : 0;
    out.push(dt > 0 && c[i] >= c[i - T1_WINDOW] ? (c[i] - c[i - T1_WINDOW]) / dt / cells : null);
  }
  return out;
}

// A DOM text set only when it changes (each change costs a layout and a repaint).
function setText(el, text) {
  if (el.textContent !== text) el.textContent = text;
}

function drawPlots() {
  const x = D.cols.strain || [];
  const series = [{name: "\u03c3xy", colour: "#1f77b4", x, y: D.cols.sxy || [], width: 1.6,
                   band: D.hasSe ? D.cols.sxy_se : null}];
  if ($("show-normal").checked) {
    series.push({name: "\u03c3xx", colour: "#ff7f0e", x, y: D.cols.sxx || []});
    series.push({name: "\u03c3yy", colour: "#2ca02c", x, y: D.cols.syy || []});
  }
  D.stressPlot.logY = $("log-scale").checked;
  D.stressPlot.draw(series);
  const rate = t1Rate();
  D.t1Plot.draw([{name: "T1 rate", colour: "#9467bd", x, y: rate}]);
  const n = x.length;
  const every = D.stride * (D.gatewayStride || 1);  // of the server's samples, one in every
  setText($("stress-info"), n ? n + " samples" + (every > 1 ? " (1 in " + every + ")" : "") +
    (D.dropped ? ", " + D.dropped + " thinned on the way" : "") +
    (series[0].band ? ", band: \u00b1 standard error" : "") : "");
  const last = rate.length ? rate[rate.length - 1] : null;
  setText($("t1-info"), last !== null ? "now " + last.toPrecision(3) : "");
  plotsDirty = false;
}

// ---- drawing, at most once per animation frame ----

function schedule() {
  if (!drawScheduled) { drawScheduled = true; requestAnimationFrame(render); }
}

function render() {
  drawScheduled = false;
  if (pendingFrame) {
    const t0 = performance.now(), f = decodeFrame(pendingFrame);
    pendingFrame = null;
    D.view.draw(f);
    D.tissueMs = 0.9 * (D.tissueMs || 0) + 0.1 * (performance.now() - t0);  // a running mean
    const seq = f.head.seq;  // frames the server published that this tab never drew
    if (seq !== null && D.lastFrameSeq !== null && seq > D.lastFrameSeq) D.framesSkipped += seq - D.lastFrameSeq - 1;
    if (seq !== null) D.lastFrameSeq = seq;
    // (D.ackDelayMs: a test's stand-in for a page that draws slowly)
    if (D.ackDelayMs) setTimeout(() => send({cmd: "ack"}), D.ackDelayMs); else send({cmd: "ack"});
    tissueInfo();
  }
  if (plotsDirty && !plotTimer) {
    const wait = lastPlot + PLOT_MS - performance.now();
    if (wait <= 0) {
      const t0 = performance.now();
      drawPlots();
      lastPlot = performance.now();
      D.plotMs = 0.9 * (D.plotMs || 0) + 0.1 * (lastPlot - t0);
    }
    else plotTimer = setTimeout(() => { plotTimer = null; schedule(); }, wait);
  }
}

// The line under the tissue, at most INFO_MS apart (it changes with every frame; each change
// is a layout and a repaint), and always after the last frame.
const INFO_MS = 250;
function tissueInfo() {
  const wait = lastInfo + INFO_MS - performance.now();
  if (wait > 0) {
    if (!infoTimer) infoTimer = setTimeout(() => { infoTimer = null; tissueInfo(); }, wait);
    return;
  }
  lastInfo = performance.now();
  const f = D.view.frame;
  if (!f) return;
  const h = f.head;
  const reps = D.status && D.status.replicas > 1 ? D.status.replicas : 0;  // an ensemble: which tissue
  setText($("tissue-info"), (reps ? "replica " + (h.replica || 0) + " of " + reps + ": " : "") +
    "step " + h.step + ", strain " + h.strain.toFixed(4) + ", " +
    D.view.stats.cellsDrawn + " cells drawn, T1 count " + h.t1_count + "; frames drawn " +
    D.view.stats.frames + ", skipped " + D.framesSkipped +
    (D.fpsWhy ? "; at most " + D.fps + "/s (" + D.fpsWhy + ")" : ""));
}

// ---- the connection ----

function wsUrl() {
  return (location.protocol === "https:" ? "wss://" : "ws://") + location.host +
    location.pathname.replace(/[^/]*$/, "") + "ws";
}

function showConn() {
  const c = D.conn, el = $("conn");
  let cls, text;
  if (c.ws !== "open") {
    cls = c.opened ? "reconnecting" : "connecting";
    text = c.opened ? "gateway lost \u2014 reconnecting (attempt " + c.attempt + ")\u2026" : "connecting\u2026";
  } else if (c.serverOk === false) {
    cls = "down"; text = "server not answering \u2014 retrying";
  } else if (c.note) {
    cls = "back"; text = c.note;
  } else {
    cls = "live"; text = "live";
  }
  el.className = "conn " + cls;
  el.textContent = text;
  c.shown = text;
}

function note(text) {  // a passing notice in the header, and in the event log
  D.conn.note = text;
  logLine(text, "gateway");
  showConn();
  clearTimeout(D.conn.noteTimer);
  D.conn.noteTimer = setTimeout(() => { D.conn.note = ""; showConn(); }, 5000);
}

function connect() {
  D.conn.attempt = (D.conn.attempt || 0) + 1;
  ws = new WebSocket(wsUrl());
  ws.binaryType = "arraybuffer";
  ws.onopen = () => {
    D.conn.ws = "open";
    if (D.conn.opened++) { D.conn.reconnects++; note("reconnected to the gateway"); }
    D.conn.attempt = 0;
    showConn();
  };
  ws.onclose = () => {
    const was = D.conn.ws;
    D.conn.ws = "closed";
    if (was === "open") logLine("lost the gateway; reconnecting", "bad");
    waiting.clear();
    settle();
    showConn();
    setTimeout(connect, Math.min(2000, 200 * Math.pow(2, D.conn.attempt)));  // the gateway is near: retry often
  };
  ws.onmessage = ev => {
    if (typeof ev.data !== "string") {
      D.framesReceived++;
      pendingFrame = ev.data;
      schedule();
      return;
    }
    onMessage(JSON.parse(ev.data));
  };
}

function send(msg) {
  if (!ws || ws.readyState !== WebSocket.OPEN) return false;
  ws.send(JSON.stringify(msg));
  return true;
}

function command(cmd, params, what) {
  const id = nextId++;
  if (!send({id, cmd, params})) { showMessage(false, what, "not connected to the gateway"); return null; }
  waiting.set(id, what || cmd);
  return id;
}

// A value sent to the server stays in its field until the server has answered: a status
// from before the set would otherwise put the old value back meanwhile.
function settle(id) {
  for (const input of document.querySelectorAll(".param .value"))
    if (id === undefined || input.dataset.pending === String(id)) delete input.dataset.pending;
}

const NORMAL_MODES = {frames: "frame", stress: "batch"};  // what a current server gives

function onMode(of, mode, why) {
  // how the gateway gets frames and stress rows; an older server's way is marked
  if (mode !== D.modes[of]) logLine(of + ": " + why, mode === NORMAL_MODES[of] ? "gateway" : "bad");
  D.modes[of] = mode;
  const old = Object.keys(NORMAL_MODES).filter(k => D.modes[k] && D.modes[k] !== NORMAL_MODES[k]);
  $("server-line").textContent = "server " + D.gateway.endpoint +
    (old.length ? " (older server: " + old.map(k => k + " by the " + (k === "frames" ? "snapshot" : "stress") + " topic").join(", ") + ")" : "");
}

function onMessage(m) {
  switch (m.type) {
    case "hello":
      D.fields = m.fields;
      D.params = m.params || {};
      D.gateway = m.gateway;
      D.fps = m.gateway.fps;
      D.fpsWhy = null;
      D.gatewayStride = m.gateway.stress_stride || 1;
      clearSamples();
      addRows(m.history || []);
      $("events").innerHTML = "";
      D.events = [];
      for (const e of m.events || []) addEvent(e);
      D.conn.serverOk = m.server_ok;
      if (m.status) onStatus(m.status);
      $("server-line").textContent = "server " + m.gateway.endpoint;
      D.modes = {};  // the log was cleared: say them again
      for (const [of, v] of Object.entries(m.gateway.modes || {})) onMode(of, v.mode, v.why);
      showConn();
      break;
    case "mode":  // which of the server's topics the gateway takes frames or stress rows from
      onMode(m.of, m.mode, m.why);
      break;
    case "status":
      if (m.back) note(m.restarted ? "server restarted \u2014 trace cleared" : "server answers again");
      else if (m.restarted) note("server restarted \u2014 trace cleared");
      D.conn.serverOk = true;
      onStatus(m.status);
      showConn();
      break;
    case "server":
      if (D.conn.serverOk !== false) logLine("server " + m.endpoint + ": " + m.message, "bad");
      D.conn.serverOk = false;
      showConn();
      break;
    case "rate":  // the gateway changed this page's frame rate (host CPU short, slow drawing)
      // logged when the reason changes, not at every step of the rate (shown under the tissue)
      const kind = w => (w || "").replace(/[0-9.]+/g, "");  // the reason without its figures
      if (kind(m.why) !== kind(D.fpsWhy))
        logLine(m.why ? "frames: at most " + m.fps + " a second (" + m.why + ")" : "frames: full rate again", "gateway");
      D.fps = m.fps;
      D.fpsWhy = m.why;
      break;
    case "stride":  // the gateway keeps one stress sample in this many
      D.gatewayStride = m.stride;
      plotsDirty = true;
      break;
    case "stress":
      D.dropped = m.thinned;
      addRows(m.rows);
      break;
    case "clear":
      logLine("trace cleared: " + m.why, "gateway");
      clearSamples();
      break;
    case "event":
      addEvent(m.event);
      break;
    case "notice":
      logLine(m.message, "bad");
      break;
    case "reply":
      onReply(m);
      break;
  }
}

// ---- state and parameters ----

const STATE_ROWS = [
  ["state", s => s.state + (s.state === "paused" && s.pause_reason ? " (" + s.pause_reason + ")" : "")],
  ["step", s => s.step],
  ["time", s => s.time.toPrecision(6)],
  ["strain", s => s.strain.toPrecision(6)],
  ["steps / s", s => Math.round(s.steps_per_second)],
  ["T1 count", s => s.t1_count],
  ["cells", s => s.fixed.n_cells],
  ["replicas", s => (s.replicas || 1) + (s.threads ? " on " + s.threads + " thread" + (s.threads > 1 ? "s" : "") : "")],
  ["steady", s => !s.steady ? "–" : (s.steady.steady ? "yes" : "not yet") +
    (s.steady.sxy_mean !== null && s.steady.sxy_mean !== undefined ?
      ", σxy " + s.steady.sxy_mean.toPrecision(4) + " ± " + s.steady.sxy_err.toPrecision(2) : "")],
  ["stage", s => !s.protocol || !s.protocol.loaded ? "no protocol" :
    (s.protocol.active ? (s.protocol.stage + 1) + " of " + s.protocol.n_stages +
      (s.protocol.steps_left >= 0 ? ", " + s.protocol.steps_left + " steps left" : "")
      : "finished (" + s.protocol.n_stages + " stages)")],
  ["goal", s => s.goal ? s.goal.origin + " " + s.goal.kind + " " + s.goal.target : "none"],
];
const PARAM_ROWS = ["shear_rate", "v", "p0", "dt", "Dr", "kA", "kP", "motility_weight_sum", "integrator"];

const stateCells = new Map();  // row key -> its value cell, made once

function onStatus(s) {
  D.status = s;
  const rows = STATE_ROWS.map(([k, f]) => [k, f(s)]).concat(PARAM_ROWS.map(k => [k, s.params[k]]));
  for (const [k, v] of rows) {  // each cell's text changes only when its value does
    let td = stateCells.get(k);
    if (!td) {
      const tr = $("state").insertRow();
      tr.insertCell().textContent = k;
      td = tr.insertCell();
      tr.dataset.key = k;
      stateCells.set(k, td);
    }
    setText(td, String(v));
  }
  for (const el of document.querySelectorAll(".param")) {
    const name = el.dataset.param, input = el.querySelector(".value");
    if (document.activeElement !== input && !input.classList.contains("edited") && !input.dataset.pending) {
      if (input.value !== String(s.params[name])) input.value = String(s.params[name]);
      setSlider(el, s.params[name]);
    }
  }
}

function setSlider(el, value) {
  const slider = el.querySelector("input[type=range]");
  const v = el.dataset.scale === "log" ? (value > 0 ? String(Math.log10(value)) : null) : String(value);
  if (v !== null && slider.value !== v) slider.value = v;
}

function sliderValue(el) {
  const v = Number(el.querySelector("input[type=range]").value);
  return el.dataset.scale === "log" ? +Math.pow(10, v).toPrecision(3) : +v.toPrecision(4);
}

function setParam(name, text, input) {
  const t = String(text).trim();
  // A number goes as a number; anything else goes as typed, for the server to judge.
  const value = t !== "" && Number.isFinite(Number(t)) ? Number(t) : t;
  const id = command("set", {[name]: value}, "set " + name);
  if (id !== null) input.dataset.pending = String(id);
}

for (const el of document.querySelectorAll(".param")) {
  const name = el.dataset.param, input = el.querySelector(".value"),
    slider = el.querySelector("input[type=range]");
  input.addEventListener("input", () => input.classList.add("edited"));
  input.addEventListener("keydown", ev => {
    if (ev.key === "Enter") { setParam(name, input.value, input); input.classList.remove("edited"); }
    if (ev.key === "Escape") { input.classList.remove("edited"); if (D.status) input.value = D.status.params[name]; }
  });
  slider.addEventListener("input", () => { input.value = sliderValue(el); input.classList.add("edited"); });
  slider.addEventListener("change", () => { setParam(name, sliderValue(el), input); input.classList.remove("edited"); });
}

// ---- replies and the message line ----

function showMessage(ok, what, text) {
  const box = $("message");
  box.className = "message " + (ok ? "ok" : "error");
  $("msg-what").textContent = what + (ok ? ":" : " refused:");
  $("msg-text").textContent = text;
}

function summary(cmd, r) {
  if (!r) return "done";
  if (cmd === "set") return Object.entries(r.changed).map(([k, v]) => k + " = " + v).join(", ") +
    " from step " + r.applied_at_step;
  if (cmd === "pause" || cmd === "resume") return r.state + (r.changed ? "" : " (already)") + " at step " + r.step;
  if (cmd === "step") return "running to step " + (r.goal ? r.goal.target : r.step);
  if (cmd === "protocol") return r.protocol ? r.protocol.n_stages + " stages loaded at step " + r.loaded_at_step
    : (r.loaded === false ? "cleared" : "done");
  if (cmd === "record") return r.recording ? "recording to " + r.file : "stopped " + r.file + " (" + r.samples + " samples)";
  if (cmd === "checkpoint") return "wrote " + r.file + " at step " + r.step;
  return "done";
}

function onReply(m) {
  const what = waiting.get(m.id) || m.cmd;
  waiting.delete(m.id);
  settle(m.id);
  D.lastReply = m;
  if (m.ok) showMessage(true, what, summary(m.cmd, m.result));
  else showMessage(false, what, m.error.message);
}

// ---- the event log ----

function logLine(text, cls) {
  const li = document.createElement("li");
  li.textContent = new Date().toLocaleTimeString() + "  " + text;
  if (cls) li.className = cls;
  const ol = $("events");
  ol.insertBefore(li, ol.firstChild);
  while (ol.children.length > 200) ol.removeChild(ol.lastChild);
}

function eventText(e) {
  const d = e.data || {};
  switch (e.type) {
    case "params_changed":
      return Object.entries(d.changed || {}).map(([k, v]) => k + "=" + v).join(" ") + (d.source ? " (" + d.source + ")" : "");
    case "stage_entered": return "stage " + (d.stage + 1) + " of " + d.n_stages;
    case "paused": return d.reason || "";
    case "run_until_reached": return d.origin + " " + d.kind + " " + d.target;
    default: return e.message || (Object.keys(d).length ? JSON.stringify(d).slice(0, 160) : "");
  }
}

function addEvent(e) {
  D.events.push(e);
  if (D.events.length > 200) D.events.shift();
  const bad = ["instability", "error", "warning", "record_error"].includes(e.type);
  logLine("step " + e.step + "  " + e.type + "  " + eventText(e), bad ? "bad" : "");
}

// ---- buttons ----

$("pause").onclick = () => command("pause", null, "pause");
$("resume").onclick = () => command("resume", null, "resume");
$("step").onclick = () => {
  const n = Number($("step-n").value);
  command("step", {n: Number.isFinite(n) ? n : $("step-n").value}, "step");
};
$("protocol-load").onclick = () => {
  const file = $("protocol-file").files[0];
  if (!file) { showMessage(false, "load protocol", "choose a protocol file (JSON) first"); return; }
  file.text().then(text => command("protocol", {
    action: $("protocol-replace").checked ? "replace" : "load", file_text: text, file_name: file.name,
    ...($("protocol-pause").checked ? {pause_at_end: true} : {})}, "load " + file.name));
};
$("protocol-clear").onclick = () => command("protocol", {action: "clear"}, "clear protocol");
$("record-start").onclick = () => command("record", {action: "start", file: $("record-file").value}, "record");
$("record-stop").onclick = () => command("record", {action: "stop"}, "stop recording");
$("checkpoint").onclick = () => command("checkpoint", {file: $("checkpoint-file").value}, "checkpoint");
$("colour-by").onchange = () => { D.view.colourBy = $("colour-by").value; D.view.draw(); };
$("show-tension").onchange = () => { D.view.showTension = $("show-tension").checked; D.view.draw(); };
$("tile").onchange = () => { D.view.tile = $("tile").checked; D.view.draw(); };
$("show-normal").onchange = $("log-scale").onchange = () => { plotsDirty = true; schedule(); };

D.addRows = addRows;  // samples as the gateway sends them (rows of D.fields), for the tests
// What the tests read: plain numbers, no DOM digging.
D.stats = () => ({
  ws: D.conn.ws, reconnects: D.conn.reconnects, serverOk: D.conn.serverOk, banner: D.conn.shown,
  framesReceived: D.framesReceived, framesDrawn: D.view.stats.frames, cellsDrawn: D.view.stats.cellsDrawn,
  frameCells: D.view.stats.nCells, maxExtent: D.view.stats.maxExtent, frameStep: D.view.stats.step,
  edgesDrawn: D.view.stats.edgesDrawn || 0, frameEntries: D.view.frame ? D.view.frame.head.n_entries : 0,
  samples: D.cols.step ? D.cols.step.length : 0, received: D.seen, stride: D.stride,
  gatewayStride: D.gatewayStride || 1, fps: D.fps || null, fpsWhy: D.fpsWhy || null,
  framesMode: D.modes.frames || null, stressMode: D.modes.stress || null,
  plotDrawn: D.stressPlot.drawnPoints || 0,
  plotXmax: D.stressPlot.xmax === undefined ? null : D.stressPlot.xmax,
  lastStep: D.cols.step && D.cols.step.length ? D.cols.step[D.cols.step.length - 1] : null, plotPoints: D.stressPlot.points || 0,
  tissueMs: D.tissueMs || 0, plotMs: D.plotMs || 0,
  state: D.status ? D.status.state : null, params: D.status ? D.status.params : null,
  step: D.status ? D.status.step : null, events: D.events.length,
});

drawPlots();
showConn();
connect();
