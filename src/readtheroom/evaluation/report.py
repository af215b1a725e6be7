"""``RUN_DIR/report.html``: one self-contained page per run.

Figures are embedded as base64 PNG; clips are embedded as ``data:video/mp4`` URIs while
their total stays under ``max_embed_mb`` (5 MB: the page plays anywhere, mailed or
copied), and beyond that referenced by their path relative to RUN_DIR (the page then
plays beside the run folder). It holds the Stage I figures the run contains (``*.png`` in
RUN_DIR, RUN_DIR/figures/ or RUN_DIR/stage1/, the folder to give ``readtheroom eval stage1 --out``),
its comparison table (rendered as a table) and metrics JSON if present, per-person
timelines (:mod:`.timeline`), the
Stage II table and confusion matrices, and one card per event: clip, the K analyses,
contradictions, synthesis, action and the expert's verdict.
"""

from __future__ import annotations

import base64
import html
import io
import json
import logging
from pathlib import Path
from typing import Any

from readtheroom.atomic import write_text
from readtheroom.errors import EvaluationError, ReadTheRoomError
from readtheroom.evaluation.report_markdown import markdown_html
from readtheroom.evaluation.rundir import RunDir, RunItem
from readtheroom.evaluation.stage2 import GroundTruth, Stage2Metrics, stage2_metrics
from readtheroom.evaluation.timeline import TIMELINE_CSS, timeline_section
from readtheroom.evaluation.verdicts import VERDICTS_DB, Verdict, VerdictStore

log = logging.getLogger(__name__)

RUN_PROVENANCE = frozenset({"config", "inputs", "config_hashes", "created_unix_s"})
REPORT = "report.html"

_CSS = """
body{font:14px/1.4 system-ui,sans-serif;margin:1.5em auto;max-width:1200px;color:#222}
h1{font-size:1.5em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:1.5em}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:.25em .6em}
th{background:#f3f3f3}td.n{text-align:right}img.fig{max-width:100%;margin:.4em 0}
.card{border:1px solid #ccc;border-radius:6px;padding:.8em;margin:1em 0}
.card video{max-width:420px;float:right;margin:0 0 .5em 1em}
.an{display:grid;grid-template-columns:repeat(auto-fit,minmax(200px,1fr));gap:.4em;clear:both}
.an div{background:#f7f7f7;padding:.4em;font-size:12px;white-space:pre-wrap}
.card p{white-space:pre-wrap}
.tag{display:inline-block;padding:0 .5em;border-radius:3px;background:#eee;margin-right:.3em}
.right{background:#cfc}.wrong{background:#fcc}.ambiguous{background:#ffc}
"""


def _e(x: object) -> str:
    return html.escape(str(x))


def _png(fig: Any) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _round(x: object, digits: int) -> str:
    return f"{x:.{digits}f}" if isinstance(x, int | float) else "-"


def _img(b64: str, alt: str) -> str:
    return f'<img class="fig" alt="{_e(alt)}" src="data:image/png;base64,{b64}">'


def _confusion_figures(metrics: Stage2Metrics) -> list[str]:
    if not metrics.confusion:
        return []
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    out = []
    for strategy, mats in metrics.confusion.items():
        for name, conf in mats.items():
            fig, ax = plt.subplots(figsize=(3.6, 3.0))
            m = conf["matrix"]
            ax.imshow(m, cmap="Blues")
            labels = conf["labels"]
            ax.set_xticks(range(len(labels)), labels)
            ax.set_yticks(range(len(labels)), labels)
            ax.set_xlabel("predicted")
            ax.set_ylabel("ground truth")
            ax.set_title(f"{strategy}: {name}")
            top = max(max(row) for row in m) or 1
            for i, row in enumerate(m):
                for j, v in enumerate(row):
                    colour = "white" if v > top / 2 else "black"  # readable on dark cells
                    ax.text(j, i, str(v), ha="center", va="center", color=colour)
            out.append(_img(_png(fig), f"{strategy} {name} confusion matrix"))
            plt.close(fig)
    return out


