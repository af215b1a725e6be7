"""Import and export of the 2 s interval annotations (schema: docs/formats.md).

Builds on :mod:`readtheroom.formats.annotations` (which reads, writes and validates the
CSV): agreement between two annotators, the earliest-decision merge, export of the labels
made in the review page, and a template for a recording prefilled from a run's events.
"""

from __future__ import annotations

import io
import math
import os
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from readtheroom.errors import FormatError
from readtheroom.evaluation.agreement import decision_kappa, decision_timing_kappa
from readtheroom.evaluation.rundir import RunDir
from readtheroom.evaluation.verdicts import VerdictStore
from readtheroom.formats.annotations import (
    ANNOTATION_COLUMNS,
    MERGED,
    read_annotations,
    validate_annotations,
    write_annotations,
)
from readtheroom.formats.merge import decision_timing, merge_earliest

INTERVAL_S = 2.0
PREAMBLE_OF_KIND = {"gaze": "gaze-shift", "proxemic": "proxemic-entry"}


@dataclass(frozen=True)
class Agreement:
    first: str
    second: str
    intervals: int
    people: int
    timing_kappa: float
    decision_kappa: float
    mean_timing_gap_s: float  # mean |decision timing a - b| over people both decided

    def __str__(self) -> str:
        return (
            f"annotators {self.first} vs {self.second}: {self.intervals} shared intervals, "
            f"{self.people} people\n"
            f"  Cohen's kappa, decision timing: {self.timing_kappa:.3f}\n"
            f"  Cohen's kappa, decision label:  {self.decision_kappa:.3f}\n"
            f"  mean decision-timing gap:       {self.mean_timing_gap_s:.2f} s"
        )


def _pick(df: pd.DataFrame, name: str, source: str) -> pd.DataFrame:
    if (df["annotator"] == name).any():
        return df[df["annotator"] == name]
    names = sorted(df["annotator"].unique())
    if len(names) == 1:
        return df.assign(annotator=name)
    raise FormatError(
        f"{source}: no annotator {name!r} (has: {', '.join(names)}); pass --first/--second"
    )


def load_pair(
    a: str | os.PathLike[str], b: str | os.PathLike[str] | None, first: str, second: str
) -> pd.DataFrame:
    """One frame holding both annotators: from one file with both, or one file each (a
    single-annotator file is relabelled with the name given)."""
    df_a = read_annotations(a)
    if b is None:
        for name in (first, second):
            if not (df_a["annotator"] == name).any():
                raise FormatError(
                    f"{a}: no annotator {name!r} (has: {', '.join(sorted(df_a['annotator'].unique()))}); "
                    "pass --first/--second or a second file"
                )
        return df_a
    df_b = read_annotations(b)
    return pd.concat([_pick(df_a, first, str(a)), _pick(df_b, second, str(b))], ignore_index=True)


def agreement(df: pd.DataFrame, first: str = "a", second: str = "b") -> Agreement:
    gaps = []
    people = 0
    for _key, rows in df[df["annotator"].isin([first, second])].groupby(
        ["episode_id", "person_id"]
    ):
        ta = decision_timing(rows[rows["annotator"] == first])
        tb = decision_timing(rows[rows["annotator"] == second])
        people += 1
        if math.isfinite(ta) and math.isfinite(tb):
            gaps.append(abs(ta - tb))
    keys = ["episode_id", "person_id", "t_start_s"]
    shared = pd.merge(
        df[df["annotator"] == first][keys], df[df["annotator"] == second][keys], on=keys
    )
    return Agreement(
        first,
        second,
        len(shared),
        people,
        decision_timing_kappa(df, first, second),
        decision_kappa(df, first, second),
        sum(gaps) / len(gaps) if gaps else float("nan"),
    )


def merge_file(
    src: str | os.PathLike[str],
    out: str | os.PathLike[str],
    annotators: tuple[str, ...] = ("a", "b"),
    keep_originals: bool = True,
) -> pd.DataFrame:
    """Write OUT with the earliest-decision merge of SRC's annotators as ``merged`` rows
    (and, by default, the original rows too); an existing ``merged`` set is replaced."""
    df = read_annotations(src)
    present = [a for a in annotators if (df["annotator"] == a).any()]
    if len(present) < 2:
        raise FormatError(
            f"{src}: merge needs two annotators among {', '.join(annotators)} "
            f"(has: {', '.join(sorted(df['annotator'].unique()))}); pass --annotators"
        )
    merged = merge_earliest(df, present)
    originals = df[df["annotator"] != MERGED] if keep_originals else df.iloc[0:0]
    result = pd.concat([originals, merged], ignore_index=True)
    write_annotations(out, result)
    return result


def labels_frame(store: VerdictStore, recording: str | None = None) -> pd.DataFrame:
    """The interval labels made in the review page, validated against the schema."""
    df = store.labels(recording)
    return validate_annotations(df, str(store.path)) if len(df) else df


def labels_csv(store: VerdictStore, recording: str | None = None) -> str:
    df = labels_frame(store, recording)
    buf = io.StringIO()
    df.loc[:, list(ANNOTATION_COLUMNS)].to_csv(buf, index=False, float_format="%.3f")
    return buf.getvalue()


def export_labels(
    store: VerdictStore, out: str | os.PathLike[str], recording: str | None = None
) -> int:
    df = labels_frame(store, recording)
    if df.empty:
        raise FormatError(
            f"{store.path}: no interval labels{f' for {recording!r}' if recording else ''}; "
            "annotate in the review page's Annotate tab first"
        )
    write_annotations(out, df)
    return len(df)


def template_from_run(run: RunDir, annotator: str = "a") -> pd.DataFrame:
    """2 s interval rows for every (episode, track) of the run's events, the preamble
    prefilled where an event fired, everything else none/probe, for an annotator to fill
    in (the events export converted to the annotations schema)."""
    rows = []
    by_person: dict[tuple[str, int], list[tuple[float, str]]] = {}
    for it in run.items:
        ep = it.episode or str(it.event.get("recording") or "recording")
        t = float(it.event.get("t_trigger_s", it.event.get("t_end_s", 0.0)))
        pre = PREAMBLE_OF_KIND.get(it.kind, "none")
        by_person.setdefault((ep, int(it.event.get("track_id", 0))), []).append((t, pre))
    for (ep, pid), fired in sorted(by_person.items()):
        end_s = max(t for t, _ in fired) + 2 * INTERVAL_S
        n = math.ceil(end_s / INTERVAL_S)
        for i in range(n):
            t0 = i * INTERVAL_S
            pres = [p for t, p in fired if t0 <= t < t0 + INTERVAL_S]
            rows.append(
                {
                    "episode_id": ep,
                    "person_id": pid,
                    "annotator": annotator,
                    "t_start_s": t0,
                    "t_end_s": t0 + INTERVAL_S,
                    "preamble": pres[0] if pres else "none",
                    "cue": "none",
                    "signal": "none",
                    "decision": "probe",
                }
            )
    if not rows:
        raise FormatError(f"{run.root}: the run has no events to make a template from")
    return validate_annotations(pd.DataFrame(rows), str(run.root))


def write_template(run: RunDir, out: str | Path, annotator: str = "a") -> int:
    df = template_from_run(run, annotator)
    write_annotations(out, df)
    return len(df)
