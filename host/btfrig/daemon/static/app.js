// The technician's page: a snapshot from the REST API, refreshed whenever the event
// stream says something changed. No framework and no build step.
"use strict";

const $ = (id) => document.getElementById(id);
const state = { session: null, calibration: null, token: "", refreshQueued: false, lastFrame: null,
  resumable: [], thumbTries: 0 };

// The daemon prints a URL with the token in its fragment (#token=...); keep it locally
// and take it out of the address bar.
(function readToken() {
  const m = location.hash.match(/token=([^&]+)/);
  if (m) {
    localStorage.setItem("btfrig-token", decodeURIComponent(m[1]));
    history.replaceState(null, "", location.pathname);
  }
  state.token = localStorage.getItem("btfrig-token") || "";
  $("token").value = state.token;
  $("token").addEventListener("change", () => {
    state.token = $("token").value.trim();
    localStorage.setItem("btfrig-token", state.token);
    showTokenState();
  });
  showTokenState();
})();

function showTokenState() {
  $("token-state").textContent = state.token ? "controls enabled" : "paste the daemon's token to control the rig";
}

async function api(method, path, body) {
  const headers = { "Accept": "application/json" };
  if (state.token) headers["Authorization"] = "Bearer " + state.token;
  if (body !== undefined) headers["Content-Type"] = "application/json";
  const r = await fetch(path, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
  const text = await r.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch (e) { data = { detail: text }; }
  if (!r.ok) {
    const detail = data && data.detail;
    const msg = typeof detail === "string" ? detail
      : Array.isArray(detail) ? detail.map((e) => (e.field ? e.field + ": " : "") + (e.reason || e.msg)).join("; ")
      : JSON.stringify(detail);
    throw new Error(`${r.status}: ${msg}`);
  }
  return data;
}

function say(text) { $("message").textContent = text; }

function fmtDuration(s) {
  if (s === null || s === undefined || !isFinite(s)) return "–";
  s = Math.max(0, Math.round(s));
  const h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), sec = s % 60;
  return h ? `${h}h ${String(m).padStart(2, "0")}m` : `${m}m ${String(sec).padStart(2, "0")}s`;
}

// --- hemispheres: θ is the radius (0 at the centre, 90° at the rim), φ the angle ------
function drawHemisphere(svg, points) {
  const ns = "http://www.w3.org/2000/svg";
  svg.replaceChildren();
  for (const r of [30, 60, 90]) {
    const c = document.createElementNS(ns, "circle");
    c.setAttribute("r", r / 90 * 100); c.setAttribute("fill", "none");
    c.setAttribute("stroke", r === 90 ? "#90a4ae" : "#dde3e6");
    svg.appendChild(c);
  }
  // Later points are drawn on top: pending first, then done, the current one last.
  const order = { pending: 0, done: 1, current: 2 };
  points.sort((a, b) => order[a.status] - order[b.status]);
  for (const p of points) {
    const rad = p.theta / 90 * 100, phi = p.phi * Math.PI / 180;
    const c = document.createElementNS(ns, "circle");
    c.setAttribute("cx", (rad * Math.cos(phi)).toFixed(1));
    c.setAttribute("cy", (-rad * Math.sin(phi)).toFixed(1));
    c.setAttribute("r", p.status === "current" ? 6 : 3.5);
    c.setAttribute("class", p.status);
    svg.appendChild(c);
  }
}

function directionPoints(captures, key) {
  // One dot per direction: current if any capture at it is current, done if all are done.
  const byDir = new Map();
  for (const c of captures) {
    const d = c[key];
    const k = d[0].toFixed(2) + "," + d[1].toFixed(2);
    const prev = byDir.get(k) || { theta: d[0], phi: d[1], n: 0, done: 0, current: false };
    prev.n += 1; if (c.status === "done") prev.done += 1; if (c.status === "current") prev.current = true;
    byDir.set(k, prev);
  }
  return [...byDir.values()].map((p) => ({ theta: p.theta, phi: p.phi,
    status: p.current ? "current" : (p.done === p.n ? "done" : "pending") }));
}

