"use strict";
// imrac clinician / patient interface.  Angles arrive in rad (SI inside) and are shown in
// degrees only.  The session's state comes from the server alone (one live stream, one cursor
// for the samples: a sample is drawn once, in seq order).
const DEG = 180 / Math.PI;
const JOINTS = ["left_hip", "left_knee", "right_hip", "right_knee"];
const JOINT_WORDS = { left_hip: "left hip", left_knee: "left knee", right_hip: "right hip", right_knee: "right knee" };
const WINDOW_S = 10; // the live plots show the last 10 s
const COLOUR = { left: "#1f5fa8", right: "#c2571a", limit: "#6b7280" };

let csrf = null, me = null, patientId = null, patients = [], startInFlight = false;
let undoTimer = null, lastCaption = 0, drawPending = false, source = null;
let buffer = []; // the current session's samples within the plot window

// Everything the page knows about the live session (also read by the browser tests).
const live = {
  mode: null, session_id: null, patient_id: null, state: "idle", outcome: null, t_s: 0,
  faults: [], estop: null, summary: null, seq: 0, seqs: [], received: 0, dups: 0, gaps: 0,
  updates: 0, messages: 0, renewals: 0, n: 0, estopClickEpoch: null, estopResponse: null, summaryShownFor: null,
};
window.imracLive = live;

const $ = (id) => document.getElementById(id);
function show(id, on) { $(id).classList.toggle("hidden", !on); }
let sayTimer = null;
function say(text) { // a passing message: it goes after 15 s (the state and the faults stay)
  const m = $("message"); m.textContent = text || ""; show("message", !!text);
  clearTimeout(sayTimer); if (text) sayTimer = setTimeout(() => show("message", false), 15000);
}
// Text and attributes are written only when they change: a write of the same text still
// replaces the node and costs the browser a layout and a repaint on every live message.
function setText(el, text) { if (el.textContent !== text) el.textContent = text; }
function setAttr(el, name, value) { if (el.getAttribute(name) !== value) el.setAttribute(name, value); }
function banner(text) { setText($("fault"), text || ""); show("fault", !!text); }
const isPhysio = () => me && me.role === "physiotherapist";
const fmt = (v, d = 1) => (Number.isFinite(v) ? v.toFixed(d).replace(/^-(0\.?0*)$/, "$1") : "—");
const fmtDeg = (rad) => `${fmt(rad * DEG)}°`;
function fmtDuration(s) {
  if (!Number.isFinite(s)) return "—";
  if (s < 60) return `${s.toFixed(1)} s`;
  return `${Math.floor(s / 60)} min ${Math.round(s % 60)} s`;
}
function fmtDate(epoch) {
  if (!Number.isFinite(epoch)) return "—";
  const d = new Date(epoch * 1000), p = (n) => String(n).padStart(2, "0");
  return `${d.getFullYear()}-${p(d.getMonth() + 1)}-${p(d.getDate())} ${p(d.getHours())}:${p(d.getMinutes())}`;
}

// A cause as the loop words it (SI units, joint keys), in the clinician's words: degrees.
function clinical(cause) {
  const num = "(-?\\d+(?:\\.\\d+)?(?:[eE][-+]?\\d+)?)";
  return String(cause || "")
    .replace(new RegExp(`${num}\\s*rad/s\\b`, "g"), (_, v) => `${fmt(Number(v) * DEG)}°/s`)
    .replace(new RegExp(`${num}\\s*rad\\b`, "g"), (_, v) => `${fmt(Number(v) * DEG)}°`)
    .replace(/\brad\b/g, "°")
    .replace(/\b(left|right)_(hip|knee)\b/g, "$1 $2");
}

const OUTCOME = {
  completed: "completed", stopped: "stopped by the therapist", estop: "emergency stop",
  fault: "stopped by the safety system", error: "could not start", unfinished: "interrupted before the end",
};
const PATIENT_WORDS = {
  idle: "No exercise right now.", starting: "Getting ready…", running: "Walking — keep going!",
  paused: "Paused. Rest a moment.", stopping: "Stopping…",
};
const PATIENT_OUTCOME = {
  completed: "Finished. Well done!", stopped: "Your therapist ended the exercise.",
  estop: "Stopped safely. Your therapist will be with you.",
  fault: "Stopped safely. Your therapist will check the device.",
  error: "The exercise could not start. Your therapist will check the device.",
  unfinished: "Interrupted before the end.",
};

async function api(method, path, body) {
  const opt = { method, headers: {}, credentials: "same-origin" };
  if (body !== undefined) { opt.headers["Content-Type"] = "application/json"; opt.body = JSON.stringify(body); }
  if (method !== "GET" && csrf) opt.headers["X-CSRF-Token"] = csrf;
  const r = await fetch(path, opt);
  let data = null;
  try { data = await r.json(); } catch (e) { data = null; }
  if (!r.ok) {
    let detail = data && data.detail;
    if (Array.isArray(detail)) detail = detail.map((d) => `${(d.loc || []).slice(-1)[0]}: ${d.msg}`).join("; ");
    const err = new Error(clinical(detail || `${r.status} ${r.statusText}`));
    err.status = r.status;
    throw err;
  }
  return data;
}

function formData(form) {
  const out = {};
  for (const el of form.elements) {
    if (!el.name) continue;
    out[el.name] = el.type === "number" ? (el.value === "" ? null : Number(el.value)) : el.value;
  }
  return out;
}

