// The review page: one event at a time, every verdict saved at once (see docs/review.md).
"use strict";
const TOKEN = document.querySelector('meta[name="review-token"]').content;
const $ = (id) => document.getElementById(id);
let items = [];
let cur = 0;

function status(msg, err) {
  const s = $("status");
  s.textContent = msg;
  s.className = err ? "err" : "";
}

async function post(url, body) {
  const r = await fetch(url, {
    method: "POST",
    headers: { "Content-Type": "application/json", "X-Review-Token": TOKEN },
    body: JSON.stringify(body),
  });
  const data = await r.json();
  if (!r.ok) throw new Error(data.error || r.statusText);
  return data;
}

function el(tag, cls, text) {
  const e = document.createElement(tag);
  if (cls) e.className = cls;
  if (text !== undefined && text !== null) e.textContent = String(text);
  return e;
}

function verdictOf(it) {
  return it.verdict || { key: it.key, log_correct: null, invented: null, action: null, excluded: false, note: "" };
}

function judged(v) {
  return v && (v.log_correct !== null || v.action !== null || v.invented !== null);
}

// What a reviewer looks for in the list: which recording, which person, and when.
function eventLabel(it) {
  const who = it.track_id === null || it.track_id === undefined ? "?" : `p${it.track_id}`;
  const when = typeof it.t_trigger_s === "number" ? `${it.t_trigger_s.toFixed(1)} s` : "–";
  return `${it.episode ? it.episode + " · " : ""}${who} · ${when}`;
}

function renderList() {
  const ol = $("event-list");
  ol.replaceChildren();
  items.forEach((it, i) => {
    const li = el("li", i === cur ? "current" : "");
    li.dataset.index = i;
    li.append(el("span", "", eventLabel(it)));
    li.title = it.key;
    const v = it.verdict;
    const badge = el("span", "badge", `${it.kind[0]} · ${it.action || "-"}`);
    if (v && v.excluded) {
      badge.classList.add("excluded");
      badge.textContent += " · excluded";
    } else if (judged(v)) {
      badge.classList.add("done");
      badge.textContent += " ✓";
    }
    li.append(badge);
    li.addEventListener("click", () => show(i));
    ol.append(li);
  });
  const done = items.filter((it) => judged(it.verdict) || (it.verdict && it.verdict.excluded)).length;
  $("progress").textContent = `${done}/${items.length} reviewed`;
}

function renderVerdict() {
  const v = verdictOf(items[cur]);
  document.querySelectorAll("[data-log]").forEach((b) => {
    b.classList.toggle("on", v.log_correct !== null && Number(v.log_correct) === Number(b.dataset.log));
  });
  document.querySelectorAll("[data-action]").forEach((b) => b.classList.toggle("on", v.action === b.dataset.action));
  $("invented").textContent = v.invented === null ? "–" : v.invented;
  $("exclude").classList.toggle("on", !!v.excluded);
  if (document.activeElement !== $("note")) $("note").value = v.note || "";
}

function show(i) {
  if (!items.length) return;
  cur = Math.max(0, Math.min(items.length - 1, i));
  const it = items[cur];
  location.hash = encodeURIComponent(it.key);
  $("ev-title").textContent = it.key;
  const tags = $("ev-tags");
  tags.replaceChildren(
    el("span", `tag ${it.kind}`, it.kind),
    el("span", "tag", `track ${it.track_id}`),
    el("span", "tag", `t = ${it.t_trigger_s} s`),
    el("span", "tag", it.strategy),
    el("span", "tag", `intent: ${it.intent ?? "-"}`),
    el("span", "tag", `uncertainty: ${it.uncertainty ?? "-"}`),
  );
  if (it.deferred) tags.append(el("span", "tag deferred", "probe from uncertainty"));
  $("ev-action").textContent = it.action || "-";
  $("ev-just").textContent = it.justification ? `— ${it.justification}` : "";
  $("ev-synthesis").textContent = it.synthesis || "";
  $("ev-contradictions").textContent = it.contradictions || "(none)";
  const an = $("analyses");
  an.replaceChildren();
  (it.analyses || []).forEach((a, k) => {
    const d = el("div", "an");
    const intent = (it.analysis_intents || [])[k];
    d.append(el("h4", "", `analysis ${k + 1}${intent ? " · " + intent : ""}`), el("div", "", a));
    an.append(d);
  });
  const video = $("clip");
  if (it.clip_url) {
    if (video.getAttribute("src") !== it.clip_url) video.src = it.clip_url;
    const can = video.canPlayType('video/mp4; codecs="avc1.42E01E"');
    $("clip-status").textContent = can ? "" : "this browser reports it cannot play H.264";
  } else {
    video.removeAttribute("src");
    video.load();
    $("clip-status").textContent = "no clip for this event";
  }
  renderVerdict();
  renderList();
  const li = document.querySelector("#event-list li.current");
  if (li) li.scrollIntoView({ block: "nearest" });
}