// --- rendering ----------------------------------------------------------------------
function renderSession(s) {
  state.session = s;
  const pill = $("session-state");
  const st = s ? s.state : "idle";
  pill.textContent = st; pill.className = "pill " + st;
  $("session-id").textContent = s ? s.id : "none";
  $("session-plan").textContent = s ? `${s.scheme || ""} · ${s.total} captures` : "";
  const done = s ? s.done : 0, total = s ? s.total : 0;
  $("done").textContent = s ? done : "–";
  $("left").textContent = s ? total - done : "–";
  $("elapsed").textContent = s ? fmtDuration(s.elapsed_s) : "–";
  $("eta").textContent = s ? fmtDuration(s.eta_s) : "–";
  $("progress-bar").style.width = total ? (100 * done / total).toFixed(1) + "%" : "0";
  $("btn-pause").disabled = !(s && s.state === "running");
  // Resumable: paused in this daemon, or unfinished in --data (the daemon's list says so).
  $("btn-resume").disabled = !(s && (s.state === "paused" || state.resumable.includes(s.id)));
  $("btn-abort").disabled = !(s && ["running", "paused", "interrupted", "created"].includes(s.state));
  const fault = s && s.fault;
  $("fault").hidden = !fault;
  if (fault) {
    $("fault-message").textContent = fault.message;
    $("fault-action").textContent = fault.action || "";
  }
  const caps = s && s.captures ? s.captures : [];
  drawHemisphere($("hemi-light"), directionPoints(caps, "light"));
  drawHemisphere($("hemi-view"), directionPoints(caps, "view"));
  if (s && s.last_frame && s.last_frame !== state.lastFrame) {
    state.lastFrame = s.last_frame;
    state.thumbTries = 0;
    $("thumb").src = thumbUrl(s);
    $("thumb").alt = s.last_frame;
    $("thumb-name").textContent = s.last_frame;
  }
}

function thumbUrl(s, attempt) {
  const url = `/api/datasets/${encodeURIComponent(s.id)}/frames/${s.last_frame_capture}/thumbnail.jpg`;
  return attempt ? `${url}?try=${attempt}` : url;
}

// A thumbnail that fails (the daemon busy, a frame just being stored) is asked for again,
// a little later each time, until it loads or a newer frame replaces it.
$("thumb").addEventListener("error", () => {
  const s = state.session;
  if (!s || !s.last_frame || s.last_frame !== state.lastFrame || state.thumbTries >= 20) return;
  state.thumbTries += 1;
  const wanted = s.last_frame;
  setTimeout(() => {
    if (state.session && state.session.last_frame === wanted) $("thumb").src = thumbUrl(state.session, state.thumbTries);
  }, Math.min(5000, 250 * 2 ** Math.min(state.thumbTries, 5)));
});

// After a daemon restart no session is live: offer the unfinished ones, newest first.
function renderResumable(list, live) {
  state.resumable = list;
  const row = $("resumable-row"), sel = $("resumable");
  row.hidden = live || list.length === 0;
  const keep = list.includes(sel.value) ? sel.value : list[0];
  sel.replaceChildren(...list.map((id) => { const o = document.createElement("option"); o.value = o.textContent = id; return o; }));
  if (keep) sel.value = keep;
  return row.hidden ? null : sel.value;
}
$("resumable").addEventListener("change", queueRefresh);

// One prompt box for whoever asks: the session, or a calibration.
function renderPrompt() {
  const prompt = (state.session && state.session.prompt) || (state.calibration && state.calibration.prompt);
  $("prompt").hidden = !prompt;
  if (prompt) { $("prompt-message").textContent = prompt.message; $("prompt-confirm").dataset.id = prompt.id; }
}

function renderCalibration(c) {
  state.calibration = c;
  const pill = $("calibration-state");
  pill.textContent = c ? c.state : "idle"; pill.className = "pill " + (c ? c.state : "idle");
  $("calibration-id").textContent = c ? `${c.id} · ${c.kind}` : "none";
  $("calibration-info").textContent = c ? `${c.frames_shot} of ${c.shots} frames` : "";
  let result = "";
  if (c && c.refused) result = "refused: " + c.refused;
  else if (c && c.error) result = c.error;
  else if (c && c.figures) result = Object.entries(c.figures).filter(([, v]) => !Array.isArray(v) || v.length <= 3)
    .map(([k, v]) => `${k} ${Array.isArray(v) ? v.map((x) => +x.toFixed(3)).join(" ") : +(+v).toFixed(4)}`).join(", ");
  $("calibration-result").textContent = result;
  $("btn-calibration-abort").disabled = !(c && c.state === "running");
}