// ------------------------------------------------------------------ login

async function enter(user) {
  me = user; csrf = user.csrf;
  $("who").textContent = `${user.username} (${user.role})`;
  show("login-view", false); show("logout", true); show("estop", true);
  show("session-state", user.role === "physiotherapist"); // a patient reads it in their own view
  $("estop").textContent = isPhysio() ? "EMERGENCY STOP" : "STOP";
  $("estop").setAttribute("aria-label", isPhysio() ? "Emergency stop: motors off now" : "Stop the exoskeleton now");
  if (isPhysio()) {
    show("physio-view", true); makePlots(); loadDevices(); await loadPatients();
  } else {
    show("patient-view", true); patientId = user.patient_id; await loadHistory();
  }
  render();
  connect();
}

$("login-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  try { await enter(await api("POST", "/api/login", formData(ev.target))); say(""); }
  catch (e) { say(e.message); }
});

$("logout").addEventListener("click", async () => {
  try { await api("POST", "/api/logout"); } catch (e) { /* logged out anyway */ }
  location.reload();
});

// --------------------------------------------------------------- patients

function patientLine(p) {
  const bits = [p.name];
  if (p.record_number) bits.push(`record ${p.record_number}`);
  if (p.date_of_birth) bits.push(`born ${p.date_of_birth}`);
  if (!p.record_number) bits.push(`#${p.id}`);
  return bits.join(" · ");
}

async function loadPatients() {
  const archived = $("show-archived").checked;
  patients = await api("GET", `/api/patients${archived ? "?archived=true" : ""}`);
  const ul = $("patients"); ul.replaceChildren();
  for (const p of patients) {
    const li = document.createElement("li");
    li.dataset.id = p.id;
    li.classList.toggle("selected", p.id === patientId);
    li.classList.toggle("archived", !!p.archived);
    const pick = document.createElement("button");
    pick.type = "button"; pick.className = "pick"; pick.textContent = patientLine(p) + (p.archived ? " (archived)" : "");
    pick.addEventListener("click", () => select(p));
    li.append(pick);
    const act = document.createElement("button");
    act.type = "button"; act.className = "small";
    if (p.archived) {
      act.textContent = "Restore"; act.classList.add("restore");
      act.addEventListener("click", () => restore(p));
    } else {
      act.textContent = "Archive"; act.classList.add("archive");
      act.setAttribute("aria-label", `Archive ${p.name}`);
      act.addEventListener("click", () => archive(p));
    }
    li.append(act);
    ul.append(li);
  }
  const active = patients.filter((p) => !p.archived);
  if ((patientId === null || !patients.some((p) => p.id === patientId)) && active.length) await select(active[0]);
}

$("show-archived").addEventListener("change", () => loadPatients().catch((e) => say(e.message)));

function confirmDialog(text, ok) {
  return new Promise((resolve) => {
    const d = $("confirm");
    $("confirm-text").textContent = text; $("confirm-ok").textContent = ok;
    d.addEventListener("close", () => resolve(d.returnValue === "ok"), { once: true });
    d.returnValue = "";
    d.show(); // not modal: the e-stop stays available while a confirmation is open
    $("confirm-cancel").focus();
  });
}

async function archive(p) {
  const ok = await confirmDialog(`Archive ${p.name}${p.record_number ? ` (record ${p.record_number})` : ""}? `
    + "They leave the patient list; their sessions are kept, and you can restore them.", "Archive");
  if (!ok) return;
  try {
    await api("POST", `/api/patients/${p.id}/archive`);
    if (patientId === p.id) patientId = null;
    await loadPatients();
    $("undo-text").textContent = `${p.name} archived.`;
    show("undo", true);
    $("undo-button").onclick = () => restore(p);
    clearTimeout(undoTimer);
    undoTimer = setTimeout(() => show("undo", false), 30000);
  } catch (e) { say(e.message); }
}

async function restore(p) {
  try {
    await api("POST", `/api/patients/${p.id}/restore`);
    show("undo", false); say(`${p.name} restored.`);
    await loadPatients();
  } catch (e) { say(`could not restore ${p.name}: ${e.message}`); }
}

async function select(p) {
  patientId = p.id;
  for (const el of $("patient-form").elements) if (el.name) el.value = p[el.name] ?? (el.type === "number" ? el.value : "");
  $("selected-patient").textContent = `for ${p.name}`;
  $("history-patient").textContent = `of ${p.name}`;
  for (const li of $("patients").children) li.classList.toggle("selected", Number(li.dataset.id) === p.id);
  setLimits();
  render();
  await loadHistory();
  await loadDesigns();
}

$("patient-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  try {
    const p = await api("POST", "/api/patients", formData(ev.target));
    say(`${p.name} saved.`); patientId = p.id; $("new-patient").open = false;
    await loadPatients(); await select(p);
  } catch (e) { say(e.message); }
});

$("update-patient").addEventListener("click", async () => {
  if (patientId === null) { say("Select a patient first."); return; }
  try {
    const p = await api("PUT", `/api/patients/${patientId}`, formData($("patient-form")));
    say(`${p.name} updated.`); await loadPatients(); setLimits();
  } catch (e) { say(e.message); }
});