// Saves go out one at a time, in order (a threaded server could otherwise apply two quick
// key presses out of order); a reply only replaces the local verdict if nothing newer
// was typed meanwhile.
let queue = Promise.resolve();
let edits = 0;

function save(change) {
  const it = items[cur];
  const v = { ...verdictOf(it), ...change, key: it.key };
  it.verdict = v;
  const mine = ++edits;
  renderVerdict();
  renderList();
  queue = queue.then(async () => {
    try {
      const saved = await post("/api/verdict", v);
      if (mine === edits) {
        it.verdict = saved;
        status(`saved ${it.key}`);
      }
    } catch (e) {
      status(`NOT saved: ${e.message}`, true);
    }
  });
  return queue;
}

function invented(delta) {
  const v = verdictOf(items[cur]);
  save({ invented: Math.max(0, (v.invented ?? 0) + delta) });
}

function togglePlay(video) {
  if (video.paused) video.play().catch((e) => status(`cannot play: ${e.message}`, true));
  else video.pause();
}

document.addEventListener("keydown", (ev) => {
  if (ev.target.tagName === "TEXTAREA" || ev.target.tagName === "INPUT" || ev.target.tagName === "SELECT") {
    if (ev.key === "Escape") ev.target.blur();
    return;
  }
  if (ev.ctrlKey || ev.metaKey || ev.altKey) return;
  const annotating = !$("annotate-view").hidden;
  if (ev.key === " ") {
    ev.preventDefault();
    togglePlay(annotating ? $("ann-video") : $("clip"));
    return;
  }
  if (annotating) {
    if (annotateKey(ev)) ev.preventDefault();
    return;
  }
  if (!items.length) return;
  const keys = {
    j: () => show(cur + 1),
    k: () => show(cur - 1),
    c: () => save({ log_correct: true }),
    x: () => save({ log_correct: false }),
    1: () => save({ action: "right" }),
    2: () => save({ action: "wrong" }),
    3: () => save({ action: "ambiguous" }),
    "+": () => invented(1),
    "=": () => invented(1),
    "-": () => invented(-1),
    e: () => save({ excluded: !verdictOf(items[cur]).excluded }),
    n: () => $("note").focus(),
  };
  const f = keys[ev.key];
  if (f) {
    ev.preventDefault();
    f();
  }
});

document.querySelectorAll("[data-log]").forEach((b) => b.addEventListener("click", () => save({ log_correct: b.dataset.log === "1" })));
document.querySelectorAll("[data-action]").forEach((b) => b.addEventListener("click", () => save({ action: b.dataset.action })));
$("inv-plus").addEventListener("click", () => invented(1));
$("inv-minus").addEventListener("click", () => invented(-1));
$("exclude").addEventListener("click", () => save({ excluded: !verdictOf(items[cur]).excluded }));
$("note").addEventListener("change", () => save({ note: $("note").value }));
$("clip").addEventListener("error", () => {
  const err = $("clip").error;
  $("clip-status").textContent = `clip failed to load (MediaError ${err ? err.code : "?"})`;
});

// -- annotate a recording, person by person -------------------------------------------
// Rows are the saved intervals of the chosen person (free length or grid) and the 2 s grid
// intervals not yet labelled; a grid row that overlaps a saved interval is blocked (the
// annotations CSV refuses overlaps). Keys: see the table on the page and docs/review.md.
const PREAMBLES = ["none", "gaze-shift", "proxemic-entry"];
const CUES = ["none", "wave", "posture-change", "look-away", "continue-activity"];
const SIGNALS = ["none", "request", "reject", "ignoring", "unaware"];
const DECISIONS = ["probe", "approach", "leave"];
const COLUMNS = [["preamble", PREAMBLES, "q"], ["cue", CUES, "w"], ["signal", SIGNALS, "e"], ["decision", DECISIONS, "r"]];
const GRID_S = 2;
const EPS = 1e-6;
let recordings = [];
let annRows = [];
let selT0 = null; // start of the selected row (kept across rebuilds)
let col = 0; // the label column the digit keys set
let openStart = null; // start of an interval being marked with `i`
let track = null; // boxes of the recording: {frames: [{t, a, b}], ...columns}

