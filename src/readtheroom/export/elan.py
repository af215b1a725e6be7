"""ELAN ``.eaf`` exchange of the 2 s interval annotations (docs/formats.md, docs/export.md).

One EAF file per episode (an EAF document annotates one recording). Its tiers, per
person and annotator, one per label column, each with a controlled vocabulary:

- ``p3 decision (a)``: every 2 s interval with its decision (probe | approach | leave);
  this tier carries the interval grid;
- ``p3 preamble (a)``, ``p3 cue (a)``, ``p3 signal (a)``: only the intervals whose value
  is not ``none`` (gaze-shift / proxemic-entry, wave ..., request ...).

Tiers carry ``PARTICIPANT="p3"`` and ``ANNOTATOR="a"``; the episode id is a header
property. Reading rebuilds one CSV row per decision-tier interval, the other tiers'
values matched to it (``none`` where a tier has none), so CSV -> EAF -> CSV is lossless
at the CSV's millisecond precision. Written with the standard library (EAF 3.0).
"""

from __future__ import annotations

import logging
import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from datetime import UTC, datetime
from pathlib import Path

import pandas as pd

from readtheroom.atomic import atomic_open
from readtheroom.errors import FormatError
from readtheroom.formats.annotations import (
    ANNOTATION_COLUMNS,
    CUES,
    DECISIONS,
    PREAMBLES,
    SIGNALS,
    validate_annotations,
)

log = logging.getLogger(__name__)

EPISODE_PROPERTY = "readtheroom:episode_id"
GRID = "decision"  # the tier holding every interval
LABELS: dict[str, tuple[str, ...]] = {
    "decision": DECISIONS,
    "preamble": PREAMBLES,
    "cue": CUES,
    "signal": SIGNALS,
}
_LANG = "und"
_XSI = "http://www.w3.org/2001/XMLSchema-instance"


def tier_id(person_id: int, label: str, annotator: str) -> str:
    return f"p{person_id} {label} ({annotator})"


def _ms(t_s: float, source: str) -> int:
    ms = round(t_s * 1000)
    if abs(ms - t_s * 1000) > 1e-3:
        raise FormatError(
            f"{source}: time {t_s!r} s is not a whole millisecond; ELAN stores milliseconds, "
            "round the t_start_s / t_end_s columns to 3 decimals"
        )
    return ms


def _check_unique(df: pd.DataFrame, source: str) -> None:
    dup = df.duplicated(subset=["episode_id", "person_id", "annotator", "t_start_s"])
    if dup.any():
        r = df[dup].iloc[0]
        raise FormatError(
            f"{source}: two rows for episode {r['episode_id']} person {r['person_id']} "
            f"annotator {r['annotator']} at {r['t_start_s']} s; keep one row per interval"
        )


def _vocabularies(root: ET.Element) -> None:
    for label in LABELS:
        ET.SubElement(
            root,
            "LINGUISTIC_TYPE",
            LINGUISTIC_TYPE_ID=label,
            TIME_ALIGNABLE="true",
            GRAPHIC_REFERENCES="false",
            CONTROLLED_VOCABULARY_REF=label,
        )
    ET.SubElement(
        root,
        "LANGUAGE",
        LANG_DEF="http://cdb.iso.org/lg/CDB-00130975-001",
        LANG_ID=_LANG,
        LANG_LABEL="undetermined (und)",
    )
    for label, values in LABELS.items():
        cv = ET.SubElement(root, "CONTROLLED_VOCABULARY", CV_ID=label)
        ET.SubElement(cv, "DESCRIPTION", LANG_REF=_LANG).text = f"readtheroom {label}"
        for v in values:
            if v == "none":
                continue  # no annotation is "none"
            entry = ET.SubElement(cv, "CV_ENTRY_ML", CVE_ID=f"{label}-{v}")
            ET.SubElement(entry, "CVE_VALUE", LANG_REF=_LANG).text = v


