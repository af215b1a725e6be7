"""Annotations CSV: the paper's 2 s interval scheme (section "Expert Annotations").

One row per (episode, person, annotator, interval). Columns (see docs/formats.md):

``episode_id, person_id, annotator, t_start_s, t_end_s, preamble, cue, signal, decision``

- ``annotator``: any label (the simulator writes ``a``, ``b`` and ``merged``; a file
  with a single annotator may use any name).
- ``preamble``: gaze-shift | proxemic-entry | none
- ``cue``: wave | posture-change | look-away | continue-activity | none
- ``signal``: request | reject | ignoring | unaware | none
- ``decision``: probe | approach | leave. By design every interval before the decision
  timing is ``probe``.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from readtheroom.atomic import atomic_open
from readtheroom.errors import FormatError

PREAMBLES = ("gaze-shift", "proxemic-entry", "none")
CUES = ("wave", "posture-change", "look-away", "continue-activity", "none")
SIGNALS = ("request", "reject", "ignoring", "unaware", "none")
DECISIONS = ("probe", "approach", "leave")
ANNOTATION_COLUMNS = (
    "episode_id",
    "person_id",
    "annotator",
    "t_start_s",
    "t_end_s",
    "preamble",
    "cue",
    "signal",
    "decision",
)
_VOCAB = {"preamble": PREAMBLES, "cue": CUES, "signal": SIGNALS, "decision": DECISIONS}
MERGED = "merged"
# A blank vocabulary cell means the column's default.
_BLANK = {"preamble": "none", "cue": "none", "signal": "none", "decision": "probe"}
# Two intervals of one person and annotator may touch (end == next start) within this.
_TOUCH_S = 1e-6


@dataclass(frozen=True, slots=True)
class AnnotationColumn:
    """One column of the annotations CSV; the reader checks each against its spec and the
    fault-injection tests derive their bad files from these specs."""

    name: str
    kind: str  # text | integer | seconds | vocab
    vocab: tuple[str, ...] = ()


ANNOTATION_SCHEMA: tuple[AnnotationColumn, ...] = (
    AnnotationColumn("episode_id", "text"),
    AnnotationColumn("person_id", "integer"),
    AnnotationColumn("annotator", "text"),
    AnnotationColumn("t_start_s", "seconds"),
    AnnotationColumn("t_end_s", "seconds"),
    *(AnnotationColumn(name, "vocab", vocab) for name, vocab in _VOCAB.items()),
)
assert tuple(c.name for c in ANNOTATION_SCHEMA) == ANNOTATION_COLUMNS


def _column(raw: pd.Series, spec: AnnotationColumn, where: Callable[[int], str]) -> pd.Series:
    """The column parsed by its kind; the first bad cell raises naming its row."""

    def refuse(mask: pd.Series, what: str) -> None:
        if mask.any():
            i = int(np.flatnonzero(mask.to_numpy())[0])
            raise FormatError(f"{where(i)}: column {spec.name!r} {what}, got {raw.iloc[i]!r}")

    if spec.kind == "text":
        text = raw.astype("string").str.strip()
        refuse(text.isna() | (text == ""), "must not be blank")
        return text.astype(str)
    if spec.kind == "vocab":
        text = (
            raw.astype("string")
            .str.strip()
            .fillna(_BLANK[spec.name])
            .replace("", _BLANK[spec.name])
        )
        refuse(~text.isin(spec.vocab), f"must be one of {', '.join(spec.vocab)}")
        return text.astype(str)
    num = pd.to_numeric(raw, errors="coerce").astype("float64")
    if spec.kind == "integer":
        refuse(
            num.isna() | num.isin([np.inf, -np.inf]) | (num != num.round()),
            "must be a whole-number track id",
        )
        return num.astype("int64")
    refuse(num.isna(), "must be a number of seconds")
    refuse(num.isin([np.inf, -np.inf]) | (num < 0), "must be a finite time >= 0 s")
    return num


def validate_annotations(
    df: pd.DataFrame,
    source: str,
    known_episodes: Collection[str] | None = None,
    known_people: Mapping[str, Collection[int]] | None = None,
    first_line: int | None = None,
) -> pd.DataFrame:
    """Check every cell against :data:`ANNOTATION_SCHEMA` and the table's rules, and return
    the frame parsed and sorted. Duplicated and overlapping intervals (of one episode,
    person and annotator) are refused, never merged: which label holds is the annotator's
    call. ``known_people`` maps an episode to its person ids (episodes absent or with no
    people are not checked). ``first_line``: the CSV line of the first row, so that errors
    name lines; else they name rows (from 0)."""
    missing = [c for c in ANNOTATION_COLUMNS if c not in df.columns]
    if missing:
        raise FormatError(
            f"{source}: annotations lack column(s) {', '.join(missing)}; "
            "see docs/formats.md for the annotations CSV schema"
        )

    def where(i: int) -> str:
        return (
            f"{source}: line {first_line + i}" if first_line is not None else f"{source}: row {i}"
        )

    out = df.reset_index(drop=True).copy()
    for spec in ANNOTATION_SCHEMA:
        out[spec.name] = _column(out[spec.name], spec, where)
    reversed_ = out["t_end_s"] <= out["t_start_s"]
    if reversed_.any():
        i = int(np.flatnonzero(reversed_.to_numpy())[0])
        raise FormatError(
            f"{where(i)}: t_end_s {out['t_end_s'].iloc[i]:g} is not after "
            f"t_start_s {out['t_start_s'].iloc[i]:g}"
        )
    if known_episodes is not None:
        unknown = ~out["episode_id"].isin(set(known_episodes))
        if unknown.any():
            i = int(np.flatnonzero(unknown.to_numpy())[0])
            names = sorted(set(out.loc[unknown, "episode_id"]))
            raise FormatError(
                f"{where(i)}: annotations name episode(s) not in the dataset: "
                f"{', '.join(names[:5])}; fix the episode_id column or the manifest"
            )
    if known_people is not None:
        for i, (ep, pid) in enumerate(zip(out["episode_id"], out["person_id"], strict=True)):
            people = known_people.get(ep)
            if people and pid not in people:
                raise FormatError(
                    f"{where(i)}: person {pid} is not among episode {ep}'s people "
                    f"({', '.join(map(str, sorted(people)))}); fix person_id or the manifest"
                )
    _check_intervals(out, where)
    return out.sort_values(["episode_id", "person_id", "annotator", "t_start_s"]).reset_index(
        drop=True
    )


def _check_intervals(df: pd.DataFrame, where: Callable[[int], str]) -> None:
    """No two intervals of one (episode, person, annotator) share a start or overlap."""
    order = df.sort_values(["episode_id", "person_id", "annotator", "t_start_s"], kind="stable")
    same = (
        order[["episode_id", "person_id", "annotator"]].shift()
        == order[["episode_id", "person_id", "annotator"]]
    ).all(axis=1)
    prev_end = order["t_end_s"].shift()
    prev_start = order["t_start_s"].shift()
    rows = order.index.to_numpy()
    clash = (same & (order["t_start_s"] < prev_end - _TOUCH_S)).to_numpy()
    if clash.any():
        k = int(np.flatnonzero(clash)[0])
        a, b = int(rows[k - 1]), int(rows[k])
        r = order.iloc[k]
        kind = "duplicates" if order["t_start_s"].iloc[k] == prev_start.iloc[k] else "overlaps"
        raise FormatError(
            f"{where(max(a, b))}: interval {r['t_start_s']:g}-{r['t_end_s']:g} s of person "
            f"{r['person_id']} (episode {r['episode_id']}, annotator {r['annotator']}) {kind} "
            f"the one on {where(min(a, b)).rsplit(': ', 1)[-1]}; keep one label per moment"
        )


def read_annotations(
    path: str | os.PathLike[str],
    known_episodes: Collection[str] | None = None,
    known_people: Mapping[str, Collection[int]] | None = None,
) -> pd.DataFrame:
    """Read and validate an annotations CSV (UTF-8, with or without a byte-order mark)."""
    p = Path(path)
    if not p.is_file():
        raise FormatError(f"{p}: annotations file not found")
    try:
        df = pd.read_csv(p, dtype=str, keep_default_na=False, na_values=[""], encoding="utf-8-sig")
    except UnicodeDecodeError as err:
        raise FormatError(
            f"{p}: not UTF-8 text (byte {err.object[err.start : err.start + 1]!r} at offset "
            f"{err.start}); save the CSV as UTF-8"
        ) from err
    except (pd.errors.ParserError, pd.errors.EmptyDataError) as err:
        raise FormatError(f"{p}: not a readable CSV ({str(err).strip()})") from err
    return validate_annotations(df, str(p), known_episodes, known_people, first_line=2)


def write_annotations(path: str | os.PathLike[str], df: pd.DataFrame) -> None:
    out = validate_annotations(df, str(path))
    with atomic_open(path, "w") as fh:
        out.loc[:, list(ANNOTATION_COLUMNS)].to_csv(fh, index=False, float_format="%.3f")


def merged_view(df: pd.DataFrame) -> pd.DataFrame:
    """The rows to evaluate against: ``merged`` where present, else the only annotator."""
    if (df["annotator"] == MERGED).any():
        return df[df["annotator"] == MERGED].reset_index(drop=True)
    names = df["annotator"].unique()
    if len(names) > 1:
        raise FormatError(
            f"annotations hold {len(names)} annotators and no 'merged' rows; "
            "merge them first with `readtheroom annotations merge`"
        )
    return df.reset_index(drop=True)
