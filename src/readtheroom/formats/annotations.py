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
from collections.abc import Collection
from pathlib import Path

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


def validate_annotations(
    df: pd.DataFrame, source: str, known_episodes: Collection[str] | None = None
) -> pd.DataFrame:
    missing = [c for c in ANNOTATION_COLUMNS if c not in df.columns]
    if missing:
        raise FormatError(
            f"{source}: annotations lack column(s) {', '.join(missing)}; "
            "see docs/formats.md for the annotations CSV schema"
        )
    out = df.copy()
    for col, vocab in _VOCAB.items():
        out[col] = out[col].fillna("none" if col != "decision" else "probe").astype(str).str.strip()
        bad = sorted(set(out[col]) - set(vocab))
        if bad:
            raise FormatError(
                f"{source}: column {col!r} has unknown value(s) {', '.join(map(repr, bad[:5]))}; "
                f"allowed: {', '.join(vocab)}"
            )
    for col in ("t_start_s", "t_end_s"):
        out[col] = pd.to_numeric(out[col], errors="coerce")
        if out[col].isna().any():
            raise FormatError(f"{source}: column {col!r} must be a number of seconds in every row")
    if (out["t_end_s"] <= out["t_start_s"]).any():
        raise FormatError(f"{source}: some rows have t_end_s <= t_start_s")
    out["episode_id"] = out["episode_id"].astype(str)
    out["annotator"] = out["annotator"].astype(str)
    out["person_id"] = pd.to_numeric(out["person_id"], errors="coerce")
    if out["person_id"].isna().any():
        raise FormatError(f"{source}: column 'person_id' must be an integer track id in every row")
    out["person_id"] = out["person_id"].astype("int64")
    if known_episodes is not None:
        unknown = sorted(set(out["episode_id"]) - set(known_episodes))
        if unknown:
            raise FormatError(
                f"{source}: annotations name episode(s) not in the dataset: "
                f"{', '.join(unknown[:5])}; fix the episode_id column or the manifest"
            )
    return out.sort_values(["episode_id", "person_id", "annotator", "t_start_s"]).reset_index(
        drop=True
    )


def read_annotations(
    path: str | os.PathLike[str], known_episodes: Collection[str] | None = None
) -> pd.DataFrame:
    p = Path(path)
    if not p.is_file():
        raise FormatError(f"{p}: annotations file not found")
    try:
        df = pd.read_csv(p, dtype={"episode_id": str, "annotator": str})
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise FormatError(f"{p}: not a readable CSV ({err})") from err
    return validate_annotations(df, str(p), known_episodes)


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
