"use strict";
// imrac clinician / patient interface. Angles arrive in rad (SI inside); shown in degrees.
const DEG = 180 / Math.PI;
let csrf = null, me = null, patientId = null, seq = 0, polling = null, buffer = [];

const $ = (id) => document.getElementById(id);
function show(id, on) { $(id).classList.toggle("hidden", !on); }
function say(text) { const m = $("message"); m.textContent = text; show("message", !!text); }
function fault(text) { const f = $("fault"); f.textContent = text; show("fault", !!text); }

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
    throw new Error(detail || `${r.status} ${r.statusText}`);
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

async function enter(user) {
  me = user; csrf = user.csrf;
  $("who").textContent = `${user.username} (${user.role})`;
  show("login-view", false); show("logout", true); show("estop-bar", true);
  if (user.role === "physiotherapist") { show("physio-view", true); await loadPatients(); }
  else { show("patient-view", true); patientId = user.patient_id; await loadHistory("my-history"); }
  startPolling();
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

async function loadPatients() {
  const list = await api("GET", "/api/patients");
  const ul = $("patients"); ul.innerHTML = "";
  for (const p of list) {
    const li = document.createElement("li");
    li.textContent = `${p.name} (#${p.id}) `;
    li.dataset.id = p.id;
    if (p.id === patientId) li.classList.add("selected");
    li.addEventListener("click", () => select(p));
    const arch = document.createElement("button");
    arch.textContent = "archive"; arch.className = "archive";
    arch.addEventListener("click", async (ev) => {
      ev.stopPropagation();
      try { await api("POST", `/api/patients/${p.id}/archive`); await loadPatients(); } catch (e) { say(e.message); }
    });
    li.appendChild(arch);
    ul.appendChild(li);
  }
  if (patientId === null && list.length) select(list[0]);
}

async function select(p) {
  patientId = p.id;
  for (const el of $("patient-form").elements) if (el.name && p[el.name] !== undefined) el.value = p[el.name];
  $("selected-patient").textContent = `for ${p.name}`;
  $("history-patient").textContent = `of ${p.name}`;
  for (const li of $("patients").children) li.classList.toggle("selected", Number(li.dataset.id) === p.id);
  await loadHistory("history");
  await loadDesigns();
}

function fmtGains(g) { return Object.entries(g).map(([k, v]) => `${k} ${Number(v).toPrecision(4)}`).join(", "); }

async function loadDesigns() {
  if (patientId === null || !$("design-list")) return;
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
      `${pv.method || "file"}, seed ${pv.seed ?? "—"}, ${pv.date || ""}, imrac ${pv.imrac_version || "?"}, models ${d.models_digest}, ${d.rate_hz} Hz`];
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
  if (patientId === null) { say("select a patient first"); return; }
  const f = formData(ev.target), s = formData($("session-form"));
  const body = { name: f.name, method: f.method, seed: f.seed ?? 0, stride_s: s.stride_s,
    amplitude_pct: s.amplitude_pct };
  $("design-start").disabled = true;
  try {
    const r = await api("POST", `/api/patients/${patientId}/designs`, body);
    for (;;) {
      await new Promise((res) => setTimeout(res, 1000));
      const j = await api("GET", `/api/jobs/${r.job_id}`);
      $("design-progress").textContent = j.message || "designing…";
      if (j.status !== "running") {
        $("design-progress").textContent = j.status === "done" ? "designed" : `failed: ${j.error}`;
        break;
      }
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
    say(`stored ${file.name}`); await loadDesigns();
  } catch (e) { say(`controller file: ${e.message}`); }
  ev.target.value = "";
});

$("patient-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  try {
    const p = await api("POST", "/api/patients", formData(ev.target));
    say(`saved ${p.name}`); patientId = p.id; await loadPatients(); await select(p);
  } catch (e) { say(e.message); }
});

$("update-patient").addEventListener("click", async () => {
  if (patientId === null) { say("select a patient first"); return; }
  try {
    const p = await api("PUT", `/api/patients/${patientId}`, formData($("patient-form")));
    say(`updated ${p.name}`); await loadPatients();
  } catch (e) { say(e.message); }
});

$("session-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  if (patientId === null) { say("select a patient first"); return; }
  const body = formData(ev.target); body.patient_id = patientId;
  if (body.strides === null) delete body.strides;
  if (body.design_id === "") delete body.design_id; else body.design_id = Number(body.design_id);
  // Start-up takes a second or two (more on a busy machine): say so, and no second click.
  const start = $("start");
  start.disabled = true; say("starting the session…");
  try {
    const r = await api("POST", "/api/sessions", body);
    buffer = []; seq = 0; fault("");
    const took = typeof r.startup_s === "number" ? ` (started in ${r.startup_s.toFixed(1)} s)` : "";
    say(`session ${r.session_id} running${took}`);
  } catch (e) { say(e.message); }
  finally { start.disabled = false; }
});

