// sloshless operator page: talks to the service over REST (/api) and the telemetry WebSocket.
// Units: m, rad on the wire (yaw shown and entered in degrees here). No libraries.
"use strict";

const $ = (id) => document.getElementById(id);
const state = { token: localStorage.getItem("sloshless-token") || "", auth: false, frame: null,
                dirty: false, goals: [], ws: null, retry: 500, baseKind: null, goalSeeded: false };

function headers(json) {
  const h = {};
  if (json) h["Content-Type"] = "application/json";
  if (state.token) h["Authorization"] = "Bearer " + state.token;
  return h;
}

async function api(method, path, body) {
  const res = await fetch(path, { method, headers: headers(body !== undefined),
                                  body: body === undefined ? undefined : JSON.stringify(body) });
  let data = null;
  try { data = await res.json(); } catch (_) { /* empty body */ }
  if (!res.ok) {
    const msg = (data && data.detail) || res.statusText;
    throw new Error(`${res.status}: ${msg}`);
  }
  return data;
}

const fmt = (v, d = 2) => (v === null || v === undefined || Number.isNaN(v)) ? "–" : Number(v).toFixed(d);
const deg = (r) => r * 180 / Math.PI;

// ------------------------------------------------------------------ start-up
async function init() {
  let health;
  try {
    health = await api("GET", "/api/health");
  } catch (e) {
    showBanner("service unreachable: " + e.message);
    setTimeout(init, 2000);
    return;
  }
  state.auth = health.auth;
  $("auth-card").hidden = !health.auth;
  $("token").value = state.token;
  const sel = $("gctrl");
  sel.innerHTML = "";
  for (const c of health.controllers) {
    const o = document.createElement("option");
    o.value = c.name;
    o.textContent = c.available ? c.name : `${c.name} (n/a)`;
    o.disabled = !c.available;
    o.title = c.reason || "";
    if (c.name === health.default_controller) o.selected = true;
    sel.appendChild(o);
  }
  if (sel.selectedOptions.length && sel.selectedOptions[0].disabled) {
    const first = [...sel.options].find((o) => !o.disabled);
    if (first) first.selected = true;
  }
  if (health.viewer.enabled && health.viewer.port) {
    const f = $("viewer");
    f.src = `${location.protocol}//${location.hostname}:${health.viewer.port}/`;
    f.hidden = false;
  } else {
    $("viewer-off").hidden = false;
  }
  renderHealth(health);
  try { state.baseKind = (await api("GET", "/api/robot")).base.kind; } catch (_) { /* later */ }
  for (const id of ["gx", "gy", "gz"]) $(id).addEventListener("input", () => { state.goalSeeded = true; });
  connect();
  refreshGoals();
  refreshRecordings();
  setInterval(refreshGoals, 500);
  setInterval(refreshRecordings, 5000);
  setInterval(async () => {
    try { renderHealth(await api("GET", "/api/health")); } catch (e) { renderHealthDown(e); }
  }, 2000);
  requestAnimationFrame(render);
}

function renderHealth(h) {
  const loop = $("loop");
  loop.textContent = `loop ${fmt(h.loop.measured_hz, 0)} Hz`;
  loop.className = "pill " + (!h.loop.running ? "bad" : h.loop.on_time ? "ok" : "warn");
  loop.title = `p95 lateness ${fmt(h.loop.late_ms_p95, 1)} ms, max ${fmt(h.loop.late_ms_max, 1)} ms`;
  const br = $("bridge");
  br.textContent = `${h.bridge.name}${h.bridge.ok ? "" : " !"}`;
  br.className = "pill " + (h.bridge.ok ? "ok" : "bad");
  br.title = h.bridge.message || "bridge ok";
  const st = $("h-status");
  st.textContent = h.status;
  st.className = "pill " + (h.status === "ok" ? "ok" : "warn");
  const loopText = h.loop.running
    ? `${fmt(h.loop.measured_hz, 0)} of ${fmt(h.loop.rate_hz, 0)} Hz, p95 late ${fmt(h.loop.late_ms_p95, 1)} ms` +
      (h.loop.on_time ? "" : " (late)")
    : "stopped";
  setHealth("h-loop", loopText, !h.loop.running || !h.loop.on_time);
  const bridgeText = `${h.bridge.name}: ` + (!h.bridge.connected ? "not connected" : h.bridge.ok ? "ok" : "holding") +
    (h.bridge.message ? ` · ${h.bridge.message}` : "");
  setHealth("h-bridge", bridgeText, !h.bridge.ok);
  setHealth("h-viewer", h.viewer.enabled ? `port ${h.viewer.port}, ${fmt(h.viewer.measured_hz, 0)} Hz` : "off", false);
  setHealth("h-estop", h.estop ? "ENGAGED" : "released", h.estop);
}

