// The sampling study card: start a study on a processed dataset, follow its progress on
// the event stream, link its report, and compare the pre-scan's render with a reduced
// database's: side by side, and in one frame with a wipe, a flip and the VDP map over it.
// It builds its own card (index.html only holds the empty section) and talks to
// /api/studies; the token is the one the page keeps (app.js).
"use strict";

(function studyCard() {
  const card = document.getElementById("study-card");
  if (!card) return;
  card.innerHTML = `
    <h2>Sampling study <span id="study-id" class="muted">none</span></h2>
    <div class="state-row"><span id="study-state" class="pill">idle</span>
      <span id="study-step" class="muted"></span></div>
    <div class="progress"><div id="study-progress"></div></div>
    <form id="new-study" class="new-session">
      <label>Dataset <input id="study-dataset" size="14" list="study-datasets" aria-label="study dataset"></label>
      <datalist id="study-datasets"></datalist>
      <label>Scene <select id="study-scene" aria-label="study scene">
        <option value="sphere">sphere</option><option value="patch">patch</option></select></label>
      <label>Frame <select id="study-frame" aria-label="study frame">
        <option value="1920x1080">1920×1080 (thesis)</option><option value="960x540">960×540</option>
        <option value="480x270">480×270 (preview)</option></select></label>
      <button id="btn-study" type="submit">Study</button>
    </form>
    <p id="study-message" class="muted" role="status"></p>
    <div id="study-result" hidden>
      <p><a id="study-report" target="_blank" rel="noopener">the report</a>
        · chosen <b id="study-chosen"></b></p>
      <label>Compare the pre-scan with <select id="study-db" aria-label="reduced database"></select></label>
      <div class="study-side">
        <figure><img id="study-side-full" alt="pre-scan render"><figcaption>BTF (pre-scan)</figcaption></figure>
        <figure><img id="study-side-reduced" alt="reduced render"><figcaption id="study-side-caption"></figcaption></figure>
      </div>
      <div id="study-viewer" class="study-viewer" data-showing="wipe">
        <img id="study-full" alt="pre-scan render">
        <img id="study-reduced" alt="reduced render">
        <img id="study-vdp" alt="VDP probability map">
      </div>
      <div class="study-controls">
        <label>wipe <input id="study-wipe" type="range" min="0" max="100" value="50" aria-label="wipe"></label>
        <button id="study-flip" type="button">flip</button>
        <label>VDP map <input id="study-vdp-opacity" type="range" min="0" max="100" value="0" aria-label="VDP map opacity"></label>
      </div>
    </div>`;

  const $s = (id) => document.getElementById(id);
  let current = null;   // the study shown
  let report = null;    // its report.json

  function token() { return localStorage.getItem("btfrig-token") || ""; }

  async function call(method, path, body) {
    const headers = { "Accept": "application/json" };
    if (token()) headers["Authorization"] = "Bearer " + token();
    if (body !== undefined) headers["Content-Type"] = "application/json";
    const r = await fetch(path, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
    const data = await r.json().catch(() => null);
    if (!r.ok) {
      const d = data && data.detail;
      throw new Error(`${r.status}: ${typeof d === "string" ? d : Array.isArray(d) ? d.map((e) => e.reason || e.msg).join("; ") : r.statusText}`);
    }
    return data;
  }

  function fileUrl(name) { return `/api/studies/${encodeURIComponent(current)}/files/${encodeURIComponent(name)}`; }

  function showState(s) {
    current = s.id;
    $s("study-id").textContent = s.id;
    $s("study-state").textContent = s.state;
    $s("study-state").className = "pill " + s.state;
    $s("study-step").textContent = s.state === "failed" ? (s.error || "") : s.step || "";
    const share = s.total ? Math.min(1, s.done / s.total) : 0;
    $s("study-progress").style.width = (s.state === "done" ? 100 : 100 * share).toFixed(1) + "%";
    if (s.state === "done" && (!report || report.__id !== s.id)) loadReport(s);
  }

  async function loadReport(s) {
    report = await call("GET", `/api/studies/${encodeURIComponent(s.id)}/report`);
    report.__id = s.id;
    $s("study-report").href = s.report;
    $s("study-chosen").textContent = report.chosen.name;
    const select = $s("study-db");
    select.replaceChildren(...Object.keys(report.images.vdp).map((name) => new Option(name, name)));
    select.value = report.chosen.name in report.images.vdp ? report.chosen.name : select.options[0].value;
    $s("study-result").hidden = false;
    showDatabase();
  }

  function showDatabase() {
    const name = $s("study-db").value;
    const full = fileUrl(report.images.renders["BTF"]);
    const reduced = fileUrl(report.images.renders[name]);
    $s("study-side-full").src = $s("study-full").src = full;
    $s("study-side-reduced").src = $s("study-reduced").src = reduced;
    $s("study-vdp").src = fileUrl(report.images.vdp[name]);
    const d = report.databases.find((x) => x.name === name);
    $s("study-side-caption").textContent = `${name}: VDP share ${d.figures.vdp_p75_share.toFixed(4)}, SSIM ${d.figures.ssim.toFixed(4)}`;
    wipe();
  }

  function wipe() {
    const viewer = $s("study-viewer");
    viewer.dataset.showing = "wipe";
    // the reduced render covers the frame right of the wipe line
    $s("study-reduced").style.clipPath = `inset(0 0 0 ${$s("study-wipe").value}%)`;
  }

  function flip() {
    const viewer = $s("study-viewer");
    const next = viewer.dataset.showing === "reduced" ? "full" : "reduced";
    viewer.dataset.showing = next;
    $s("study-reduced").style.clipPath = next === "reduced" ? "inset(0 0 0 0)" : "inset(0 0 0 100%)";
  }

  $s("study-wipe").addEventListener("input", wipe);
  $s("study-flip").addEventListener("click", flip);
  $s("study-db").addEventListener("change", showDatabase);
  $s("study-vdp-opacity").addEventListener("input", () => {
    $s("study-vdp").style.opacity = String($s("study-vdp-opacity").value / 100);
  });
  $s("new-study").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    try {
      report = null;
      $s("study-result").hidden = true;
      const frame = $s("study-frame").value.split("x").map(Number);
      showState(await call("POST", "/api/studies", { dataset: $s("study-dataset").value.trim(),
                                                     scene: $s("study-scene").value, resolution: frame }));
      $s("study-message").textContent = "";
    } catch (e) { $s("study-message").textContent = e.message; }
  });

  async function refresh(id) {
    try { showState(await call("GET", `/api/studies/${encodeURIComponent(id)}`)); }
    catch (e) { $s("study-message").textContent = e.message; }
  }

  (async function start() {
    try {
      const datasets = await call("GET", "/api/datasets");
      $s("study-datasets").replaceChildren(...datasets.map((d) => new Option(d.id, d.id)));
      const studies = await call("GET", "/api/studies");
      if (studies.length) showState(studies[studies.length - 1]);
    } catch (e) { /* the page says so elsewhere when the daemon is away */ }
    const es = new EventSource("/api/events");
    es.onmessage = (m) => {
      const ev = JSON.parse(m.data);
      // The stream replays the daemon's past events first: progress counts only for the
      // study shown while it runs; an end is checked against the daemon's state.
      if (ev.type === "study_progress" && ev.study === current && $s("study-state").textContent === "running") {
        showState({ id: ev.study, state: "running", step: ev.step, done: ev.done, total: ev.total });
      } else if (ev.type === "study_ended" && (ev.study === current || current === null)) {
        refresh(ev.study);
      }
    };
  })();
})();
