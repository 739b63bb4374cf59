// The operator interface page: live data from the WebSocket /ws, commands
// as POST /api/command (docs/ui.md). Every command is checked by the server;
// its answer (accepted, or the reason it was refused) is shown on the page.
"use strict";

const $ = id => document.getElementById(id);
const WINDOW_MS = 10000;       // the Graphics panel's time window
const KEEP = 6000;             // samples kept per stream
const LIMIT_MARGIN = 0.1;      // rad: the limit warning's margin
const SW_PARAMS = ["centre", "amplitude", "frequency", "phase"];
const UNITS = { centre: "rad", amplitude: "rad", frequency: "Hz", phase: "rad" };
const IMP_AXIS_PARAMS = ["m", "b", "k"];
const IMP_UNITS = { m: "kg", b: "kg/s", k: "N/m" };
const IMP_AXES = ["x", "y", "z"];
const IMP_ADAPT = ["threshold_N", "b_raise", "b_hold", "decay_s", "release_N", "release_s"];

const ui = {
  info: null, last: null, plant: [], state: [], samples: 0, events: 0,
  editing: new Set(), homingJoint: null, impedance: null, lastBeep: 0, audio: null,
  hand: [0, 0, 0, 0, 0, 0], dirtyPlots: true, forceKey: null,
};

// ---------------------------------------------------------------- commands

async function command(msg, where) {
  let reply;
  try {
    const r = await fetch("/api/command", {
      method: "POST", headers: { "Content-Type": "application/json" },
      body: JSON.stringify(msg), credentials: "same-origin",
    });
    reply = await r.json();
  } catch (e) {
    reply = { ok: false, error: "no answer from the server (" + e + ")" };
  }
  const text = reply.ok ? msg.action + ": accepted" : reply.error;
  show(text, reply.ok);
  if (where) { where.textContent = text; where.className = "small " + (reply.ok ? "" : "bad"); }
  return reply;
}

function show(text, ok) {
  const m = $("message");
  m.textContent = text;
  m.className = "message " + (ok ? "ok" : "error");
}

// ---------------------------------------------------------------- panels

function buildSinewave() {
  const body = $("sinewave").querySelector("tbody");
  const lo = ui.info.joint_min, hi = ui.info.joint_max;
  for (const p of SW_PARAMS) {
    const tr = document.createElement("tr");
    tr.innerHTML = `<th>${p} (${UNITS[p]})</th>`;
    for (let j = 0; j < 3; j++) {
      let min, max, step;
      if (p === "centre") { min = lo[j]; max = hi[j]; step = 0.005; }
      else if (p === "amplitude") { min = 0; max = (hi[j] - lo[j]) / 2; step = 0.005; }
      else if (p === "frequency") { min = 0; max = 2; step = 0.01; }
      else { min = -Math.PI; max = Math.PI; step = 0.01; }
      const td = document.createElement("td");
      td.className = "sw-cell";
      td.innerHTML = `<input type="range" id="sw-${p}-${j + 1}" min="${min}" max="${max}" step="${step}" value="0">` +
        `<input type="number" id="sw-${p}-${j + 1}-num" step="${step}" value="0">`;
      tr.appendChild(td);
    }
    body.appendChild(tr);
  }
  for (const p of SW_PARAMS) {
    for (let j = 1; j <= 3; j++) {
      const r = $(`sw-${p}-${j}`), n = $(`sw-${p}-${j}-num`);
      for (const el of [r, n]) {
        el.addEventListener("focus", () => ui.editing.add(p));
        el.addEventListener("blur", () => ui.editing.delete(p));
      }
      r.addEventListener("input", () => { n.value = r.value; ui.editing.add(p); });
      r.addEventListener("change", () => { n.value = r.value; sendSinewave(p); });
      n.addEventListener("change", () => { r.value = n.value; sendSinewave(p); });
    }
  }
}

function swValues(p) {
  return [1, 2, 3].map(j => Number($(`sw-${p}-${j}-num`).value));
}

async function sendSinewave(p) {
  ui.editing.add(p);
  const running = ui.last && ui.last.cpu1 && ui.last.cpu1.planner === "sinewave";
  const params = running ? { [p]: swValues(p) } : Object.fromEntries(SW_PARAMS.map(k => [k, swValues(k)]));
  const reply = await command({ action: "sinewave", params }, $("sw-message"));
  ui.editing.delete(p);
  if (!reply.ok) refreshSinewave(true);
}