const roundMs = (t) => Math.round(t * 1000) / 1000;
// Key presses that change labels run one after another, each on the table the previous
// one left (a quick `i`, `2` labels the interval just made, not the one before it).
let annQueue = Promise.resolve();
function enqueue(f) {
  annQueue = annQueue.then(f).catch((e) => status(`NOT saved: ${e.message}`, true));
  return annQueue;
}

function annKey() {
  const rec = recordings[$("ann-recording").selectedIndex];
  return { rec, person: Number($("ann-person").value || 0), annotator: $("ann-annotator").value || "a" };
}

function rowsFor(saved, dur) {
  const rows = saved.map((l) => ({ t0: l.t_start_s, t1: l.t_end_s, saved: l, free: Math.abs(l.t_start_s / GRID_S - Math.round(l.t_start_s / GRID_S)) > EPS || Math.abs(l.t_end_s - l.t_start_s - GRID_S) > EPS }));
  const n = Math.ceil(dur / GRID_S - EPS);
  for (let i = 0; i < n; i++) {
    const t0 = GRID_S * i;
    if (saved.some((l) => Math.abs(l.t_start_s - t0) < EPS)) continue;
    const blocked = saved.some((l) => l.t_start_s < t0 + GRID_S - EPS && l.t_end_s > t0 + EPS);
    rows.push({ t0, t1: t0 + GRID_S, saved: null, free: false, blocked });
  }
  return rows.sort((a, b) => a.t0 - b.t0);
}

// "0–2 s" for a grid row, "2.50–3.50 s" for a free one
function span(t0, t1) {
  const whole = Number.isInteger(t0) && Number.isInteger(t1);
  return whole ? `${t0}–${t1} s` : `${t0.toFixed(2)}–${t1.toFixed(2)} s`;
}

// Call only from the queue (enqueue), so that a rebuild never races a label change.
async function buildAnnTable() {
  const { rec, person, annotator } = annKey();
  const tbody = document.querySelector("#ann-table tbody");
  if (!rec) return;
  $("ann-export").href = `/api/annotations.csv?recording=${encodeURIComponent(rec.name)}`;
  const dur = $("ann-video").duration;
  if (!isFinite(dur) || dur <= 0) return;
  const r = await fetch(`/api/labels?recording=${encodeURIComponent(rec.name)}`);
  const saved = (await r.json()).filter((l) => l.person_id === person && l.annotator === annotator);
  annRows = rowsFor(saved, dur);
  tbody.replaceChildren();
  annRows.forEach((row) => {
    const tr = el("tr", [row.free ? "free" : "", row.blocked ? "blocked" : "", row.t0 === selT0 ? "sel" : ""].join(" ").trim());
    tr.dataset.t0 = row.t0;
    tr.dataset.t1 = row.t1;
    const td = el("td", "", span(row.t0, row.t1));
    td.addEventListener("click", () => { select(row.t0); playRow(row); });
    tr.append(td);
    for (const [name, vocab] of COLUMNS) {
      const sel = el("select");
      sel.dataset.col = name;
      vocab.forEach((v) => sel.append(el("option", "", v)));
      sel.value = (row.saved && row.saved[name]) || vocab[0];
      sel.disabled = !!row.blocked;
      sel.addEventListener("change", () => enqueue(() => saveRow(row, { [name]: sel.value })));
      const cell = el("td");
      cell.append(sel);
      tr.append(cell);
    }
    tbody.append(tr);
  });
  renderValues();
}

function renderValues() {
  document.querySelectorAll("#ann-table th").forEach((th, i) => th.classList.toggle("col-on", i === col + 1));
  const [name, vocab, key] = COLUMNS[col];
  $("ann-values").textContent = `${name} (${key}): ` + vocab.map((v, i) => `${i + 1} ${v}`).join(" · ");
}