function setHealth(id, text, bad) {
  const dd = $(id);
  dd.textContent = text;
  dd.classList.toggle("bad", Boolean(bad));
}

function renderHealthDown(e) {
  const st = $("h-status");
  st.textContent = "unreachable";
  st.className = "pill bad";
  setHealth("h-loop", e.message, true);
}

// ------------------------------------------------------------------ recordings
const bytes = (n) => n >= 1 << 30 ? `${fmt(n / (1 << 30), 1)} GiB` : n >= 1 << 20 ? `${fmt(n / (1 << 20), 1)} MiB`
  : `${fmt(n / 1024, 0)} KiB`;

async function refreshRecordings() {
  let list;
  try { list = await api("GET", "/api/recordings"); } catch (e) {
    $("rec-note").textContent = "recordings: " + e.message;
    return;
  }
  const body = $("recordings").querySelector("tbody");
  $("rec-summary").textContent = list.enabled ? `${list.recordings.length} · ${bytes(list.total_bytes)} of ${bytes(list.max_total_bytes)}` : "off";
  $("rec-note").textContent = !list.enabled ? "this service does not record (recording.enabled is false)"
    : list.keep_days ? `kept ${list.keep_days} days; MCAP, open in Foxglove` : "MCAP, open in Foxglove";
  const rows = list.recordings.slice(-8).reverse().map((r) => {
    const tr = document.createElement("tr");
    tr.dataset.recording = r.id;
    const stateText = r.recording ? "recording" : r.recovered ? "recovered" : r.finished ? "finished" : "cut off";
    tr.innerHTML = `<td class="r-id" title="${escapeHtml(r.id)} · ${escapeHtml(r.modified_at)}">${escapeHtml(r.id)}</td>` +
      `<td>${bytes(r.size_bytes)}</td><td data-state="${stateText}">${stateText}</td>` +
      `<td><button type="button" data-download="${escapeHtml(r.id)}">get</button></td>`;
    return tr;
  });
  body.replaceChildren(...rows);
}

// A download with the token: fetch it (the Authorization header), then save the blob.
$("recordings").addEventListener("click", async (ev) => {
  const id = ev.target.dataset && ev.target.dataset.download;
  if (!id) return;
  try {
    const res = await fetch(`/api/recordings/${encodeURIComponent(id)}`, { headers: headers(false) });
    if (!res.ok) throw new Error(`${res.status}: ${res.statusText}`);
    const url = URL.createObjectURL(await res.blob());
    const a = document.createElement("a");
    a.href = url;
    a.download = id.endsWith(".mcap") ? id : `${id}.mcap`;
    document.body.appendChild(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 10000);
  } catch (e) {
    $("rec-note").textContent = "download: " + e.message;
  }
});

// ------------------------------------------------------------------ the controls column
function setCollapsed(on) {
  document.body.classList.toggle("collapsed", on);
  const t = $("panel-toggle");
  t.setAttribute("aria-expanded", String(!on));
  t.textContent = on ? "Controls ◂" : "Controls ▸";
  localStorage.setItem("sloshless-collapsed", on ? "1" : "");
}
$("panel-toggle").addEventListener("click", () => setCollapsed(!document.body.classList.contains("collapsed")));
setCollapsed(Boolean(localStorage.getItem("sloshless-collapsed")));