function refreshSinewave(force) {
  const st = ui.last && ui.last.cpu1;
  if (!st) return;
  const running = st.planner === "sinewave";
  const q = (ui.last.state && ui.last.state.q) || [0, 0, 0];
  for (const p of SW_PARAMS) {
    if (ui.editing.has(p) && !force) continue;
    for (let j = 1; j <= 3; j++) {
      const n = $(`sw-${p}-${j}-num`), r = $(`sw-${p}-${j}`);
      if (document.activeElement === n || document.activeElement === r) continue;
      let v;
      if (running) v = st.params[p][j - 1];
      else if (p === "centre") v = q[j - 1];
      else continue;
      n.value = Number(v).toFixed(4); r.value = v;
    }
  }
  if (document.activeElement !== $("sw-period") && st.period_ms) $("sw-period").value = st.period_ms;
}

function buildBits() {
  const inputs = $("inputs");
  for (const name of ui.info.inputs) {
    const b = document.createElement("button");
    b.className = "bit"; b.id = "in-" + name; b.textContent = name;
    b.title = "toggle the binary input";
    b.addEventListener("click", () => {
      const on = !(ui.last && ui.last.inputs && ui.last.inputs[name]);
      command({ action: "input", name, level: on });
    });
    inputs.appendChild(b);
  }
  const outputs = $("outputs");
  for (const name of ui.info.outputs) {
    const s = document.createElement("span");
    s.className = "bit"; s.id = "out-" + name; s.textContent = name;
    outputs.appendChild(s);
  }
}

function buildSelects() {
  const f = $("file-select");
  f.innerHTML = "";
  for (const name of ui.info.setpoint_files) {
    const o = document.createElement("option"); o.textContent = name; f.appendChild(o);
  }
  if (!ui.info.setpoint_files.length) $("file-status").textContent = "no setpoint files in the folder served";
  const s = $("scenario-select");
  for (const sc of ui.info.scenarios) {
    const o = document.createElement("option");
    o.value = sc.name; o.textContent = sc.name + (sc.live ? "" : " (needs its own run)");
    s.appendChild(o);
  }
  const describe = () => {
    const sc = ui.info.scenarios.find(x => x.name === s.value);
    $("scenario-info").textContent = sc ? sc.description + ". Expected: " + sc.expected : "";
  };
  s.addEventListener("change", describe);
  describe();
}

function buildController() {
  const sel = $("law-select");
  for (const name of ui.info.laws) {
    const o = document.createElement("option"); o.value = name; o.textContent = name; sel.appendChild(o);
  }
  const axes = $("imp-axes").querySelector("tbody");
  for (const p of IMP_AXIS_PARAMS) {
    const tr = document.createElement("tr");
    tr.innerHTML = `<th>${p} (${IMP_UNITS[p]})</th>` +
      IMP_AXES.map(a => `<td><input type="number" id="imp-${p}-${a}"></td>`).join("");
    axes.appendChild(tr);
  }
  const adapt = $("imp-adapt").querySelector("tbody");
  for (const name of IMP_ADAPT) {
    const tr = document.createElement("tr");
    tr.innerHTML = `<th>${name}</th><td><input type="number" id="imp-${name}"></td>`;
    adapt.appendChild(tr);
  }
  for (const el of $("p-impedance").querySelectorAll("input"))
    el.addEventListener(el.type === "checkbox" ? "change" : "input", () => { el.dataset.dirty = "1"; });
}

// the impedance parameters the page changed (NAME: value, as CPU_2 takes them)
function impedanceChanges() {
  const num = el => el.value === "" ? NaN : Number(el.value);
  const params = {};
  for (const p of IMP_AXIS_PARAMS)
    IMP_AXES.forEach(a => { const el = $(`imp-${p}-${a}`); if (el.dataset.dirty) params[`${p}_${a}`] = num(el); });
  if ($("imp-adaptation").dataset.dirty) params.adaptation = $("imp-adaptation").checked;
  for (const name of IMP_ADAPT) { const el = $(`imp-${name}`); if (el.dataset.dirty) params[name] = num(el); }
  return params;
}

function clearImpedanceEdits() {
  for (const el of $("p-impedance").querySelectorAll("input")) delete el.dataset.dirty;
  refreshImpedance(ui.last ? ui.last.impedance : ui.impedance);
}

