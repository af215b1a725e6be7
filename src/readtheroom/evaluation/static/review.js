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
  if (annotating || !items.length) return;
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

// -- annotate a recording ------------------------------------------------------------
const PREAMBLES = ["none", "gaze-shift", "proxemic-entry"];
const CUES = ["none", "wave", "posture-change", "look-away", "continue-activity"];
const SIGNALS = ["none", "request", "reject", "ignoring", "unaware"];
const DECISIONS = ["probe", "approach", "leave"];
let recordings = [];

function annKey() {
  const rec = recordings[$("ann-recording").selectedIndex];
  return { rec, person: Number($("ann-person").value || 0), annotator: $("ann-annotator").value || "a" };
}

async function buildAnnTable() {
  const { rec, person, annotator } = annKey();
  const tbody = document.querySelector("#ann-table tbody");
  tbody.replaceChildren();
  if (!rec) return;
  $("ann-export").href = `/api/annotations.csv?recording=${encodeURIComponent(rec.name)}`;
  const video = $("ann-video");
  const dur = video.duration;
  if (!isFinite(dur) || dur <= 0) return;
  const r = await fetch(`/api/labels?recording=${encodeURIComponent(rec.name)}`);
  const saved = (await r.json()).filter((l) => l.person_id === person && l.annotator === annotator);
  const n = Math.ceil(dur / 2);
  for (let i = 0; i < n; i++) {
    const t0 = 2 * i;
    const have = saved.find((l) => Math.abs(l.t_start_s - t0) < 1e-6) || {};
    const tr = el("tr");
    tr.dataset.t0 = t0;
    const td = el("td", "", `${t0}–${t0 + 2} s`);
    td.addEventListener("click", () => { video.currentTime = t0; video.play().catch(() => {}); });
    tr.append(td);
    for (const [col, vocab] of [["preamble", PREAMBLES], ["cue", CUES], ["signal", SIGNALS], ["decision", DECISIONS]]) {
      const sel = el("select");
      sel.dataset.col = col;
      vocab.forEach((v) => sel.append(el("option", "", v)));
      sel.value = have[col] || vocab[0];
      sel.addEventListener("change", () => saveLabel(tr));
      const cell = el("td");
      cell.append(sel);
      tr.append(cell);
    }
    tbody.append(tr);
  }
}

async function saveLabel(tr) {
  const { rec, person, annotator } = annKey();
  const t0 = Number(tr.dataset.t0);
  const body = { recording: rec.name, person_id: person, annotator, t_start_s: t0, t_end_s: t0 + 2 };
  tr.querySelectorAll("select").forEach((s) => { body[s.dataset.col] = s.value; });
  try {
    await post("/api/label", body);
    status(`saved label ${rec.name} ${t0}s`);
  } catch (e) {
    status(`NOT saved: ${e.message}`, true);
  }
}

async function openAnnotate() {
  if (!recordings.length) {
    recordings = await (await fetch("/api/recordings")).json();
    const sel = $("ann-recording");
    recordings.forEach((r) => sel.append(el("option", "", r.name)));
    loadRecording();
  }
}

function loadRecording() {
  const { rec } = annKey();
  if (!rec) return;
  const people = rec.people || [];
  $("ann-people").replaceChildren(...people.map((p) => { const o = el("option"); o.value = p; return o; }));
  if (people.length) $("ann-person").value = people[0];
  $("ann-video").src = rec.url;
}

$("ann-recording").addEventListener("change", loadRecording);
$("ann-person").addEventListener("change", buildAnnTable);
$("ann-annotator").addEventListener("change", buildAnnTable);
$("ann-video").addEventListener("loadedmetadata", buildAnnTable);
$("ann-video").addEventListener("timeupdate", () => {
  const t = $("ann-video").currentTime;
  document.querySelectorAll("#ann-table tbody tr").forEach((tr) => {
    const t0 = Number(tr.dataset.t0);
    tr.classList.toggle("now", t >= t0 && t < t0 + 2);
  });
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
  const want = decodeURIComponent(location.hash.slice(1));
  const at = items.findIndex((it) => it.key === want);
  if (items.length) show(at >= 0 ? at : 0);
  else status("this run has no events");
  document.body.dataset.ready = "1";
}
init().catch((e) => status(`failed to load events: ${e.message}`, true));