// ------------------------------------------------------------------ telemetry
// Characters a WebSocket subprotocol may hold (RFC 7230 token); a token with others ('/', '=',
// as base64 has) goes in the query instead, or the browser's WebSocket constructor throws.
const SUBPROTOCOL = /^[!#$%&'*+\-.^_`|~0-9A-Za-z]+$/;

function connect() {
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  let url = `${proto}//${location.host}/ws/telemetry`;
  let protocols;
  if (state.token && SUBPROTOCOL.test(state.token)) protocols = ["bearer", state.token];
  else if (state.token) url += "?token=" + encodeURIComponent(state.token);
  let ws;
  try {
    ws = new WebSocket(url, protocols);
  } catch (e) {
    setConn(false);
    showBanner("telemetry: " + e.message);
    return;
  }
  state.ws = ws;
  ws.onopen = () => { state.retry = 500; setConn(true); };
  ws.onmessage = (ev) => { state.frame = JSON.parse(ev.data); state.dirty = true; };
  ws.onclose = () => {
    setConn(false);
    if (state.ws === ws) setTimeout(connect, state.retry);
    state.retry = Math.min(state.retry * 2, 5000);
  };
}

function setConn(on) {
  const c = $("conn");
  c.textContent = on ? "live" : "offline";
  c.className = "pill " + (on ? "ok" : "off");
}

// The goal the form offers first, from where the tray is (until the operator types one): 0.45 m
// ahead along the base's heading and 2 cm lower for a base that drives there, 0.15 m ahead for
// an arm on a fixed base (within its reach).
function seedGoal(f) {
  if (state.goalSeeded || !state.baseKind) return;
  state.goalSeeded = true;
  const ahead = state.baseKind === "fixed" ? 0.15 : 0.45;
  const [x, y, z] = f.tray.position;
  $("gx").value = fmt(x + ahead * Math.cos(f.base.yaw), 2);
  $("gy").value = fmt(y + ahead * Math.sin(f.base.yaw), 2);
  $("gz").value = fmt(z - 0.02, 2);
}

function showBanner(text) {
  const b = $("banner");
  b.hidden = !text;
  b.textContent = text || "";
}

function render() {
  requestAnimationFrame(render);
  if (!state.dirty || !state.frame) return;
  state.dirty = false;
  const f = state.frame;
  seedGoal(f);
  $("t-t").textContent = `${fmt(f.t, 2)} s`;
  $("t-base").textContent = `${fmt(f.base.x)}, ${fmt(f.base.y)} m, ${fmt(deg(f.base.yaw), 1)}°`;
  $("t-twist").textContent = state.baseKind === "omni"
    ? `${fmt(f.base.v)}, ${fmt(f.base.vy)} m/s, ${fmt(f.base.omega)} rad/s`
    : `${fmt(f.base.v)} m/s, ${fmt(f.base.omega)} rad/s`;
  $("t-tray").textContent = f.tray.position.map((v) => fmt(v, 3)).join(", ") + " m";
  $("t-traymotion").textContent = `${fmt(f.tray.speed_mps)} m/s, ${fmt(f.tray.acc_mps2)} m/s²`;
  $("t-traytilt").textContent = `${fmt(f.tray.tilt_deg, 2)}°`;
  if (f.water) {
    $("t-slosh").textContent = `${fmt(f.water.slosh_deg, 2)}° (rise ${fmt(f.water.wall_rise_m * 1000, 1)} mm)`;
    $("t-margin").textContent = fmt(f.water.spill_margin, 3) + (f.cup ? "" : " (estimated)");
  } else {
    $("t-slosh").textContent = "–"; $("t-margin").textContent = "–";
  }
  $("t-cup").textContent = f.cup ? `${fmt(f.cup.slip_m * 1000, 1)} mm, ${fmt(f.cup.tilt_deg, 2)}°` : "not observed";
  const preparing = preparingText(f.controller);
  $("t-ctrl").textContent = preparing && !f.controller.name
    ? `${preparing} (the goal starts once it is ready)`
    : `${f.controller.name || "idle"} · ${f.controller.status} · ${fmt(f.controller.solve_ms, 1)} ms`
      + (preparing ? ` · next goal: ${preparing}` : "");
  $("t-late").textContent = `${fmt(f.loop.late_ms, 1)} ms`;
  const objects = f.objects || [];
  renderObjects(objects);
  const alerts = [];
  if (f.estop) alerts.push("E-STOP ENGAGED");
  const spilled = objects.filter((o) => o.water && o.water.spilled).map((o) => o.name);
  const fell = objects.filter((o) => o.fell).map((o) => o.name);
  if (!objects.length && f.water && f.water.spilled) spilled.push("cup");
  if (!objects.length && f.cup && f.cup.fell) fell.push("cup");
  if (spilled.length) alerts.push("SPILLED: " + spilled.join(", "));
  if (fell.length) alerts.push("FELL: " + fell.join(", "));
  if (!f.bridge.ok) alerts.push("ROBOT: " + (f.bridge.message || "bridge not ok"));
  showBanner(alerts.join(" · "));
  $("estop").classList.toggle("engaged", f.estop);
  if (f.goal) {
    // a new goal (another client's too) or a new status: the table again, once for each
    const key = `${f.goal.id}:${f.goal.status}`;
    if (key !== state.goalKey) { state.goalKey = key; refreshGoals(); }
  }
  // a goal waits, pending, while its controller is built (the NMPC compiles once per payload)
  // or its path is planned (tenths of a second)
  document.querySelectorAll("#goals td[data-status='pending']").forEach((td) => {
    td.textContent = preparing ? `pending · ${preparing}` : "pending";
  });
}

// What the next goal waits for, with how long so far: "preparing controller nmpc: building
// (12 s)" or "preparing controller nmpc: planning the path (0.2 s)"; "" when nothing.
function preparingText(c) {
  if (!c.preparing) return "";
  const step = c.preparing_step === "plan" ? "planning the path" : "building";
  const s = c.preparing_s == null ? "" : ` (${fmt(c.preparing_s, c.preparing_s < 10 ? 1 : 0)} s)`;
  return `preparing controller ${c.preparing}: ${step}${s}`;
}

// ------------------------------------------------------------------ objects
// Spill-margin bar colour: calm blue at 1, yellow at 0.5, red at 0 (as the 3D view's water).
function marginColor(m) {
  const stops = [[1.0, [40, 120, 255]], [0.5, [255, 200, 0]], [0.0, [230, 30, 30]]];
  const x = Math.min(1, Math.max(0, m));
  for (let i = 0; i + 1 < stops.length; i++) {
    const [hi, ch] = stops[i], [lo, cl] = stops[i + 1];
    if (x >= lo) {
      const s = (x - lo) / (hi - lo);
      return `rgb(${cl.map((c, k) => Math.round(c + s * (ch[k] - c))).join(",")})`;
    }
  }
  return "rgb(230,30,30)";
}

// One row per object (rebuilt only when the names change), its cells updated every frame.
function renderObjects(objects) {
  const body = $("objects").querySelector("tbody");
  const names = objects.map((o) => o.name).join("\u0000");
  if (body.dataset.names !== names) {
    body.dataset.names = names;
    body.replaceChildren(...objects.map((o) => {
      const tr = document.createElement("tr");
      tr.dataset.object = o.name;
      tr.innerHTML = `<td class="o-name">${escapeHtml(o.name)} <small class="muted">${o.shape}</small></td>` +
        `<td class="o-slip"></td><td class="o-tilt"></td>` +
        `<td><div class="o-margin"><div class="bar"><div class="fill"></div></div><span class="o-mtext"></span></div></td>`;
      return tr;
    }));
  }
  objects.forEach((o, i) => {
    const tr = body.children[i];
    const unobserved = o.observed === false;
    tr.querySelector(".o-slip").textContent = o.slip_m === null ? "–" : `${fmt(o.slip_m * 1000, 1)} mm`;
    tr.querySelector(".o-tilt").textContent = o.tilt_deg === null ? "–" : `${fmt(o.tilt_deg, 1)}°`;
    tr.title = unobserved ? "not observed on this robot: drawn where it should stand, water estimated" : "";
    const bar = tr.querySelector(".bar"), fill = tr.querySelector(".fill"), text = tr.querySelector(".o-mtext");
    if (o.water) {
      const m = o.water.spill_margin;
      bar.hidden = false;
      fill.style.width = `${Math.round(Math.min(1, Math.max(0, m)) * 100)}%`;
      fill.style.background = marginColor(m);
      text.textContent = fmt(m, 2) + (o.water.spilled ? " spilled" : "") + (unobserved ? " (est.)" : "");
      tr.dataset.margin = String(m);
    } else {
      bar.hidden = true;
      text.textContent = "no water";
      delete tr.dataset.margin;
    }
    tr.classList.toggle("alert", Boolean(o.fell || (o.water && o.water.spilled)));
    if (o.fell) text.textContent += " · fell";
  });
}

// ------------------------------------------------------------------ goals
async function refreshGoals() {
  try { state.goals = await api("GET", "/api/goals"); } catch (_) { return; }
  const body = $("goals").querySelector("tbody");
  const rows = state.goals.slice(-12).reverse().flatMap((g) => {
    const tr = document.createElement("tr");
    tr.dataset.goal = g.id;
    const live = g.status === "pending" || g.status === "active";
    const why = g.reason ? ` (${g.reason})` : "";
    tr.innerHTML = `<td>${g.id}</td><td class="s-${g.status}" data-status="${g.status}" title="${escapeHtml(g.message)}">${g.status}${why}</td>` +
      `<td>${g.position.map((v) => fmt(v, 2)).join(", ")}</td><td>${g.distance_m === null ? "–" : fmt(g.distance_m, 3)}</td>` +
      `<td>${live ? `<button type="button" data-cancel="${g.id}">cancel</button>` : ""}</td>`;
    if (!(g.status === "failed" || g.status === "aborted") || !g.message) return [tr];
    // why it failed, in the service's words, under its row (the operator's next step)
    const msg = document.createElement("tr");
    msg.className = "goal-why";
    msg.dataset.why = g.id;
    const td = document.createElement("td");
    td.colSpan = 5;
    td.textContent = g.message;
    msg.append(td);
    return [tr, msg];
  });
  body.replaceChildren(...rows);
}

function escapeHtml(s) {
  return String(s || "").replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" }[c]));
}

$("goals").addEventListener("click", async (ev) => {
  const id = ev.target.dataset && ev.target.dataset.cancel;
  if (!id) return;
  try { await api("DELETE", `/api/goals/${id}`); } catch (e) { $("goal-error").textContent = e.message; }
  refreshGoals();
});

$("goal-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  $("goal-error").textContent = "";
  const body = {
    position: [Number($("gx").value), Number($("gy").value), Number($("gz").value)],
    yaw: Number($("gyaw").value) * Math.PI / 180,
    controller: $("gctrl").value || null,
    queue: $("gqueue").checked,
  };
  try {
    await api("POST", "/api/goals", body);
  } catch (e) {
    $("goal-error").textContent = e.message;
  }
  refreshGoals();
});