function fillGains(g) {
  for (let j = 1; j <= 3; j++) {
    $(`kp-${j}`).value = g.K_P[j - 1]; $(`ki-${j}`).value = g.K_I[j - 1];
  }
  $("pi-limit").value = g.limit; $("pi-period").value = g.period_ms;
}

function wire() {
  for (const b of document.querySelectorAll("nav button[data-panel]")) {
    b.addEventListener("click", () => {
      const p = $(b.dataset.panel);
      p.hidden = !p.hidden;
      for (const o of document.querySelectorAll(`nav button[data-panel=${b.dataset.panel}]`)) o.classList.toggle("off", p.hidden);
    });
  }
  $("estop").addEventListener("click", () => command({ action: "estop", pressed: true }));
  $("estop-release").addEventListener("click", () => command({ action: "estop", pressed: false }));
  for (const id of ["ack", "ack2"]) $(id).addEventListener("click", () => command({ action: "acknowledge" }));
  $("hold").addEventListener("click", () => command({ action: "hold" }));
  $("pi-apply").addEventListener("click", () => {
    const v = id => $(id).value === "" ? NaN : Number($(id).value);
    command({
      action: "gains", K_P: [1, 2, 3].map(j => v(`kp-${j}`)), K_I: [1, 2, 3].map(j => v(`ki-${j}`)),
      limit: v("pi-limit"), period_ms: v("pi-period"),
    }, $("pi-message"));
  });
  $("law-switch").addEventListener("click", () =>
    command({ action: "controller", name: $("law-select").value }, $("law-message")));
  $("imp-apply").addEventListener("click", async () => {
    await command({ action: "impedance", params: impedanceChanges() }, $("imp-message"));
    clearImpedanceEdits();
  });
  $("sw-period").addEventListener("change", () =>
    command({ action: "planner_period", period_ms: Number($("sw-period").value) }, $("sw-message")));
  $("sw-start").addEventListener("click", () =>
    command({ action: "sinewave", params: Object.fromEntries(SW_PARAMS.map(k => [k, swValues(k)])) }, $("sw-message")));
  $("file-start").addEventListener("click", () =>
    command({ action: "planner", name: "file", setpoints: $("file-select").value }, $("file-status")));
  $("scenario-run").addEventListener("click", () =>
    command({ action: "scenario", name: $("scenario-select").value }, $("scenario-info")));
  // OPEN resets CPU_0's force chain (bias zero, tool 0): the page sends it
  // when asked, or for live data only when CPU_0 says the sensor is not open
  // (it may be open for CPU_2's impedance law, biased)
  const ftMsg = $("ft-message");
  const ftOpen = () => command({ action: "force", request: "OPEN" }, ftMsg);
  $("ft-open").addEventListener("click", ftOpen);
  $("ft-close").addEventListener("click", async () => {
    const r = await command({ action: "force", request: "CLOSE" }, ftMsg);
    if (r.ok) $("ft-live").checked = false;
  });
  $("ft-live").addEventListener("change", async () => {
    const enable = $("ft-live").checked;
    const loop = () => command({ action: "force", request: "LOOPREAD", enable, period_ms: 10 }, ftMsg);
    let r = await loop();
    if (!r.ok && enable && /not open/.test(r.error) && (await ftOpen()).ok) r = await loop();
    if (!r.ok) $("ft-live").checked = !enable;
  });
  $("ft-read").addEventListener("click", async () => {
    const r = await command({ action: "force", request: "FTSREAD" }, ftMsg);
    if (r.ok) showWrench(r);
  });
  $("ft-bias").addEventListener("click", () => command({ action: "force", request: "BIAS" }, ftMsg));
  $("ft-select").addEventListener("click", () =>
    command({ action: "force", request: "SELECT", tool: Number($("ft-tool").value) }, ftMsg));
  $("ft-collect").addEventListener("click", async () => {
    const r = await command({ action: "collect", n: Number($("ft-collect-n").value),
                              period_ms: Number($("ft-collect-period").value) }, ftMsg);
    if (r.ok) {
      const li = document.createElement("li");
      li.innerHTML = `<a href="/api/data/${encodeURIComponent(r.file)}">${r.file}</a> (${r.samples} samples)`;
      $("ft-files").prepend(li);
    }
  });
  $("sound-enable").addEventListener("change", () => {
    if ($("sound-enable").checked && !ui.audio) {
      const AC = window.AudioContext || window.webkitAudioContext;
      if (AC) ui.audio = new AC();
    }
  });
  wireJoystick();
}