function select(t0) {
  selT0 = t0;
  document.querySelectorAll("#ann-table tbody tr").forEach((tr) => {
    tr.classList.toggle("sel", Number(tr.dataset.t0) === t0);
    if (Number(tr.dataset.t0) === t0) tr.scrollIntoView({ block: "nearest" });
  });
}

function selectedRow() {
  return annRows.find((r) => r.t0 === selT0) || null;
}

function playRow(row) {
  const video = $("ann-video");
  video.currentTime = row.t0;
  video.play().catch(() => {});
}

async function saveRow(row, change) {
  const { rec, person, annotator } = annKey();
  const body = { recording: rec.name, person_id: person, annotator, t_start_s: row.t0, t_end_s: row.t1 };
  for (const [name, vocab] of COLUMNS) body[name] = (row.saved && row.saved[name]) || vocab[0];
  Object.assign(body, change);
  try {
    await post("/api/label", body);
    status(`saved label ${rec.name} p${person} ${span(row.t0, row.t1)}`);
  } catch (e) {
    status(`NOT saved: ${e.message}`, true);
  }
  selT0 = row.t0;
  await buildAnnTable();
}

async function deleteRow(row) {
  if (!row || !row.saved) return;
  const { rec, person, annotator } = annKey();
  try {
    await post("/api/label/delete", { recording: rec.name, person_id: person, annotator, t_start_s: row.t0 });
    status(`deleted label ${rec.name} p${person} ${span(row.t0, row.t1)}`);
  } catch (e) {
    status(`NOT deleted: ${e.message}`, true);
  }
  await buildAnnTable();
}

function markInterval() {
  const t = roundMs($("ann-video").currentTime);
  if (openStart === null) {
    openStart = t;
    $("ann-open").textContent = `interval from ${t.toFixed(2)} s… (i to end, Esc to drop)`;
    return;
  }
  const [t0, t1] = openStart <= t ? [openStart, t] : [t, openStart];
  openStart = null;
  $("ann-open").textContent = "";
  if (t1 - t0 < 0.05) {
    status("NOT saved: an interval needs two different times (play or seek, then i)", true);
    return;
  }
  col = 0;
  enqueue(() => saveRow({ t0, t1, saved: null }, {}));
}

function gridRowHere() {
  const t = $("ann-video").currentTime;
  enqueue(() => {
    const row = annRows.find((r) => !r.free && t >= r.t0 - EPS && t < r.t1 - EPS);
    if (row && row.blocked) status("the 2 s interval here overlaps a labelled one", true);
    else if (row) select(row.t0);
  });
}

function moveSelection(step) {
  const open = annRows.filter((r) => !r.blocked); // a blocked grid row cannot be labelled
  if (!open.length) return;
  let i = open.findIndex((r) => r.t0 === selT0);
  i = i < 0 ? (step > 0 ? 0 : open.length - 1) : Math.max(0, Math.min(open.length - 1, i + step));
  select(open[i].t0);
  $("ann-video").currentTime = open[i].t0;
}

function setValue(digit) {
  const [name, vocab] = COLUMNS[col];
  enqueue(async () => {
    const row = selectedRow();
    if (digit < 1 || digit > vocab.length) return;
    if (!row || row.blocked) {
      status("select an interval first (i to mark one, g for the 2 s one here, j/k)", true);
      return;
    }
    await saveRow(row, { [name]: vocab[digit - 1] });
  });
}

function stepTrack(step) {
  const { rec, person } = annKey();
  const people = (rec && rec.people) || [];
  if (!people.length) return;
  let i = people.indexOf(person);
  i = i < 0 ? 0 : (i + step + people.length) % people.length;
  setPerson(people[i]);
}

function setPerson(id) {
  $("ann-person").value = id;
  selT0 = null;
  renderTrackChips();
  drawBoxes();
  enqueue(buildAnnTable);
}

function renderTrackChips() {
  const { rec, person } = annKey();
  $("ann-tracks").replaceChildren(...((rec && rec.people) || []).map((id) => {
    const b = el("button", id === person ? "on" : "", `p${id}`);
    b.addEventListener("click", () => setPerson(id));
    return b;
  }));
}