async function loadDevices() {
  try {
    const list = await api("GET", "/api/devices");
    if (!Array.isArray(list) || !list.length) return;
    const sel = $("device-select"); sel.replaceChildren();
    for (const d of list) {
      const o = document.createElement("option"); o.value = d.name;
      o.textContent = d.simulated ? `${d.name} (simulated)` : d.name;
      sel.append(o);
    }
  } catch (e) { /* a server without the device list: the virtual device */ }
}

// ---------------------------------------------------------------- session

$("session-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  if (patientId === null) { say("Select a patient first."); return; }
  const body = formData(ev.target); body.patient_id = patientId;
  if (body.strides === null) delete body.strides;
  if (body.design_id === "") delete body.design_id; else body.design_id = Number(body.design_id);
  // Start-up takes a second or more (more on a busy machine): no second click meanwhile.
  startInFlight = true; say(""); render();
  const clicked = performance.now();
  try {
    await api("POST", "/api/sessions", body);
    // An e-stop pressed while this start was on its way may have reached the server before
    // it: stop the session it started, again (an e-stop is idempotent).
    if (estopSentAt > clicked) emergencyStop({ type: "repeat" });
  }
  catch (e) { say(`The session did not start: ${e.message}`); }
  finally { startInFlight = false; render(); }
});

for (const [id, path] of [["pause", "pause"], ["resume", "resume"], ["stop", "stop"]]) {
  $(id).addEventListener("click", async () => {
    try { await api("POST", `/api/sessions/live/${path}`); } catch (e) { say(e.message); }
  });
}

// The e-stop: straight to the server on the press (a pointer's down, as a hardware e-stop acts
// on the press; a key's Enter or Space through the click), nothing awaited before the request.
let estopSentAt = -Infinity;
function emergencyStop(ev) {
  if (ev.type === "pointerdown" && ev.button !== 0) return;
  const now = performance.now();
  if (ev.type === "click" && now - estopSentAt < 1000) return; // the click after its own press
  if (ev.type !== "repeat") {  // a repeat keeps the press's time (the latency is the press's)
    estopSentAt = now;
    // The press is the input event's own time: what the page took to run this handler
    // counts against the e-stop's budget too.
    live.estopClickEpoch = (performance.timeOrigin + Math.min(ev.timeStamp, now)) / 1000;
  }
  fetch("/api/sessions/live/estop", { method: "POST", credentials: "same-origin", headers: { "X-CSRF-Token": csrf || "" } })
    .then(async (r) => {
      const d = await r.json().catch(() => null);
      if (r.ok) { live.estopResponse = d; return; }
      say(r.status === 404 ? "No session is running." : `Emergency stop: ${clinical((d && d.detail) || r.statusText)}`);
    })
    .catch((e) => say(`Emergency stop not confirmed by the server (${e.message}): switch the device off.`));
}
$("estop").addEventListener("pointerdown", emergencyStop);
$("estop").addEventListener("click", emergencyStop);

// ------------------------------------------------------------- live feed

function connect(renewed = false) {
  if (source || (live.mode && live.mode !== "stream")) return;
  if (typeof EventSource === "undefined") { poll(); return; }
  let good = renewed; // a renewed stream that fails reconnects by itself, as the first did
  // The cursor (session and seq): the next stream resumes after the last sample drawn.
  const after = live.session_id == null ? "" : `&after=${live.session_id}:${live.seq}`;
  const es = new EventSource(`/api/sessions/live/stream?since=${live.seq}${after}`);
  source = es;
  es.onmessage = (ev) => {
    let d = null;
    try { d = JSON.parse(ev.data); } catch (e) { d = null; }
    if (!d || Array.isArray(d) || typeof d.state !== "string") { fallBack(); return; }
    good = true; live.mode = "stream";
    ingest(d);
  };
  // A stream's planned end: the next one now, not after the browser's reconnection delay
  // (which cost the live view a quarter of a second every 20 s).
  es.addEventListener("renew", () => { es.close(); source = null; live.renewals++; connect(true); });
  // EventSource reconnects by itself (Last-Event-ID: the server resumes after it); a server
  // without the stream answers an error at once: poll instead, one request at a time.
  // A stream the browser gave up on (an answer other than 200: it does not reconnect then)
  // is replaced by polling too, never left silent.
  es.onerror = () => { if (!good || es.readyState === EventSource.CLOSED) fallBack(); };
  function fallBack() { es.close(); source = null; if (live.mode !== "poll") poll(); }
}

async function poll() {
  live.mode = "poll";
  for (;;) {
    const t0 = performance.now();
    let d;
    try {
      const s = await api("GET", `/api/sessions/live?since=${live.seq}`);
      d = { ...s, samples: s.samples || [] };
      if (d.session_id !== live.session_id) d.samples = []; // new session: re-read from its start
    } catch (e) {
      if (e.status === 401) { say("Your login has expired: log in again."); live.mode = "logged out"; return; }
      d = { session_id: null, state: "idle", samples: [] };
    }
    const changed = d.session_id !== live.session_id;
    ingest(d);
    if (!changed) await new Promise((res) => setTimeout(res, Math.max(0, 40 - (performance.now() - t0))));
  }
}

function resetSession(d) {
  buffer = [];
  Object.assign(live, {
    session_id: d.session_id, patient_id: d.patient_id ?? null, seq: 0, seqs: [], received: 0,
    dups: 0, gaps: 0, n: 0, faults: [], estop: null, summary: null, outcome: null, t_s: 0,
  });
  gainsPlotFor(0);
  setLimits();
  banner("");
  show("summary", false);
}