// ---------------------------------------------------------------- hand controller

function wireJoystick() {
  const c = $("joystick");
  let dragging = false, pending = null, busy = false;
  const send = async () => {
    if (busy) return;
    busy = true;
    while (pending) {
      const axes = pending; pending = null;
      await command({ action: "hand", axes });
    }
    busy = false;
  };
  const set = (x, y) => {
    ui.hand[0] = Math.max(-1, Math.min(1, x)); ui.hand[1] = Math.max(-1, Math.min(1, y));
    ui.hand[2] = Number($("hand-z").value); ui.hand[3] = Number($("hand-roll").value);
    ui.hand[4] = Number($("hand-pitch").value); ui.hand[5] = Number($("hand-yaw").value);
    drawJoystick();
    pending = ui.hand.map(v => Math.round(v * 1000) / 1000);
    send();
  };
  const at = e => {
    const r = c.getBoundingClientRect();
    return [2 * (e.clientX - r.left) / r.width - 1, 1 - 2 * (e.clientY - r.top) / r.height];
  };
  c.addEventListener("pointerdown", e => { dragging = true; c.setPointerCapture(e.pointerId); set(...at(e)); });
  c.addEventListener("pointermove", e => { if (dragging) set(...at(e)); });
  const release = () => { if (dragging) { dragging = false; set(0, 0); } };
  c.addEventListener("pointerup", release);
  c.addEventListener("pointercancel", release);
  for (const id of ["hand-z", "hand-roll", "hand-pitch", "hand-yaw"])
    $(id).addEventListener("change", () => set(ui.hand[0], ui.hand[1]));
  $("hand-centre").addEventListener("click", () => {
    for (const id of ["hand-z", "hand-roll", "hand-pitch", "hand-yaw"]) $(id).value = 0;
    set(0, 0);
  });
  $("hand-switch").addEventListener("click", () => command({ action: "planner", name: "hand" }));
  drawJoystick();
}

function drawJoystick() {
  const c = $("joystick"), ctx = c.getContext("2d"), w = c.width, h = c.height;
  ctx.clearRect(0, 0, w, h);
  ctx.strokeStyle = "#999"; ctx.beginPath();
  ctx.arc(w / 2, h / 2, w / 2 - 4, 0, 2 * Math.PI);
  ctx.moveTo(w / 2, 4); ctx.lineTo(w / 2, h - 4); ctx.moveTo(4, h / 2); ctx.lineTo(w - 4, h / 2);
  ctx.stroke();
  ctx.fillStyle = "#1565c0"; ctx.beginPath();
  ctx.arc(w / 2 + ui.hand[0] * (w / 2 - 12), h / 2 - ui.hand[1] * (h / 2 - 12), 10, 0, 2 * Math.PI);
  ctx.fill();
  $("hand-axes").textContent = ui.hand.map(v => v.toFixed(2)).join(", ");
}

// ---------------------------------------------------------------- live data

function fmt(x, d = 4) { return x === null || x === undefined ? "-" : Number(x).toFixed(d); }

function showWrench(m) {
  const cells = $("ft-wrench").children;
  (m.wrench || []).forEach((v, i) => { cells[i].textContent = fmt(v, 3); });
  $("ft-tool-now").textContent = m.tool === undefined ? "-" : m.tool;
  $("ft-t").textContent = m.t_ms === undefined ? "-" : m.t_ms;
}

function faultLabels(bits) {
  const out = [];
  for (const [label, bit] of Object.entries(ui.info.fault_bits)) if (bits & bit) out.push(label);
  return out;
}

function addEvent(ev) {
  const text = `${ev.t_ms} ms ${ev.process}: ${ev.text}`;
  const li = document.createElement("li");
  li.textContent = text; li.className = "ev-" + ev.kind;
  const d = $("dialogue");
  d.appendChild(li);
  while (d.children.length > 300) d.removeChild(d.firstChild);
  d.scrollTop = d.scrollHeight;
  if (ev.channel === "homing" || ev.kind === "fault") homingEvent(ev);
  ui.events++;
}