// ------------------------------------------------------------------ trajectories
// A MoveIt trajectory file: checked (/check), retimed (/retime), run (/execute: the retimed one
// where there is one that passes, else the file as it is).
const traj = { body: null, retimed: null };

function verdictText(v) {
  if (!v.spills) return `passes · ${fmt(v.duration_s, 2)} s · spill margin ${fmt(v.min_spill_margin, 2)}`;
  const first = v.violations.slice().sort((a, b) => a.first_time_s - b.first_time_s)[0];
  const what = first ? `${first.kind}${first.object ? " of " + first.object : ""} at ${fmt(first.first_time_s, 2)} s` : "a violation";
  return `spills · ${what} · ${fmt(v.duration_s, 2)} s`;
}

function setVerdict(id, text, ok) {
  const el = $(id);
  el.textContent = text;
  el.className = ok === undefined ? "" : (ok ? "s-reached" : "s-failed");
}

$("traj-file").addEventListener("change", async (ev) => {
  $("traj-error").textContent = "";
  traj.body = traj.retimed = null;
  setVerdict("traj-verdict", "–"); setVerdict("traj-retimed", "–");
  const file = ev.target.files[0];
  try {
    traj.body = JSON.parse(await file.text());
    const jt = traj.body.joint_trajectory || traj.body;
    $("traj-loaded").textContent = `${file.name} · ${(jt.points || []).length} points · ${(jt.joint_names || []).length} joints`;
  } catch (e) {
    $("traj-loaded").textContent = "–";
    $("traj-error").textContent = `${file.name}: not JSON (${e.message})`;
  }
  for (const id of ["traj-check", "traj-retime", "traj-run", "traj-play"]) $(id).disabled = traj.body === null;
  $("traj-play-retimed").disabled = true;
});