function seek(ds) {
  const video = $("ann-video");
  const t = Math.max(0, Math.min(video.duration || 0, video.currentTime + ds));
  video.currentTime = t;
  $("ann-time").textContent = `${t.toFixed(2)} s`;
}

function annotateKey(ev) {
  const fps = (track && track.fps) || 15;
  const keys = {
    ArrowLeft: () => seek(ev.shiftKey ? -GRID_S : -0.5),
    ArrowRight: () => seek(ev.shiftKey ? GRID_S : 0.5),
    Home: () => seek(-Infinity),
    End: () => seek(Infinity),
    ",": () => seek(-1 / fps),
    ".": () => seek(1 / fps),
    "[": () => stepTrack(-1),
    "]": () => stepTrack(1),
    i: markInterval,
    g: gridRowHere,
    j: () => enqueue(() => moveSelection(1)),
    k: () => enqueue(() => moveSelection(-1)),
    Enter: () => { const row = selectedRow(); if (row) playRow(row); },
    x: () => enqueue(() => deleteRow(selectedRow())),
    Delete: () => enqueue(() => deleteRow(selectedRow())),
    Backspace: () => enqueue(() => deleteRow(selectedRow())),
    Escape: () => { openStart = null; $("ann-open").textContent = ""; },
  };
  COLUMNS.forEach(([, , key], i) => { keys[key] = () => { col = i; renderValues(); }; });
  for (let d = 1; d <= 5; d++) keys[String(d)] = () => setValue(d);
  const f = keys[ev.key];
  if (!f) return false;
  f();
  return true;
}

// -- the boxes of the recording's tracks, drawn over the video ---------------------------
function indexTrack(data) {
  const frames = [];
  const t = data.t_s || [];
  for (let i = 0; i < t.length; i++) {
    if (!frames.length || frames[frames.length - 1].t !== t[i]) frames.push({ t: t[i], a: i, b: i + 1 });
    else frames[frames.length - 1].b = i + 1;
  }
  return { ...data, frames };
}

function boxesAt(t) {
  if (!track || !track.frames.length) return [];
  const f = track.frames;
  let lo = 0;
  let hi = f.length - 1;
  while (lo < hi) { // the last frame at or before t (plus half a frame of slack)
    const mid = (lo + hi + 1) >> 1;
    if (f[mid].t <= t + 0.5 / (track.fps || 15)) lo = mid; else hi = mid - 1;
  }
  const fr = f[lo];
  if (Math.abs(fr.t - t) > 1.5 / (track.fps || 15)) return []; // nobody tracked in this frame
  const out = [];
  for (let i = fr.a; i < fr.b; i++) out.push({ id: track.track_id[i], x1: track.x1[i], y1: track.y1[i], x2: track.x2[i], y2: track.y2[i] });
  return out;
}

function drawBoxes() {
  const video = $("ann-video");
  const canvas = $("ann-overlay");
  const w = video.clientWidth;
  const h = video.clientHeight;
  if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
  const ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, w, h);
  $("ann-time").textContent = `${video.currentTime.toFixed(2)} s`;
  if (!track || !video.videoWidth || !track.width_px) { canvas.dataset.boxes = ""; return; }
  const scale = Math.min(w / video.videoWidth, h / video.videoHeight);
  const ox = (w - video.videoWidth * scale) / 2;
  const oy = (h - video.videoHeight * scale) / 2;
  const k = (scale * video.videoWidth) / track.width_px;
  const { person } = annKey();
  const boxes = boxesAt(video.currentTime);
  ctx.font = "bold 13px system-ui, sans-serif";
  for (const b of boxes) {
    const on = b.id === person;
    const x = ox + b.x1 * k;
    const y = oy + b.y1 * k;
    ctx.lineWidth = on ? 3 : 1.5;
    ctx.strokeStyle = on ? "#ffb300" : "rgba(255,255,255,0.85)";
    ctx.strokeRect(x, y, (b.x2 - b.x1) * k, (b.y2 - b.y1) * k);
    const label = `p${b.id}`;
    ctx.fillStyle = on ? "#ffb300" : "rgba(38,50,56,0.8)";
    ctx.fillRect(x, y - 16, ctx.measureText(label).width + 8, 16);
    ctx.fillStyle = on ? "#000" : "#fff";
    ctx.fillText(label, x + 4, y - 4);
  }
  canvas.dataset.boxes = boxes.map((b) => b.id).join(",");
}