// the homing messages name the joint being homed; whether a joint is homed
// is CPU_2's own flag (state.homed)
function homingEvent(ev) {
  const m = /joint (\d)/.exec(ev.text);
  if (ev.channel === "homing") {
    $("home-message").textContent = ev.text;
    if (m && !/homed|zeroed|interrupted|failed/.test(ev.text)) ui.homingJoint = Number(m[1]) - 1;
    else ui.homingJoint = null;
  } else if (/encoder jump|homing failed/.test(ev.text)) {
    ui.homingJoint = null;
    $("home-message").textContent = ev.text;
  }
}

function refreshHome(st) {
  const body = $("home");
  if (!body.children.length) {
    for (let j = 1; j <= 3; j++) {
      const tr = document.createElement("tr");
      tr.innerHTML = `<td>${j}</td><td id="home-${j}">-</td><td id="home-q-${j}">-</td>`;
      body.appendChild(tr);
    }
  }
  const homed = st && Array.isArray(st.homed) ? st.homed : null;
  // the joint being homed: the last homing message's, else (a page opened
  // mid-homing) the first not homed, CPU_2 homing joints 1, 2, 3 in turn
  let current = ui.homingJoint;
  if (homed && (current === null || homed[current])) current = homed.indexOf(false);
  for (let j = 0; j < 3; j++) {
    let text = "-";
    if (homed) {
      if (homed[j]) text = "homed";
      else text = st.mode === "homing" && current === j ? "homing" : "not homed";
    }
    $(`home-${j + 1}`).textContent = text;
    $(`home-q-${j + 1}`).textContent = st && st.q ? fmt(st.q[j]) : "-";
  }
}

function refreshStatus(m) {
  const st = m.state, pl = m.plant, hw = m.hardware, cpu2 = m.cpu2;
  const powered = pl ? pl.servo_powered : (hw ? hw.servo_powered : null);
  $("servo-power").textContent = powered === null ? "-" : (powered ? "on" : "off");
  $("st-powered").textContent = powered === null ? "-" : (powered ? "on" : "off");
  $("st-servo-on").textContent = st ? (st.servo_on ? "on" : "off") : "-";
  $("st-brakes").textContent = pl ? (pl.brake_engaged ? "engaged" : "released") : "-";
  $("controller-mode").textContent = st ? st.mode : "-";
  $("st-stale").textContent = st ? st.stale : "-";
  $("st-alive").textContent = m.system.alive.join(", ");
  const bits = st ? st.faults : 0;
  const labels = faultLabels(bits);
  $("status-bits").textContent = labels.length ? labels.join(", ") : "none";
  $("watchdog").textContent = labels.includes("watchdog") ? "expired" : (powered ? "reloaded" : "-");
  const faults = (cpu2 && cpu2.faults) || [];
  const ul = $("faults");
  const key = faults.join("|");
  if (ul.dataset.key !== key) {
    ul.dataset.key = key; ul.innerHTML = "";
    for (const f of faults) { const li = document.createElement("li"); li.textContent = f; li.className = "fault"; ul.appendChild(li); }
    if (!faults.length) { const li = document.createElement("li"); li.textContent = "none"; ul.appendChild(li); }
  }
  for (const name of ui.info.inputs) $("in-" + name).classList.toggle("on", !!(m.inputs && m.inputs[name]));
  const outs = (hw && hw.outputs) || {};
  for (const name of ui.info.outputs) $("out-" + name).classList.toggle("on", !!outs[name]);
}

function refreshController(m) {
  const law = m.controller || "-";
  $("law-name").textContent = law;
  const sel = $("law-select");
  if (document.activeElement !== sel && sel.dataset.law !== law) {
    const before = sel.dataset.law;
    sel.dataset.law = law;
    const other = ui.info.laws.find(n => n !== law);
    if (other) sel.value = other;
    if (law === "pi" && before) fillGains(m.gains);        // back to PI: its gains as CPU_2 runs them
  }
}