$("traj-check").addEventListener("click", async () => {
  $("traj-error").textContent = "";
  try {
    const v = await api("POST", "/api/trajectories/check", traj.body);
    setVerdict("traj-verdict", verdictText(v), !v.spills);
  } catch (e) { $("traj-error").textContent = e.message; }
});

$("traj-retime").addEventListener("click", async () => {
  $("traj-error").textContent = "";
  $("traj-retimed").textContent = "retiming…";
  try {
    const r = await api("POST", "/api/trajectories/retime", traj.body);
    setVerdict("traj-verdict", verdictText(r.original), !r.original.spills);
    const extra = {};
    for (const k of ["payload", "cup", "options"]) if (traj.body[k] !== undefined) extra[k] = traj.body[k];
    traj.retimed = r.passes ? { joint_trajectory: r.joint_trajectory, ...extra } : null;
    setVerdict("traj-retimed", r.passes
      ? `passes · ${fmt(r.duration_s, 2)} s (was ${fmt(r.original_duration_s, 2)} s) · ${fmt(r.solve_ms, 0)} ms`
      : `still ${verdictText(r.verdict)}`, r.passes);
    $("traj-play-retimed").disabled = traj.retimed === null;
  } catch (e) { $("traj-retimed").textContent = "–"; $("traj-error").textContent = e.message; }
});