for (const [id, path] of [["pause", "pause"], ["resume", "resume"], ["stop", "stop"]]) {
  $(id).addEventListener("click", async () => {
    try { const r = await api("POST", `/api/sessions/live/${path}`); say(`session ${r.session_id}: ${r.status}`); }
    catch (e) { say(e.message); }
  });
}
async function emergency() {
  try { const r = await api("POST", "/api/sessions/live/estop"); fault(`EMERGENCY STOP (session ${r.session_id})`); }
  catch (e) { say(e.message); }
}
$("estop").addEventListener("click", emergency);
$("patient-stop").addEventListener("click", emergency);

function startPolling() {
  if (polling) return;
  polling = setInterval(poll, 50); // 20 Hz
}

async function poll() {
  let s;
  try { s = await api("GET", `/api/sessions/live?since=${seq}`); } catch (e) { return; }
  for (const x of s.samples) { buffer.push(x); seq = x.seq; }
  if (buffer.length > 500) buffer = buffer.slice(-500);
  const last = buffer[buffer.length - 1];
  $("status") && ($("status").textContent = s.running ? `running, t = ${last ? last.t_s.toFixed(1) : 0} s` : `ended: ${s.final_state || s.error || "—"}`);
  if (s.faults && s.faults.length) fault(`FAULT at ${s.faults[0].t_s.toFixed(3)} s: ${s.faults[0].cause}`);
  if (me && me.role === "physiotherapist") drawLive(); else drawPatient(last);
  if (!s.running && s.final_state && !s.reported) {
    s.reported = true;
    if (me && me.role === "physiotherapist" && patientId !== null) loadHistory("history");
  }
  window.imracLive = { seq, n: buffer.length, running: s.running, final_state: s.final_state, last };
}

function plot(canvas, series, opts = {}) {
  const c = $(canvas), g = c.getContext("2d");
  g.clearRect(0, 0, c.width, c.height);
  const all = series.flatMap((s) => s.y).filter((v) => Number.isFinite(v));
  if (!all.length) return;
  let lo = Math.min(...all), hi = Math.max(...all);
  if (hi - lo < 1e-9) { lo -= 1; hi += 1; }
  const n = Math.max(...series.map((s) => s.y.length));
  const X = (i) => 30 + (i / Math.max(n - 1, 1)) * (c.width - 40);
  const Y = (v) => c.height - 10 - ((v - lo) / (hi - lo)) * (c.height - 20);
  g.fillStyle = "#444"; g.font = "10px sans-serif";
  g.fillText(hi.toFixed(1), 0, 12); g.fillText(lo.toFixed(1), 0, c.height - 4);
  const colours = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e"];
  series.forEach((s, k) => {
    g.strokeStyle = colours[k % colours.length]; g.setLineDash(s.dash ? [4, 3] : []);
    g.beginPath();
    s.y.forEach((v, i) => { if (i === 0) g.moveTo(X(i), Y(v)); else g.lineTo(X(i), Y(v)); });
    g.stroke();
  });
  g.setLineDash([]);
}

function drawLive() {
  const col = (key, j, f = DEG) => buffer.map((x) => x[key][j] * f);
  plot("plot-hip", [{ y: col("desired_rad", 0), dash: true }, { y: col("measured_rad", 0) },
                    { y: col("desired_rad", 2), dash: true }, { y: col("measured_rad", 2) }]);
  plot("plot-knee", [{ y: col("desired_rad", 1), dash: true }, { y: col("measured_rad", 1) },
                     { y: col("desired_rad", 3), dash: true }, { y: col("measured_rad", 3) }]);
  plot("plot-volt", [0, 1, 2, 3].map((j) => ({ y: col("voltage_v", j, 1) })));
  plot("plot-err", [0, 1, 2, 3].map((j) => ({ y: buffer.map((x) => (x.desired_rad[j] - x.measured_rad[j]) * DEG) })));
  const last = buffer[buffer.length - 1];
  if (last && last.gains.length) {
    $("gains").textContent = last.gains.map((v) => v.toFixed(3)).join(", ");
    plot("plot-gains", last.gains.map((_, g) => ({ y: buffer.map((x) => x.gains[g]) })));
  }
}

function drawPatient(last) {
  if (!last) return;
  $("strides").textContent = last.strides;
  $("time-left").textContent = last.time_left_s.toFixed(0);
  const c = $("stick"), g = c.getContext("2d");
  g.clearRect(0, 0, c.width, c.height);
  const hipX = 150, hipY = 60, L = 110;
  for (const [h, k, colour] of [[last.measured_rad[0], last.measured_rad[1], "#1f77b4"], [last.measured_rad[2], last.measured_rad[3], "#d62728"]]) {
    const kx = hipX + L * Math.sin(h), ky = hipY + L * Math.cos(h);
    const ax = kx + L * Math.sin(h - k), ay = ky + L * Math.cos(h - k);
    g.strokeStyle = colour; g.lineWidth = 8; g.beginPath();
    g.moveTo(hipX, hipY); g.lineTo(kx, ky); g.lineTo(ax, ay); g.stroke();
  }
}