function ingest(d) {
  live.messages++;
  if (d.session_id !== live.session_id) resetSession(d);
  const before = live.seq;
  for (const x of d.samples || []) {
    live.received++;
    if (x.seq <= live.seq) { live.dups++; continue; }
    if (live.seq > 0 && x.seq !== live.seq + 1) live.gaps += x.seq - live.seq - 1;
    live.seq = x.seq; live.seqs.push(x.seq);
    buffer.push(x);
  }
  if (buffer.length) {
    const last = buffer[buffer.length - 1];
    let i = 0;
    while (i < buffer.length && buffer[i].t_s < last.t_s - WINDOW_S) i++;
    if (i) buffer = buffer.slice(i);
    live.t_s = last.t_s;
  }
  live.n = buffer.length;
  const prev = live.state;
  live.state = d.state || "idle";
  live.outcome = d.outcome ?? null;
  if (d.patient_id !== undefined) live.patient_id = d.patient_id;
  if (Array.isArray(d.faults)) live.faults = d.faults;
  if (d.estop !== undefined) live.estop = d.estop;
  if (d.summary) live.summary = d.summary;
  if (Number.isFinite(d.t_s)) live.t_s = Math.max(live.t_s, d.t_s);
  if (live.seq !== before) scheduleDraw();
  if (prev !== live.state || d.outcome || live.seq !== before) render();
  if (live.state === "ended" && live.session_id > 0 && live.summaryShownFor !== live.session_id) {
    live.summaryShownFor = live.session_id;
    sessionEnded(live.session_id);
  }
}

function scheduleDraw() {
  if (drawPending) return;
  drawPending = true;
  requestAnimationFrame(() => {
    drawPending = false;
    live.updates++;
    if (isPhysio()) drawLive(); else drawPatient(buffer[buffer.length - 1]);
  });
}

// One place that turns the live state into words and enabled buttons.
function render() {
  if (!me) return;
  const s = live.state, starting = startInFlight && (s === "idle" || s === "ended");
  const shown = starting ? "starting" : s;
  const box = $("session-state");
  setAttr(box, "data-state", shown); setAttr(box, "data-outcome", live.outcome || "");
  const last = buffer[buffer.length - 1];
  const p = patients.find((x) => x.id === live.patient_id);
  let label, detail = "";
  if (isPhysio()) {
    label = { idle: "No session running", starting: "Starting…", running: "Running", paused: "Paused",
      stopping: "Stopping…", ended: `Ended: ${OUTCOME[live.outcome] || "—"}` }[shown] || shown;
    const bits = [];
    if (shown !== "idle" && !starting && live.session_id > 0) bits.push(`session ${live.session_id}`);
    if (p && shown !== "idle" && !starting) bits.push(p.name);
    if (last && !starting && shown !== "idle") {
      bits.push(`${fmt(last.t_s)} s`, `${last.strides} strides`);
      if (s !== "ended") bits.push(`${fmt(last.time_left_s, 0)} s left`);
    }
    detail = bits.join(" · ");
  } else {
    label = shown === "ended" ? (PATIENT_OUTCOME[live.outcome] || "Finished.") : PATIENT_WORDS[shown] || "";
  }
  setText($("state-label"), label);
  setText($("state-detail"), detail);
  if (isPhysio()) {
    const busy = startInFlight || ["starting", "running", "paused", "stopping"].includes(s);
    $("start").disabled = busy;
    setText($("start"), starting || s === "starting" ? "Starting…" : "Start");
    $("pause").disabled = s !== "running";
    $("resume").disabled = s !== "paused";
    $("stop").disabled = !["starting", "running", "paused"].includes(s);
    banner(faultText());
  } else {
    setText($("patient-status"), label);
    if (s === "ended") drawPatient(buffer[buffer.length - 1]);
  }
}

function faultText() {
  if (live.outcome === "estop" || (live.estop && live.state !== "idle")) {
    const f = live.faults.find((x) => /emergency/i.test(x.cause || ""));
    const at = f ? ` at ${fmt(f.t_s, 2)} s` : "";
    return `Emergency stop${at}: motors off.`;
  }
  if (live.faults.length && live.session_id > 0) {
    const f = live.faults[0];
    return `Safety stop at ${fmt(f.t_s, 2)} s: ${clinical(f.cause)}. Motors off.`;
  }
  if (live.outcome === "error") return "The session could not start: check the device.";
  return "";
}

// ----------------------------------------------------------------- plots

const plots = {};

function series(label, colour, dash, width = 2) {
  return { label, stroke: colour, width, dash, points: { show: false }, value: (u, v) => (v == null ? "—" : v.toFixed(1)) };
}

function plotOpts(el, yLabel, ser) {
  return {
    width: Math.max(260, el.clientWidth || 300), height: 220,
    // A session's first instants (or one sample) still get a readable window: at least 1 s of
    // time, and a flat trace a y range of ±1 around it.
    scales: {
      x: { time: false, range: (u, lo, hi) => (lo == null ? [0, WINDOW_S] : hi - lo < 1 ? [lo, lo + 1] : [lo, hi]) },
      y: { range: (u, lo, hi) => {
        if (lo == null) return [-1, 1];
        const pad = hi - lo > 1e-9 ? (hi - lo) * 0.05 : 1; // flat: ±1 around it
        return [lo - pad, hi + pad];
      } },
    },
    axes: [
      { label: "time (s)", grid: { show: true, stroke: "#e3e7ec" }, ticks: { show: true } },
      { label: yLabel, grid: { show: true, stroke: "#e3e7ec" }, ticks: { show: true }, size: 50 },
    ],
    series: [{ label: "t (s)", value: (u, v) => (v == null ? "—" : v.toFixed(2)) }, ...ser],
    legend: { show: true, live: false },
    cursor: { show: false },
  };
}