// Played in the 3D view (/playback): a ghost of the robot, the water tilting as the check sees
// it; its progress polled while it plays.
let playPoll = null;
function showPlayback(p) {
  if (!p.playing) { $("traj-playing").textContent = "–"; $("traj-stop").disabled = true; return false; }
  const v = p.verdict;
  const what = v ? (v.spills ? "spills" : "passes") : "";
  setVerdict("traj-playing", `${p.label} · ${fmt(p.t_s, 2)} / ${fmt(p.played_s, 2)} s · ${p.speed}× · ${what}`,
    v ? !v.spills : undefined);
  $("traj-stop").disabled = false;
  return p.loop || p.t_s < p.played_s;
}
async function pollPlayback() {
  try {
    if (!showPlayback(await api("GET", "/api/trajectories/playback"))) { clearInterval(playPoll); playPoll = null; }
  } catch (e) { clearInterval(playPoll); playPoll = null; }
}
async function play(body, label) {
  $("traj-error").textContent = "";
  try {
    const p = await api("POST", "/api/trajectories/playback",
      { ...body, label, speed: Number($("traj-speed").value) });
    showPlayback(p);
    if (playPoll === null) playPoll = setInterval(pollPlayback, 200);
  } catch (e) { $("traj-error").textContent = e.message; }
}
$("traj-play").addEventListener("click", () => play(traj.body, $("traj-file").files[0]?.name || "trajectory"));
$("traj-play-retimed").addEventListener("click", () => play(traj.retimed, "retimed"));
$("traj-stop").addEventListener("click", async () => {
  try { await api("DELETE", "/api/trajectories/playback"); } catch (e) { $("traj-error").textContent = e.message; }
  showPlayback({ playing: false });
});

$("traj-run").addEventListener("click", async () => {
  $("traj-error").textContent = "";
  try {
    const g = await api("POST", "/api/trajectories/execute", traj.retimed || traj.body);
    $("traj-error").textContent = "";
    $("traj-loaded").textContent += ` · running as goal ${g.id}${traj.retimed ? " (retimed)" : ""}`;
  } catch (e) { $("traj-error").textContent = e.message; }
  refreshGoals();
});

async function command(path) {
  try { await api("POST", path); } catch (e) { $("goal-error").textContent = e.message; }
  refreshGoals();
}
$("estop").addEventListener("click", () => command("/api/estop"));
$("release").addEventListener("click", () => command("/api/estop/release"));
$("reset").addEventListener("click", () => command("/api/reset"));
$("token-save").addEventListener("click", () => {
  state.token = $("token").value.trim();
  localStorage.setItem("sloshless-token", state.token);
  if (state.ws) { const old = state.ws; state.ws = null; old.close(); }
  connect();
});

init();
