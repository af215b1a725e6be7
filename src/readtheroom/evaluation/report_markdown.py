"""The little Markdown the report embeds (``comparison.md`` of ``eval stage1``) as HTML:
pipe tables become tables, ``#`` lines headings, other lines paragraphs. Not a Markdown
implementation; enough that a paper table reads as a table, not as raw pipes."""

from __future__ import annotations

import html
import re

_RULE = re.compile(r"^\|?\s*:?-{3,}:?\s*(\|\s*:?-{3,}:?\s*)*\|?\s*$")
_NUMBER = re.compile(r"^[-+]?\d+(\.\d+)?(%| s| m)?$")


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def _cell(tag: str, text: str) -> str:
    num = " class=n" if tag == "td" and _NUMBER.match(text) else ""
    return f"<{tag}{num}>{html.escape(text)}</{tag}>"


def _table(rows: list[str]) -> str:
    head, body = _cells(rows[0]), [_cells(r) for r in rows[2:]]
    out = ["<table><tr>", *(_cell("th", h) for h in head), "</tr>"]
    for r in body:
        out += ["<tr>", *(_cell("td", c) for c in r), "</tr>"]
    out.append("</table>")
    return "".join(out)


def markdown_html(text: str) -> str:
    lines = text.splitlines()
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.lstrip().startswith("|") and i + 1 < len(lines) and _RULE.match(lines[i + 1]):
            j = i + 2
            while j < len(lines) and lines[j].lstrip().startswith("|"):
                j += 1
            out.append(_table(lines[i:j]))
            i = j
            continue
        m = re.match(r"^(#{1,4})\s+(.*)$", line)
        if m:
            level = min(len(m.group(1)) + 2, 6)  # under the report's own h2
            out.append(f"<h{level}>{html.escape(m.group(2))}</h{level}>")
        elif line.strip():
            out.append(f"<p>{html.escape(line.strip())}</p>")
        i += 1
    return "".join(out)