function makePlot(id, yLabel, ser, extra = {}) {
  const el = $(id);
  el.replaceChildren();
  // Empty, a plot still shows its axes and grid (0 to 10 s) rather than a blank area.
  const empty = extra.scales ? [[], ...ser.map(() => [])] : [[0, WINDOW_S], ...ser.map(() => [null, null])];
  plots[id] = new uPlot({ ...plotOpts(el, yLabel, ser), ...extra }, empty, el);
  if (watcher) { watcher.unobserve(el); watcher.observe(el); }
}

function angleSeries() {
  return [
    series("left measured", COLOUR.left, undefined, 2.5), series("left desired (dashed)", COLOUR.left, [6, 4], 1.5),
    series("right measured", COLOUR.right, undefined, 2.5), series("right desired (dashed)", COLOUR.right, [6, 4], 1.5),
    series("range-of-motion limit", COLOUR.limit, [2, 4], 1.5), series("range-of-motion limit", COLOUR.limit, [2, 4], 1.5),
  ];
}
function jointSeries() {
  return [series("left hip", COLOUR.left), series("left knee (dashed)", COLOUR.left, [6, 3]),
    series("right hip", COLOUR.right), series("right knee (dashed)", COLOUR.right, [6, 3])];
}

function makePlots() {
  if (plots["plot-hip"]) return;
  makePlot("plot-hip", "hip angle (°)", angleSeries());
  makePlot("plot-knee", "knee angle (°)", angleSeries());
  makePlot("plot-err", "error (°)", jointSeries());
  makePlot("plot-volt", "voltage (V)", jointSeries());
  const pts = { show: true, size: 8 };
  makePlot("plot-progress", "RMS error (°)", [{ ...series("hip", "#1f5fa8"), points: pts }, { ...series("knee", "#2c8a57", [6, 3]), points: pts }], {
    scales: { x: { time: false, range: (u, lo, hi) => [Math.floor(lo) - 0.5, Math.ceil(hi) + 0.5] } },
    axes: [{ label: "session", incrs: [1, 2, 5, 10, 20, 50, 100], grid: { show: true, stroke: "#e3e7ec" } },
      { label: "RMS error (°)", grid: { show: true, stroke: "#e3e7ec" }, size: 50 }],
  });
  $("gains-box").addEventListener("toggle", () => { resizePlots(); drawLive(); });
  let t = null;
  window.addEventListener("resize", () => { clearTimeout(t); t = setTimeout(resizePlots, 100); });
}

function resizePlots() {
  for (const [id, u] of Object.entries(plots)) {
    const w = Math.max(260, $(id).clientWidth || 300);
    if (Math.abs(u.width - w) > 2) u.setSize({ width: w, height: 220 });
  }
}

let gainsCount = 0;
function gainsPlotFor(n) {
  if (!isPhysio() || n === gainsCount) return;
  gainsCount = n;
  if (plots["plot-gains"]) { plots["plot-gains"].destroy(); delete plots["plot-gains"]; }
  if (!n) return;
  const palette = ["#1f5fa8", "#c2571a", "#2c8a57", "#7b3fa0", "#a86400", "#444"];
  makePlot("plot-gains", "gain", Array.from({ length: n }, (_, g) => series(`gain ${g + 1}`, palette[g % palette.length])));
}

function limits() {
  const p = patients.find((x) => x.id === (live.patient_id ?? patientId)) || patients.find((x) => x.id === patientId);
  return p ? { hip: [p.hip_min_deg, p.hip_max_deg], knee: [p.knee_min_deg, p.knee_max_deg] } : null;
}
function setLimits() { if (isPhysio() && buffer.length) drawLive(); }

// Only the plots on screen are redrawn (a tablet shows one or two at a time): the page's drawing
// shares the machine with the control loop.  A plot coming into view is drawn at once.
const onScreen = new Set();
const watcher = typeof IntersectionObserver === "undefined" ? null : new IntersectionObserver((entries) => {
  let more = false;
  for (const e of entries) {
    if (e.isIntersecting) { more = more || !onScreen.has(e.target.id); onScreen.add(e.target.id); }
    else onScreen.delete(e.target.id);
  }
  if (more && buffer.length) drawLive();
});
const drawn = (id) => !watcher || onScreen.has(id);
// Every plot at once (the browser tests' full-page screenshots, where nothing scrolls).
window.imracDrawAll = () => { const keep = [...onScreen]; for (const id of Object.keys(plots)) onScreen.add(id);
  drawLive(); onScreen.clear(); for (const id of keep) onScreen.add(id); };