async function loadHistory(table) {
  const rows = await api("GET", `/api/sessions${me.role === "physiotherapist" ? `?patient_id=${patientId}` : ""}`);
  const tb = $(table).querySelector("tbody"); tb.innerHTML = "";
  const progress = [];
  for (const r of rows) {
    const tr = document.createElement("tr");
    const rms = (j) => (r.tracking && r.tracking[j] && Number.isFinite(r.tracking[j].rms)) ? (r.tracking[j].rms * DEG).toFixed(2) : "—";
    const cells = me.role === "physiotherapist"
      ? [r.id, r.controller, r.final_state, rms("hip"), rms("knee")]
      : [r.id, r.final_state, rms("hip"), rms("knee")];
    for (const v of cells) { const td = document.createElement("td"); td.textContent = v; tr.appendChild(td); }
    if (me.role === "physiotherapist") {
      const td = document.createElement("td");
      td.innerHTML = `<a href="/api/sessions/${r.id}/export.csv">CSV</a> <a href="/api/sessions/${r.id}/export.parquet">Parquet</a>`;
      tr.appendChild(td);
    }
    tr.className = "session-row";
    tr.title = "show this session in the plots";
    tr.addEventListener("click", () => showPast(r.id));
    tb.appendChild(tr);
    if (r.tracking && r.tracking.hip) progress.push(r.tracking.hip.rms * DEG);
  }
  if ($("plot-progress") && progress.length) plot("plot-progress", [{ y: progress }]);
}

$("tune-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  let job;
  try { job = await api("POST", "/api/tune", formData(ev.target)); } catch (e) { say(e.message); return; }
  $("tune-result").textContent = "";
  const timer = setInterval(async () => {
    let j;
    try { j = await api("GET", `/api/jobs/${job.job_id}`); } catch (e) { clearInterval(timer); say(e.message); return; }
    $("tune-bar").max = j.total || 1; $("tune-bar").value = j.total ? j.done : 0;
    $("tune-progress").textContent = j.total ? `${j.done}/${j.total}` : (j.status === "running" ? `${j.done} …` : "");
    if (j.status !== "running") {
      clearInterval(timer);
      $("tune-result").textContent = j.status === "done"
        ? `gains: ${Object.entries(j.result.gains).map(([k, v]) => `${k} = ${v.toFixed(4)}`).join(", ")}; objective ${j.result.objective.toPrecision(4)}`
        : `error: ${j.error}`;
    }
  }, 200);
});

function watchJob(jobId, bar, text, result, done) {
  const timer = setInterval(async () => {
    let j;
    try { j = await api("GET", `/api/jobs/${jobId}`); } catch (e) { clearInterval(timer); say(e.message); return; }
    $(bar).max = j.total || 1; $(bar).value = j.total ? j.done : 0;
    $(text).textContent = j.total ? `${j.done}/${j.total}` : (j.status === "running" ? `${j.done} …` : "");
    if (j.status !== "running") {
      clearInterval(timer);
      $(result).textContent = j.status === "done" ? done(j.result) : `error: ${j.error}`;
    }
  }, 200);
}

$("campaign-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  try {
    const job = await api("POST", "/api/campaign", formData(ev.target));
    $("campaign-result").textContent = "";
    watchJob(job.job_id, "campaign-bar", "campaign-progress", "campaign-result", (r) =>
      Object.entries(r.summary).map(([c, js]) => `${c}: hip RMS p50 ${(js.hip.rms_p50 * DEG).toFixed(2)}°, knee ${(js.knee.rms_p50 * DEG).toFixed(2)}°, diverged ${(100 * js.hip.diverged).toFixed(0)}%`).join("; "));
  } catch (e) { say(e.message); }
});

async function showPast(id) {
  // A past session in the same plots as the live one (every 40th sample: 25 Hz).
  const d = await api("GET", `/api/sessions/${id}/samples?every=40`);
  const c = d.columns, idx = (name) => c.indexOf(name);
  const J = ["left_hip", "left_knee", "right_hip", "right_knee"];
  buffer = d.rows.map((row) => ({
    desired_rad: J.map((j) => row[idx(`desired_${j}_rad`)] ?? NaN),
    measured_rad: J.map((j) => row[idx(`measured_${j}_rad`)] ?? NaN),
    voltage_v: J.map((j) => row[idx(`voltage_${j}_v`)] ?? NaN),
    gains: c.filter((n) => n.startsWith("gain_")).map((n) => row[idx(n)] ?? NaN),
  }));
  say(`session ${id}: ${d.rows.length} samples shown`);
  drawLive();
}

(async () => { try { await enter(await api("GET", "/api/me")); } catch (e) { /* not logged in */ } })();