def episode_document(
    df: pd.DataFrame, episode_id: str, media: str | None = None, source: str = "annotations"
) -> ET.ElementTree[ET.Element]:
    """The EAF document of one episode's rows (already validated)."""
    rows = df[df["episode_id"] == episode_id].sort_values(
        ["person_id", "annotator", "t_start_s"], kind="stable"
    )
    root = ET.Element(
        "ANNOTATION_DOCUMENT",
        {
            "AUTHOR": "readtheroom",
            "DATE": datetime.now(UTC).replace(microsecond=0).isoformat(),
            "FORMAT": "3.0",
            "VERSION": "3.0",
            f"{{{_XSI}}}noNamespaceSchemaLocation": "http://www.mpi.nl/tools/elan/EAFv3.0.xsd",
        },
    )
    header = ET.SubElement(root, "HEADER", MEDIA_FILE="", TIME_UNITS="milliseconds")
    if media:
        url = Path(media).resolve().as_uri() if "://" not in media else media
        mime = "video/mp4" if url.lower().endswith((".mp4", ".m4v")) else "video/*"
        ET.SubElement(header, "MEDIA_DESCRIPTOR", MEDIA_URL=url, MIME_TYPE=mime)
    ET.SubElement(header, "PROPERTY", NAME=EPISODE_PROPERTY).text = episode_id
    times = sorted({_ms(float(t), source) for col in ("t_start_s", "t_end_s") for t in rows[col]})
    slot = {ms: f"ts{i}" for i, ms in enumerate(times, 1)}
    order = ET.SubElement(root, "TIME_ORDER")
    for ms, sid in slot.items():
        ET.SubElement(order, "TIME_SLOT", TIME_SLOT_ID=sid, TIME_VALUE=str(ms))
    n = 0
    for (pid, annotator), group in rows.groupby(["person_id", "annotator"], sort=True):
        for label in LABELS:
            tier = ET.SubElement(
                root,
                "TIER",
                TIER_ID=tier_id(int(str(pid)), label, str(annotator)),
                PARTICIPANT=f"p{pid}",
                ANNOTATOR=str(annotator),
                LINGUISTIC_TYPE_REF=label,
            )
            for t0, t1, value in zip(
                group["t_start_s"], group["t_end_s"], group[label], strict=True
            ):
                if value == "none":
                    continue
                n += 1
                ann = ET.SubElement(ET.SubElement(tier, "ANNOTATION"), "ALIGNABLE_ANNOTATION")
                ann.set("ANNOTATION_ID", f"a{n}")
                ann.set("TIME_SLOT_REF1", slot[_ms(float(t0), source)])
                ann.set("TIME_SLOT_REF2", slot[_ms(float(t1), source)])
                cve = f"{label}-{value}"
                ann.set("CVE_REF", cve)
                ET.SubElement(ann, "ANNOTATION_VALUE").text = str(value)
    ET.SubElement(header, "PROPERTY", NAME="lastUsedAnnotationId").text = str(n)
    _vocabularies(root)
    ET.indent(root)
    return ET.ElementTree(root)


def write_eaf(
    df: pd.DataFrame,
    out: str | os.PathLike[str],
    media: str | None = None,
    source: str = "annotations",
) -> list[Path]:
    """Write ``df`` (annotations rows) as EAF: ``out`` itself for one episode (a path
    ending in .eaf), else one ``<episode_id>.eaf`` per episode in the folder ``out``."""
    rows = validate_annotations(df, source)
    if rows.empty:
        raise FormatError(f"{source}: no annotation rows to write")
    _check_unique(rows, source)
    episodes = sorted(rows["episode_id"].unique())
    target = Path(out)
    if target.suffix == ".eaf":
        if len(episodes) > 1:
            raise FormatError(
                f"{source}: {len(episodes)} episodes need one .eaf each; pass a folder as --out "
                "(or --recording to export one)"
            )
        paths = [target]
    else:
        target.mkdir(parents=True, exist_ok=True)
        paths = [target / f"{_safe(ep)}.eaf" for ep in episodes]
    if media and len(episodes) > 1:
        raise FormatError("--media names one video; export one episode at a time with it")
    for ep, path in zip(episodes, paths, strict=True):
        doc = episode_document(rows, ep, media, source)
        with atomic_open(path, "wb") as fh:
            doc.write(fh, encoding="UTF-8", xml_declaration=True)
    return paths


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name) or "episode"


def _person(value: str | None, where: str) -> int:
    m = re.fullmatch(r"p?(-?\d+)", (value or "").strip())
    if not m:
        raise FormatError(f"{where}: PARTICIPANT {value!r} is not a person id like 'p3'")
    return int(m.group(1))