function drawLive() {
  if (!plots["plot-hip"]) return;
  const t = buffer.map((x) => x.t_s);
  const col = (key, j, f = DEG) => buffer.map((x) => x[key][j] * f);
  const lim = limits();
  const flat = (v) => buffer.map(() => (Number.isFinite(v) ? v : null));
  for (const [id, l, r, rom] of [["plot-hip", 0, 2, lim && lim.hip], ["plot-knee", 1, 3, lim && lim.knee]]) {
    if (drawn(id)) plots[id].setData([t, col("measured_rad", l), col("desired_rad", l), col("measured_rad", r), col("desired_rad", r),
      flat(rom ? rom[0] : NaN), flat(rom ? rom[1] : NaN)]);
  }
  if (drawn("plot-err")) plots["plot-err"].setData([t, ...[0, 1, 2, 3].map((j) => buffer.map((x) => (x.desired_rad[j] - x.measured_rad[j]) * DEG))]);
  if (drawn("plot-volt")) plots["plot-volt"].setData([t, ...[0, 1, 2, 3].map((j) => col("voltage_v", j, 1))]);
  if (t.length === 1) { // one sample (a session stopped at its start): a 1 s window around it
    for (const id of ["plot-hip", "plot-knee", "plot-err", "plot-volt"]) {
      if (drawn(id)) plots[id].setScale("x", { min: t[0], max: t[0] + 1 });
    }
  }
  const last = buffer[buffer.length - 1];
  const ng = last && last.gains ? last.gains.length : 0;
  gainsPlotFor(ng);
  if (ng && $("gains-box").open && drawn("plot-gains")) plots["plot-gains"].setData([t, ...last.gains.map((_, g) => buffer.map((x) => x.gains[g]))]);
  const now = performance.now();
  if (last && now - lastCaption > 500) { lastCaption = now; captions(last, lim); }
}

function captions(x, lim) {
  const at = `at ${fmt(x.t_s)} s`;
  const ang = (name, l, r, rom) => `${name} angle ${at}: left ${fmtDeg(x.measured_rad[l])} (target ${fmtDeg(x.desired_rad[l])}), `
    + `right ${fmtDeg(x.measured_rad[r])} (target ${fmtDeg(x.desired_rad[r])})`
    + (rom ? `; range of motion ${fmt(rom[0], 0)}° to ${fmt(rom[1], 0)}°` : "");
  const per = (f, unit, d = 1) => JOINTS.map((j, i) => `${JOINT_WORDS[j]} ${fmt(f(i), d)}${unit}`).join(", ");
  const texts = {
    hip: ang("Hip", 0, 2, lim && lim.hip),
    knee: ang("Knee", 1, 3, lim && lim.knee),
    err: `Tracking error ${at}: ${per((i) => (x.desired_rad[i] - x.measured_rad[i]) * DEG, "°")}`,
    volt: `Motor voltage ${at}: ${per((i) => x.voltage_v[i], " V", 2)}`,
  };
  if (x.gains && x.gains.length) texts.gains = `Adaptive gains ${at}: ${x.gains.map((g) => g.toPrecision(3)).join(", ")}`;
  for (const [k, v] of Object.entries(texts)) { setText($(`cap-${k}`), v); setAttr($(`plot-${k}`), "aria-label", v); }
}

function drawPatient(last) {
  if (!last) return;
  setText($("strides"), String(last.strides));
  setText($("time-left"), live.state === "ended" ? "—" : fmt(last.time_left_s, 0));
  const c = $("stick"), g = c.getContext("2d");
  g.clearRect(0, 0, c.width, c.height);
  const hipX = 150, hipY = 50, L = 115;
  for (const [h, k, colour] of [[last.measured_rad[0], last.measured_rad[1], COLOUR.left], [last.measured_rad[2], last.measured_rad[3], COLOUR.right]]) {
    const kx = hipX + L * Math.sin(h), ky = hipY + L * Math.cos(h);
    const ax = kx + L * Math.sin(h - k), ay = ky + L * Math.cos(h - k);
    g.strokeStyle = colour; g.lineWidth = 10; g.lineCap = "round"; g.beginPath();
    g.moveTo(hipX, hipY); g.lineTo(kx, ky); g.lineTo(ax, ay); g.stroke();
  }
  setAttr(c, "aria-label", `Your legs: ${last.strides} strides done, ${fmt(last.time_left_s, 0)} seconds left`);
}

// -------------------------------------------------------- summary, history

async function sessionEnded(id) {
  await loadHistory().catch(() => null);
  if (!isPhysio()) return;
  let s = live.summary;
  if (!s) {
    try { s = await api("GET", `/api/sessions/${id}/summary`); }
    catch (e) { s = fallbackSummary(id); }
  }
  if (live.session_id === id) showSummary(s);
}

let historyRows = [];
function fallbackSummary(id) {
  // A server without the summary endpoint: what the history row and the live feed know.
  const r = historyRows.find((x) => x.id === id) || {};
  const last = buffer[buffer.length - 1];
  return { id, outcome: live.outcome, duration_s: r.duration_s ?? (last ? last.t_s : NaN),
    strides: r.strides ?? (last ? last.strides : NaN), samples: r.samples, rms_deg: null,
    rms_joint_type: r.tracking || null, faults: live.faults };
}