def _stage1_section(run: RunDir) -> str:
    parts = []
    pngs = [
        p
        for d in (run.root, run.root / "figures", run.root / "stage1")
        if d.is_dir()
        for p in sorted(d.glob("*.png"))
    ]
    for p in pngs:
        parts.append(
            f"<figure>{_img(base64.b64encode(p.read_bytes()).decode(), p.name)}"
            f"<figcaption>{_e(p.name)}</figcaption></figure>"
        )
    # `readtheroom eval stage1 ... --out RUN_DIR/stage1` writes comparison.md and metrics.json
    md = run.root / "stage1" / "comparison.md"
    if md.is_file():
        parts.append(markdown_html(md.read_text(encoding="utf-8")[:20000]))
    for m1 in (run.root / "metrics_stage1.json", run.root / "stage1" / "metrics.json"):
        if not m1.is_file():
            continue
        try:
            text = json.dumps(json.loads(m1.read_text()), indent=2)
        except (json.JSONDecodeError, UnicodeDecodeError):
            log.warning("%s: not valid JSON, left out of the report", m1)
            continue
        parts.append(
            f"<details><summary>{_e(m1.name)}</summary><pre>{_e(text[:20000])}</pre></details>"
        )
    return "".join(parts) or "<p>No Stage I figures in this run.</p>"


def _table(metrics: Stage2Metrics) -> str:
    def pct(k: int, n: int) -> str:
        return f"{k}/{n} ({100 * k / n:.0f}%)" if n else "-"

    head = (
        "<tr><th>strategy</th><th>trigger</th><th>calls</th><th>excluded</th>"
        "<th>intent accuracy</th><th>behaviour log accuracy (expert)</th>"
        "<th>behaviours grounded</th><th>action accuracy</th><th>ambiguous</th>"
        "<th>invented behaviours (events)</th><th>probes from uncertainty</th>"
        "<th>appropriate</th><th>failed</th><th>judged by</th></tr>"
    )
    rows = [
        f"<tr><td>{_e(g['strategy'])}</td><td>{_e(g['kind'])}</td><td class=n>{g['calls']}</td>"
        f"<td class=n>{g['excluded']}</td><td>{pct(g['intent_correct'], g['intent_judged'])}</td>"
        f"<td>{pct(g['log_correct'], g['log_judged'])}</td>"
        f"<td>{pct(g['behaviours_grounded'], g['behaviours_described'])}</td>"
        f"<td>{pct(g['action_right'], g['action_judged'])}</td>"
        f"<td class=n>{g['action_ambiguous']}</td>"
        f"<td class=n>{g['invented_total']} ({g['events_with_invented']})</td>"
        f"<td class=n>{g['deferred']}</td><td class=n>{g['deferred_appropriate']}</td>"
        f"<td class=n>{g['failed']}</td><td>{_e(', '.join(f'{k} {v}' for k, v in sorted(g['sources'].items())))}</td></tr>"
        for g in metrics.groups
    ]
    return f"<table>{head}{''.join(rows)}</table>"


def _clip_src(run: RunDir, item: RunItem, embed: bool) -> str | None:
    rel = item.clip
    if rel is None or not (run.root / rel).is_file():
        return None
    if embed:
        data = base64.b64encode((run.root / rel).read_bytes()).decode("ascii")
        return f"data:video/mp4;base64,{data}"
    return Path(rel).as_posix()