function drawLoop() {
  drawBoxes();
  const video = $("ann-video");
  if (video.paused) return;
  if (video.requestVideoFrameCallback) video.requestVideoFrameCallback(drawLoop);
  else requestAnimationFrame(drawLoop);
}

function pickBoxAt(ev) {
  const video = $("ann-video");
  if (!track || !video.videoWidth) return;
  const r = video.getBoundingClientRect();
  const scale = Math.min(r.width / video.videoWidth, r.height / video.videoHeight);
  const k = (scale * video.videoWidth) / track.width_px;
  const x = (ev.clientX - r.left - (r.width - video.videoWidth * scale) / 2) / k;
  const y = (ev.clientY - r.top - (r.height - video.videoHeight * scale) / 2) / k;
  const hit = boxesAt(video.currentTime).find((b) => x >= b.x1 && x <= b.x2 && y >= b.y1 && y <= b.y2);
  if (hit) { ev.preventDefault(); setPerson(hit.id); }
}

let opened = null;
function openAnnotate() {
  opened = opened || (async () => {
    recordings = await (await fetch("/api/recordings")).json();
    const sel = $("ann-recording");
    recordings.forEach((r) => sel.append(el("option", "", r.name)));
    await loadRecording();
  })();
  return opened;
}

async function loadRecording() {
  const { rec } = annKey();
  if (!rec) return;
  const people = rec.people || [];
  $("ann-people").replaceChildren(...people.map((p) => { const o = el("option"); o.value = p; return o; }));
  if (people.length) $("ann-person").value = people[0];
  $("ann-hint").hidden = !rec.hint;
  $("ann-hint").textContent = rec.hint || "";
  selT0 = null;
  openStart = null;
  track = null;
  renderTrackChips();
  if (rec.keypoints) {
    const r = await fetch(`/api/tracks?recording=${encodeURIComponent(rec.name)}`);
    track = indexTrack(await r.json());
  }
  $("ann-video").src = rec.url;
}

$("ann-recording").addEventListener("change", () => { $("ann-recording").blur(); loadRecording(); });
$("ann-person").addEventListener("change", () => setPerson(Number($("ann-person").value || 0)));
$("ann-annotator").addEventListener("change", () => enqueue(buildAnnTable));
$("ann-video").addEventListener("loadedmetadata", () => { enqueue(buildAnnTable); drawBoxes(); });
$("ann-video").addEventListener("play", drawLoop);
["seeked", "pause", "loadeddata"].forEach((e) => $("ann-video").addEventListener(e, drawBoxes));
$("ann-video").addEventListener("click", pickBoxAt);
window.addEventListener("resize", drawBoxes);
function markNow() {
  const t = $("ann-video").currentTime;
  document.querySelectorAll("#ann-table tbody tr").forEach((tr) => {
    tr.classList.toggle("now", t >= Number(tr.dataset.t0) && t < Number(tr.dataset.t1));
  });
}
$("ann-video").addEventListener("seeked", markNow);
$("ann-video").addEventListener("timeupdate", () => {
  markNow();
  if ($("ann-video").paused) drawBoxes();
});

function tab(name) {
  $("review-view").hidden = name !== "review";
  $("annotate-view").hidden = name !== "annotate";
  $("tab-review").classList.toggle("active", name === "review");
  $("tab-annotate").classList.toggle("active", name === "annotate");
  if (name === "annotate") openAnnotate();
}
$("tab-review").addEventListener("click", () => tab("review"));
$("tab-annotate").addEventListener("click", () => tab("annotate"));

async function init() {
  const r = await fetch("/api/events");
  const data = await r.json();
  items = data.items;
  if (data.mode === "dataset") {
    // a dataset folder: nothing to review, its episodes to annotate
    $("tab-review").hidden = true;
    tab("annotate");
    await openAnnotate();
    document.body.dataset.ready = "1";
    return;
  }
  const want = decodeURIComponent(location.hash.slice(1));
  const at = items.findIndex((it) => it.key === want);
  if (items.length) show(at >= 0 ? at : 0);
  else status("this run has no events");
  document.body.dataset.ready = "1";
}
init().catch((e) => status(`failed to load events: ${e.message}`, true));