function refreshImpedance(imp) {
  const panel = $("p-impedance"), button = $("impedance-button");
  button.hidden = !imp;
  if (!imp) {
    panel.hidden = true; ui.impedance = null;
    for (const el of panel.querySelectorAll("input")) delete el.dataset.dirty;
    return;
  }
  if (!ui.impedance) { panel.hidden = false; button.classList.remove("off"); }   // the law just started
  ui.impedance = imp;
  const fill = (el, v) => {
    if (el.dataset.dirty || document.activeElement === el) return;
    if (el.type === "checkbox") el.checked = !!v; else el.value = v === null || v === undefined ? "" : v;
  };
  for (const p of IMP_AXIS_PARAMS) IMP_AXES.forEach((a, i) => fill($(`imp-${p}-${a}`), imp[p] ? imp[p][i] : null));
  const adapt = imp.adaptation || ui.info.impedance.adaptation_defaults;
  fill($("imp-adaptation"), !!imp.adaptation);
  for (const name of IMP_ADAPT) fill($(`imp-${name}`), adapt[name]);
  const rest = Object.entries(imp).filter(([k]) => !IMP_AXIS_PARAMS.includes(k) && k !== "adaptation");
  if (imp.adaptation) for (const k of ["surface_height", "approach_distance"]) rest.push([k, imp.adaptation[k]]);
  const t = $("impedance"), key = JSON.stringify(rest);
  if (t.dataset.key === key) return;
  t.dataset.key = key; t.innerHTML = "";
  for (const [k, v] of rest) {
    const tr = document.createElement("tr");
    tr.innerHTML = `<th></th><td></td>`;
    tr.children[0].textContent = k; tr.children[1].textContent = JSON.stringify(v);
    t.appendChild(tr);
  }
}

function limitWarning(q) {
  if (!q) return;
  const lo = ui.info.joint_min, hi = ui.info.joint_max;
  const near = q.some((v, j) => v < lo[j] + LIMIT_MARGIN || v > hi[j] - LIMIT_MARGIN);
  $("limit-warning").hidden = !near;
  if (near && $("sound-enable").checked && ui.audio && performance.now() - ui.lastBeep > 600) {
    ui.lastBeep = performance.now();
    const o = ui.audio.createOscillator(), g = ui.audio.createGain();
    o.frequency.value = 880; g.gain.value = 0.1;
    o.connect(g); g.connect(ui.audio.destination);
    o.start(); o.stop(ui.audio.currentTime + 0.15);
  }
}

function onTelemetry(m) {
  ui.last = m;
  const s = m.system;
  $("system-status").textContent = s.status + (s.mode ? " (" + s.mode + ")" : "");
  $("system-status").className = "pill " + s.status;
  $("system-status").title = s.text;
  $("t-ms").textContent = m.t_ms;
  $("planner-name").textContent = m.cpu1 ? m.cpu1.planner : "-";
  for (const r of m.samples.plant) ui.plant.push(r);
  for (const r of m.samples.state) ui.state.push(r);
  if (ui.plant.length > KEEP) ui.plant.splice(0, ui.plant.length - KEEP);
  if (ui.state.length > KEEP) ui.state.splice(0, ui.state.length - KEEP);
  ui.samples += m.samples.plant.length + m.samples.state.length;
  if (m.samples.plant.length || m.samples.state.length) ui.dirtyPlots = true;
  $("plot-points").textContent = ui.samples;
  for (const ev of m.events) addEvent(ev);
  refreshStatus(m);
  refreshHome(m.state);
  refreshSinewave(false);
  refreshController(m);
  refreshImpedance(m.impedance);
  // a new live sample only: the last one stays in every message after the
  // loop stops and must not overwrite a later single reading
  if (m.force) {
    const key = m.force.seq + "/" + m.force.t_ms;
    if (key !== ui.forceKey) {
      ui.forceKey = key;
      showWrench(m.force);
    }
  }
  if (m.hand) $("hand-read").textContent = (m.hand.axes || []).map(v => Number(v).toFixed(2)).join(", ");
  limitWarning(m.state && m.state.q);
  drawArm(m);
}

function drawPlots() {
  if (!ui.dirtyPlots) return;
  ui.dirtyPlots = false;
  const P = window.V15Plots, C = P.PLOT_COLOURS;
  const tEnd = Math.max(ui.plant.length ? ui.plant[ui.plant.length - 1][0] : 0,
                        ui.state.length ? ui.state[ui.state.length - 1][0] : 0);
  const pl = ui.plant.filter(r => r[0] >= tEnd - WINDOW_MS);
  const st = ui.state.filter(r => r[0] >= tEnd - WINDOW_MS);
  const tp = pl.map(r => r[0] / 1000), ts = st.map(r => r[0] / 1000);
  const col = (rows, k) => rows.map(r => r[k]);
  const qSeries = [];
  for (let j = 0; j < 3; j++) {
    qSeries.push({ xs: ts, ys: col(st, 4 + j), colour: C[j] });
    qSeries.push({ xs: ts, ys: col(st, 1 + j), colour: C[j], dash: true });
  }
  P.stripChart($("plot-q"), qSeries, "s");
  P.stripChart($("plot-qd"), [0, 1, 2].map(j => ({ xs: tp, ys: col(pl, 4 + j), colour: C[j] })), "s");
  P.stripChart($("plot-current"), [0, 1, 2].map(j => ({ xs: tp, ys: col(pl, 7 + j), colour: C[j] })), "s");
  P.stripChart($("plot-energy"), [{ xs: tp, ys: col(pl, 10), colour: "#6a1b9a" }], "s");
  for (let j = 0; j < 3; j++) P.phasePlot($(`phase-${j + 1}`), col(pl, 1 + j), col(pl, 4 + j), C[j]);
}