def _card(run: RunDir, item: RunItem, verdict: Verdict | None, embed: bool) -> str:
    call = item.call or {}
    src = _clip_src(run, item, embed)
    video = (
        f'<video controls muted preload="metadata" src="{_e(src)}"></video>'
        if src
        else "<p><em>no clip</em></p>"
    )
    analyses = "".join(
        f"<div><b>analysis {i + 1}</b>\n{_e(a)}</div>"
        for i, a in enumerate(call.get("analyses") or [])
    )
    ev = item.event
    if verdict is not None and verdict.judged:
        log_v = {True: "log correct", False: "log incorrect", None: "log not judged"}[
            verdict.log_correct
        ]
        vtxt = (
            f'<span class="tag">{log_v}</span>'
            f'<span class="tag {_e(verdict.action or "")}">action {_e(verdict.action or "-")}</span>'
            f'<span class="tag">invented {_e(verdict.invented if verdict.invented is not None else "-")}</span>'
            + ('<span class="tag">excluded</span>' if verdict.excluded else "")
            + (f"<p>note: {_e(verdict.note)}</p>" if verdict.note else "")
        )
    else:
        vtxt = "<em>not reviewed</em>"
    return (
        f'<div class="card" id="{_e(item.key)}">{video}'
        f"<h3>{_e(item.key)} <small>{_e(item.kind)} · track {_e(ev.get('track_id', '?'))} · "
        f"t={_e(_round(ev.get('t_trigger_s'), 2))} s · {_e(item.strategy)}</small></h3>"
        f"<p><span class='tag'>intent: {_e(call.get('intent', '-'))}</span>"
        f"<span class='tag'>uncertainty: {_e(_round(call.get('uncertainty'), 2))}</span>"
        f"<span class='tag'>action: <b>{_e(call.get('action', '-'))}</b></span>"
        + ("<span class='tag'>deferred</span>" if call.get("deferred") else "")
        + f"</p><p><b>Synthesis.</b> {_e(call.get('synthesis', ''))}</p>"
        f"<p><b>Contradictions.</b> {_e(call.get('contradictions', ''))}</p>"
        f"<p><b>Justification.</b> {_e(call.get('justification', ''))}</p>"
        f"<div class='an'>{analyses}</div><p><b>Verdict.</b> {vtxt}</p></div>"
    )


def build_report(
    run: RunDir, metrics: Stage2Metrics | None = None, max_embed_mb: float = 5.0
) -> str:
    """The report page as a string."""
    store = VerdictStore(run.root) if (run.root / VERDICTS_DB).is_file() else None
    verdicts = store.all() if store is not None else {}
    if metrics is None:
        try:
            truth = GroundTruth.for_run(run)
        except ReadTheRoomError as err:  # a bad annotations file must not cost the report
            log.warning("report without ground truth: %s", err)
            truth = None
        try:
            metrics = stage2_metrics(run, store, truth)
        except EvaluationError:  # a Stage I-only run: no Stage II table
            metrics = Stage2Metrics([], [], {}, "none")
    clip_bytes = sum(
        (run.root / it.clip).stat().st_size
        for it in run.items
        if it.clip and (run.root / it.clip).is_file()
    )
    embed = clip_bytes <= max_embed_mb * 1e6
    cards = "".join(_card(run, it, verdicts.get(it.key), embed) for it in run.items if it.call)
    note = (
        ""
        if embed
        else f"<p>Clips ({clip_bytes / 1e6:.0f} MB) are linked relative to the run folder, "
        "not embedded: open this page from inside it.</p>"
    )
    # run.json's provenance (resolved config, input identities, time) is for resume, not
    # for the reader, and its time would make two identical runs' reports differ
    shown = {k: v for k, v in run.meta.items() if k not in RUN_PROVENANCE}
    meta = _e(json.dumps(shown)) if shown else "-"
    return (
        "<!doctype html><html><head><meta charset='utf-8'>"
        f"<title>readtheroom report: {_e(run.root.name)}</title><style>{_CSS}{TIMELINE_CSS}</style></head><body>"
        f"<h1>readtheroom run report: {_e(run.root.name)}</h1>"
        f"<p>{len(run.items)} events in {len(run.episodes)} recording(s); run: {meta}</p>"
        f"<h2>Stage I</h2>{_stage1_section(run)}"
        f"<h2>Stage II</h2><p>Judged by: {_e(metrics.truth_source)}.</p>{_table(metrics)}"
        f"{''.join(_confusion_figures(metrics))}"
        f"<h2>Timelines</h2>{timeline_section(run)}"
        f"<h2>Events</h2>{note}{cards or '<p>No Stage II calls.</p>'}</body></html>"
    )


def write_report(
    run: RunDir,
    metrics: Stage2Metrics | None = None,
    out: str | Path | None = None,
    max_embed_mb: float = 5.0,
) -> Path:
    path = Path(out) if out is not None else run.root / REPORT
    write_text(path, build_report(run, metrics, max_embed_mb))
    return path