function showSummary(s) {
  const dl = $("summary-list"); dl.replaceChildren();
  const add = (k, v) => { const dt = document.createElement("dt"), dd = document.createElement("dd"); dt.textContent = k; dd.textContent = v; dl.append(dt, dd); };
  add("Session", String(s.id ?? live.session_id));
  add("Outcome", OUTCOME[s.outcome || live.outcome] || "—");
  add("Duration", fmtDuration(s.duration_s));
  add("Strides", Number.isFinite(s.strides) ? String(s.strides) : "—");
  if (s.rms_deg) {
    for (const j of JOINTS) add(`RMS error, ${JOINT_WORDS[j]}`, `${fmt(s.rms_deg[j], 2)}°`);
  } else if (s.rms_joint_type && s.rms_joint_type.hip) {
    add("RMS error, hip", `${fmt(s.rms_joint_type.hip.rms * DEG, 2)}°`);
    add("RMS error, knee", `${fmt(s.rms_joint_type.knee.rms * DEG, 2)}°`);
  } else {
    add("RMS error", "too short for tracking figures");
  }
  const faults = s.faults || [];
  add("Faults", faults.length ? faults.map((f) => `${fmt(f.t_s, 2)} s: ${clinical(f.cause)}`).join("; ") : "none");
  show("summary", true);
}

function rowRms(r, j) {
  return r.tracking && r.tracking[j] && Number.isFinite(r.tracking[j].rms) ? fmt(r.tracking[j].rms * DEG, 2) : "—";
}

async function loadHistory() {
  if (!me) return;
  const physio = isPhysio();
  if (physio && patientId === null) return;
  const rows = await api("GET", `/api/sessions${physio ? `?patient_id=${patientId}` : ""}`);
  historyRows = rows;
  const tb = (physio ? $("history") : $("my-history")).querySelector("tbody");
  tb.replaceChildren();
  const xs = [], hip = [], knee = [];
  for (const r of rows) {
    const tr = document.createElement("tr");
    const outcome = r.outcome || r.final_state;
    const cells = physio
      ? [r.id, fmtDate(r.started_at), r.controller, OUTCOME[outcome] || outcome || "—", fmtDuration(r.duration_s),
        r.strides ?? "—", rowRms(r, "hip"), rowRms(r, "knee")]
      : [fmtDate(r.started_at), r.status || (PATIENT_OUTCOME[outcome] || "—").replace(/ Your therapist.*$/, ""),
        fmtDuration(r.duration_s), r.strides ?? "—"];
    for (const v of cells) { const td = document.createElement("td"); td.textContent = String(v); tr.append(td); }
    if (physio) {
      if (!r.tracking && r.metrics_note) tr.cells[6].title = tr.cells[7].title = r.metrics_note;
      const td = document.createElement("td");
      for (const f of ["csv", "parquet"]) {
        const a = document.createElement("a"); a.href = `/api/sessions/${r.id}/export.${f}`;
        a.textContent = f === "csv" ? "CSV" : "Parquet"; td.append(a, " ");
      }
      tr.append(td);
      tr.className = "session-row"; tr.tabIndex = 0;
      tr.title = "show this session in the plots";
      tr.addEventListener("click", () => showPast(r.id));
      tr.addEventListener("keydown", (ev) => { if (ev.key === "Enter") showPast(r.id); });
      if (r.tracking && r.tracking.hip) { xs.push(r.id); hip.push(r.tracking.hip.rms * DEG); knee.push(r.tracking.knee ? r.tracking.knee.rms * DEG : null); }
    }
    tb.append(tr);
  }
  if (physio && plots["plot-progress"]) {
    $("plot-progress").classList.toggle("hidden", !xs.length);
    plots["plot-progress"].setData([xs, hip, knee]);
    if (xs.length) resizePlots();
    const txt = xs.length ? `Tracking error per session (RMS): ${xs.map((x, i) => `session ${x}: hip ${fmt(hip[i], 2)}°, knee ${fmt(knee[i], 2)}°`).join("; ")}`
      : "Tracking error per session (RMS, °): no sessions with tracking figures yet";
    $("cap-progress").textContent = txt; $("plot-progress").setAttribute("aria-label", txt);
  }
}

async function showPast(id) {
  // A past session in the live plots (every 40th sample: 25 Hz) while nothing is live.
  if (["starting", "running", "paused", "stopping"].includes(live.state)) { say("A session is live: the plots show it."); return; }
  const d = await api("GET", `/api/sessions/${id}/samples?every=40`);
  const c = d.columns, idx = (name) => c.indexOf(name);
  buffer = d.rows.map((row) => ({
    t_s: row[idx("t_s")],
    desired_rad: JOINTS.map((j) => row[idx(`desired_${j}_rad`)] ?? NaN),
    measured_rad: JOINTS.map((j) => row[idx(`measured_${j}_rad`)] ?? NaN),
    voltage_v: JOINTS.map((j) => row[idx(`voltage_${j}_v`)] ?? NaN),
    gains: c.filter((n) => n.startsWith("gain_")).map((n) => row[idx(n)] ?? NaN),
  }));
  say(`Session ${id} shown in the plots (${d.rows.length} points).`);
  drawLive();
}

// ------------------------------------------------------- engineering tools

// How a design differs from the one before it: each gain's change in per cent, and the pole
// radius' change (the server computes them: /api/patients/{id}/designs, "compared").
function compared(c) {
  if (!c) return "first design";
  const parts = [];
  for (const [j, v] of Object.entries(c.joints)) {
    const g = Object.entries(v.gains).filter(([, x]) => x !== null)
      .map(([k, x]) => `${k} ${x >= 0 ? "+" : ""}${(100 * x).toFixed(0)} %`).join(", ");
    const z = v.pole_radius === null ? "" : `, |z| ${v.pole_radius >= 0 ? "+" : ""}${v.pole_radius.toFixed(4)}`;
    parts.push(`${j}: ${g}${z}`);
  }
  return `vs #${c.previous_id}: ${parts.join("; ")}`;
}