def read_eaf(path: str | os.PathLike[str]) -> pd.DataFrame:
    """The annotations rows of one EAF file written by :func:`write_eaf` (or edited in
    ELAN along its tiers), validated against the annotations schema."""
    p = Path(path)
    if not p.is_file():
        raise FormatError(f"{p}: ELAN file not found")
    try:
        root = ET.parse(p).getroot()
    except ET.ParseError as err:
        raise FormatError(f"{p}: not valid XML ({err})") from err
    if root.tag != "ANNOTATION_DOCUMENT":
        raise FormatError(f"{p}: not an ELAN .eaf file (root element {root.tag!r})")
    episode = (
        next(
            (
                (e.text or "").strip()
                for e in root.iterfind("HEADER/PROPERTY")
                if e.get("NAME") == EPISODE_PROPERTY
            ),
            "",
        )
        or p.stem
    )
    slots: dict[str, int] = {}
    for ts in root.iterfind("TIME_ORDER/TIME_SLOT"):
        if ts.get("TIME_VALUE") is None:
            continue  # unaligned slot: annotations using it are rejected below
        slots[str(ts.get("TIME_SLOT_ID"))] = int(str(ts.get("TIME_VALUE")))
    labels: dict[tuple[int, str], dict[str, dict[tuple[int, int], str]]] = {}
    for tier in root.iterfind("TIER"):
        name = str(tier.get("TIER_ID"))
        label = tier.get("LINGUISTIC_TYPE_REF")
        if label not in LABELS or tier.get("ANNOTATOR") is None:
            log.warning("%s: tier %r is not a readtheroom label tier; skipped", p, name)
            continue
        key = (_person(tier.get("PARTICIPANT"), f"{p}: tier {name!r}"), str(tier.get("ANNOTATOR")))
        values = labels.setdefault(key, {}).setdefault(label, {})
        for ann in tier.iterfind("ANNOTATION/ALIGNABLE_ANNOTATION"):
            refs = (ann.get("TIME_SLOT_REF1"), ann.get("TIME_SLOT_REF2"))
            if any(r not in slots for r in refs):
                raise FormatError(
                    f"{p}: tier {name!r} annotation {ann.get('ANNOTATION_ID')} has an "
                    "unaligned time slot; align it in ELAN"
                )
            span = (slots[str(refs[0])], slots[str(refs[1])])
            values[span] = (ann.findtext("ANNOTATION_VALUE") or "").strip()
    return validate_annotations(pd.DataFrame(_rows(labels, episode, p)), str(p))


def _rows(
    labels: dict[tuple[int, str], dict[str, dict[tuple[int, int], str]]],
    episode: str,
    path: Path,
) -> list[dict[str, object]]:
    rows: list[dict[str, object]] = []
    for (pid, annotator), tiers in sorted(labels.items()):
        grid = tiers.get(GRID, {})
        for label, values in tiers.items():
            off = sorted(set(values) - set(grid))
            if off:
                t0, t1 = off[0]
                raise FormatError(
                    f"{path}: tier {tier_id(pid, label, annotator)!r} has an annotation at "
                    f"{t0}-{t1} ms with no interval on {tier_id(pid, GRID, annotator)!r}; "
                    "align it to the decision tier's intervals"
                )
        for t0, t1 in sorted(grid):
            row: dict[str, object] = {
                "episode_id": episode,
                "person_id": pid,
                "annotator": annotator,
                "t_start_s": t0 / 1000,
                "t_end_s": t1 / 1000,
            }
            for label in LABELS:
                row[label] = tiers.get(label, {}).get((t0, t1), "none")
            rows.append(row)
    if not rows:
        raise FormatError(f"{path}: no decision tier with intervals; nothing to import")
    return [{c: r[c] for c in ANNOTATION_COLUMNS} for r in rows]


def read_eafs(paths: Iterable[str | os.PathLike[str]]) -> pd.DataFrame:
    frames = [read_eaf(p) for p in paths]
    if not frames:
        raise FormatError("no .eaf files given")
    return validate_annotations(pd.concat(frames, ignore_index=True), "the .eaf files")