function renderRig(rig) {
  $("device").textContent = rig.device || "";
  const ls = $("link-state");
  ls.textContent = rig.connected ? "online" : "offline";
  ls.className = "pill " + (rig.connected ? "online" : "offline");
  const body = $("rig-table").querySelector("tbody");
  body.replaceChildren();
  for (const j of rig.joints || []) {
    const tr = document.createElement("tr");
    const es = j.endstop === null || j.endstop === undefined ? "–" : (j.endstop ? "triggered" : "open");
    tr.innerHTML = `<td>${j.id}</td><td>${j.steps ?? "–"}</td><td>${j.degrees === null || j.degrees === undefined ? "–" : j.degrees.toFixed(3)}</td><td class="${j.endstop ? "hit" : ""}">${es}</td>`;
    body.appendChild(tr);
  }
  $("light").textContent = rig.light === null || rig.light === undefined ? "" : `light ${rig.light ? "on" : "off"}`;
}

// The camera check (docs/camera.md): on load and on the button, not on every event (it
// opens the camera).
async function checkCamera() {
  try {
    const cam = await api("GET", "/api/camera");
    $("camera-model").textContent = cam.model ? `${cam.model} (${cam.trigger})` : "";
    const st = $("camera-state");
    st.textContent = !cam.configured ? "none" : cam.error ? "not answering" : cam.refused ? "refused" : "ok";
    st.className = "pill " + (cam.refused || cam.error ? "paused" : cam.configured ? "running" : "");
    const list = $("camera-check");
    list.innerHTML = "";
    const lines = cam.error ? [{ level: "refuse", message: cam.error }] : cam.check.filter((i) => i.level !== "ok");
    for (const item of lines) {
      const li = document.createElement("li");
      li.className = item.level;
      li.textContent = `${item.level}: ${item.message}`;
      list.appendChild(li);
    }
  } catch (e) { say(e.message); }
}
$("btn-camera").addEventListener("click", checkCamera);
checkCamera();

async function refresh() {
  state.refreshQueued = false;
  try {
    const cur = await api("GET", "/api/sessions/current");
    const offered = renderResumable(cur.resumable || [], !!cur.session);
    renderSession(cur.session || (offered ? await api("GET", `/api/sessions/${encodeURIComponent(offered)}`) : null));
  } catch (e) { say(e.message); }
  try { renderCalibration((await api("GET", "/api/calibrations/current")).calibration); } catch (e) { say(e.message); }
  renderPrompt();
  try { renderRig(await api("GET", "/api/rig")); } catch (e) { /* rig busy or offline */ }
}

function queueRefresh() {
  if (state.refreshQueued) return;
  state.refreshQueued = true;
  setTimeout(refresh, 250);  // many events in a burst make one refresh
}

// --- controls -----------------------------------------------------------------------
async function control(verb) {
  if (!state.session) return;
  try { await api("POST", `/api/sessions/${encodeURIComponent(state.session.id)}/${verb}`); say(verb + " sent"); }
  catch (e) { say(e.message); }
  queueRefresh();
}
$("btn-pause").addEventListener("click", () => control("pause"));
$("btn-resume").addEventListener("click", () => control("resume"));
$("btn-abort").addEventListener("click", () => { if (confirm("Abort this session?")) control("abort"); });
$("prompt-confirm").addEventListener("click", async (ev) => {
  try { await api("POST", `/api/prompts/${ev.target.dataset.id}/confirm`); } catch (e) { say(e.message); }
  queueRefresh();
});
$("new-calibration").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  const body = { kind: $("calibration-kind").value };
  if ($("calibration-name").value.trim()) body.name = $("calibration-name").value.trim();
  try { const c = await api("POST", "/api/calibrations", body); say(`calibration ${c.id} (${c.kind}) started`); }
  catch (e) { say(e.message); }
  queueRefresh();
});
$("btn-calibration-abort").addEventListener("click", async () => {
  if (!state.calibration || !confirm("Abort this calibration?")) return;
  try { await api("POST", `/api/calibrations/${encodeURIComponent(state.calibration.id)}/abort`); }
  catch (e) { say(e.message); }
  queueRefresh();
});
$("new-session").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  try {
    say("planning…");
    const plan = await api("POST", "/api/plans", { scheme: $("scheme").value.trim() });
    const sess = await api("POST", "/api/sessions", { plan_id: plan.id });
    await api("POST", `/api/sessions/${encodeURIComponent(sess.id)}/start`);
    say(`session ${sess.id} started (${plan.summary.captures} captures)`);
  } catch (e) { say(e.message); }
  queueRefresh();
});

// --- the event stream (EventSource reconnects by itself, sending Last-Event-ID) ------
function follow() {
  const es = new EventSource("/api/events");
  es.onmessage = queueRefresh;
  es.onerror = () => { $("link-state").textContent = "reconnecting"; };
  es.onopen = queueRefresh;
}

refresh();
follow();
setInterval(queueRefresh, 5000);  // elapsed time and ETA move between events too