// ---------------------------------------------------------------- the arm

// The joint frames' origins and the tool point at joint angles q (m, base
// frame): each joint's placement (xyz, then rpy about fixed X, Y, Z) from the
// robot's kinematics (GET /api/info "arm"), then its rotation q about z.
function armPoints(q) {
  const a = ui.info.arm;
  const mul = (A, B) => A.map(r => [0, 1, 2].map(j => r[0] * B[0][j] + r[1] * B[1][j] + r[2] * B[2][j]));
  const apply = (R, v) => R.map(r => r[0] * v[0] + r[1] * v[1] + r[2] * v[2]);
  const rx = t => [[1, 0, 0], [0, Math.cos(t), -Math.sin(t)], [0, Math.sin(t), Math.cos(t)]];
  const ry = t => [[Math.cos(t), 0, Math.sin(t)], [0, 1, 0], [-Math.sin(t), 0, Math.cos(t)]];
  const rz = t => [[Math.cos(t), -Math.sin(t), 0], [Math.sin(t), Math.cos(t), 0], [0, 0, 1]];
  let R = [[1, 0, 0], [0, 1, 0], [0, 0, 1]], p = [0, 0, 0];
  const pts = [p];
  for (let j = 0; j < 3; j++) {
    const d = apply(R, a.joint_xyz[j]);
    p = [p[0] + d[0], p[1] + d[1], p[2] + d[2]];
    const [r, pi, y] = a.joint_rpy[j];
    R = mul(mul(R, mul(rz(y), mul(ry(pi), rx(r)))), rz(q[j]));
    pts.push(p);
  }
  const d = apply(R, a.tool_xyz);
  pts.push([p[0] + d[0], p[1] + d[1], p[2] + d[2]]);
  return pts;
}

function drawArmView(svg, pts, ix, iy, q) {
  const xy = pts.map(v => [v[ix], v[iy]]);
  svg.querySelector(".links").setAttribute("points", xy.map(v => v[0].toFixed(4) + "," + v[1].toFixed(4)).join(" "));
  const g = svg.querySelector(".joints");
  g.innerHTML = xy.slice(0, 4).map(v => `<circle cx="${v[0].toFixed(4)}" cy="${v[1].toFixed(4)}" r="0.05"/>`).join("");
  svg.dataset.q = JSON.stringify(q);
  svg.dataset.tool = JSON.stringify(pts[4]);
}

function drawArm(m) {
  const src = (m.plant && m.plant.q) ? m.plant : m.state;
  if (!src || !src.q || !ui.info || !ui.info.arm) return;
  const pts = armPoints(src.q);
  drawArmView($("arm-side"), pts, 0, 2, src.q);
  drawArmView($("arm-top"), pts, 0, 1, src.q);
}

function connect() {
  const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
  ws.onmessage = e => onTelemetry(JSON.parse(e.data));
  ws.onclose = () => {
    $("system-status").textContent = "server gone: reconnecting";
    $("system-status").className = "pill failed";
    setTimeout(connect, 1000);
  };
}

async function main() {
  const r = await fetch("/api/info", { credentials: "same-origin" });
  ui.info = await r.json();
  buildSinewave(); buildBits(); buildSelects(); buildController(); wire();
  const snap = await (await fetch("/api/snapshot?cursor=" + Number.MAX_SAFE_INTEGER)).json();
  fillGains(snap.gains);
  if (snap.impedance) refreshImpedance(snap.impedance);
  connect();
  setInterval(drawPlots, 250);
  document.body.dataset.ready = "1";
}

main();