function fmtGains(g) { return Object.entries(g).map(([k, v]) => `${k} ${Number(v).toPrecision(4)}`).join(", "); }

async function loadDesigns() {
  if (patientId === null) return;
  const list = await api("GET", `/api/patients/${patientId}/designs`);
  const body = $("design-list").querySelector("tbody");
  body.replaceChildren();
  const sel = $("design-select");
  for (const o of [...sel.options]) if (o.value) o.remove();
  for (const d of list) {
    const tr = document.createElement("tr");
    const zmax = Math.max(d.joints.hip.pole_radius ?? NaN, d.joints.knee.pole_radius ?? NaN);
    const pm = Math.min(d.joints.hip.phase_margin_deg ?? NaN, d.joints.knee.phase_margin_deg ?? NaN);
    const pv = d.provenance;
    const adapt = pv.adaptation_c === null || pv.adaptation_c === undefined ? "—"
      : `c = ${pv.adaptation_c}${pv.adaptation_helps ? "" : " (no gain over fixed)"}`;
    const cells = [d.id, d.name || "—", d.law, fmtGains(d.joints.hip.gains), fmtGains(d.joints.knee.gains),
      Number.isFinite(zmax) ? zmax.toFixed(4) : "—", Number.isFinite(pm) ? pm.toFixed(1) : "—", adapt,
      `${pv.method || "file"}, seed ${pv.seed ?? "—"}, ${pv.date || ""}, imrac ${pv.imrac_version || "?"}, models ${d.models_digest}, ${d.rate_hz} Hz`
        + (pv.body ? `, for ${pv.body.body_mass_kg} kg, thigh ${pv.body.thigh_length_m} m, shank ${pv.body.shank_length_m} m` : ""),
      compared(d.compared)];
    for (const c of cells) { const td = document.createElement("td"); td.textContent = String(c); tr.append(td); }
    const td = document.createElement("td"); const a = document.createElement("a");
    a.href = `/api/designs/${d.id}/file`; a.textContent = "download"; td.append(a); tr.append(td);
    body.append(tr);
    const o = document.createElement("option"); o.value = String(d.id);
    o.textContent = `#${d.id} ${d.name || d.law}`; sel.append(o);
  }
  $("designs-patient").textContent = list.length ? `(${list.length})` : "";
}

$("design-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  if (patientId === null) { say("Select a patient first."); return; }
  const f = formData(ev.target), s = formData($("session-form"));
  const body = { name: f.name, method: f.method, seed: f.seed ?? 0, stride_s: s.stride_s, amplitude_pct: s.amplitude_pct };
  $("design-start").disabled = true;
  try {
    const r = await api("POST", `/api/patients/${patientId}/designs`, body);
    for (;;) {
      await new Promise((res) => setTimeout(res, 1000));
      const j = await api("GET", `/api/jobs/${r.job_id}`);
      $("design-progress").textContent = j.message || "designing…";
      if (j.status !== "running") { $("design-progress").textContent = j.status === "done" ? "designed" : `failed: ${j.error}`; break; }
    }
    await loadDesigns();
  } catch (e) { say(e.message); }
  finally { $("design-start").disabled = false; }
});

$("design-upload").addEventListener("change", async (ev) => {
  const file = ev.target.files[0];
  if (!file || patientId === null) return;
  try {
    const controller = JSON.parse(await file.text());
    await api("POST", `/api/patients/${patientId}/designs/upload`, { controller, name: file.name });
    say(`Stored ${file.name}.`); await loadDesigns();
  } catch (e) { say(`Controller file: ${e.message}`); }
  ev.target.value = "";
});

function watchJob(jobId, bar, text, result, done) {
  const timer = setInterval(async () => {
    let j;
    try { j = await api("GET", `/api/jobs/${jobId}`); } catch (e) { clearInterval(timer); say(e.message); return; }
    $(bar).max = j.total || 1; $(bar).value = j.total ? j.done : 0;
    $(text).textContent = j.total ? `${j.done}/${j.total}` : (j.status === "running" ? `${j.done} …` : "");
    if (j.status !== "running") { clearInterval(timer); $(result).textContent = j.status === "done" ? done(j.result) : `error: ${j.error}`; }
  }, 200);
}

$("tune-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  try {
    const job = await api("POST", "/api/tune", formData(ev.target));
    $("tune-result").textContent = "";
    watchJob(job.job_id, "tune-bar", "tune-progress", "tune-result", (r) =>
      `gains: ${Object.entries(r.gains).map(([k, v]) => `${k} = ${v.toFixed(4)}`).join(", ")}; objective ${r.objective.toPrecision(4)}`);
  } catch (e) { say(e.message); }
});

$("campaign-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  try {
    const job = await api("POST", "/api/campaign", formData(ev.target));
    $("campaign-result").textContent = "";
    watchJob(job.job_id, "campaign-bar", "campaign-progress", "campaign-result", (r) =>
      Object.entries(r.summary).map(([c, js]) => `${c}: hip RMS p50 ${(js.hip.rms_p50 * DEG).toFixed(2)}°, knee ${(js.knee.rms_p50 * DEG).toFixed(2)}°, diverged ${(100 * js.hip.diverged).toFixed(0)}%`).join("; "));
  } catch (e) { say(e.message); }
});

(async () => { try { await enter(await api("GET", "/api/me")); } catch (e) { /* not logged in */ } })();
