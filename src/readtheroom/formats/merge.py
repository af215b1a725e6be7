"""Merging two annotators' rows into one ``merged`` annotator, as in the paper's "Expert
Annotations" section: disagreements are resolved by taking the earlier decision timing.

It lives with the formats because the simulator writes merged rows and the evaluation
reads them; neither should import the other to do it.
"""

from __future__ import annotations

from collections.abc import Sequence

import pandas as pd

from readtheroom.formats.annotations import MERGED


def decision_timing(rows: pd.DataFrame) -> float:
    """Start of the first interval whose decision is not ``probe`` (inf when none)."""
    decided = rows.loc[rows["decision"] != "probe", "t_start_s"]
    return float(decided.min()) if len(decided) else float("inf")


def merge_earliest(df: pd.DataFrame, annotators: Sequence[str] = ("a", "b")) -> pd.DataFrame:
    """Per (episode, person), keep the rows of the annotator with the earlier decision
    timing (ties go to the first annotator), relabelled ``merged``."""
    parts = []
    for (_ep, _pid), rows in df[df["annotator"].isin(annotators)].groupby(
        ["episode_id", "person_id"], sort=True
    ):
        timings = [
            (decision_timing(rows[rows["annotator"] == name]), i, name)
            for i, name in enumerate(annotators)
            if (rows["annotator"] == name).any()
        ]
        _, _, winner = min(timings)
        chosen = rows[rows["annotator"] == winner].copy()
        chosen["annotator"] = MERGED
        parts.append(chosen)
    if not parts:
        return df.iloc[0:0].copy()
    return pd.concat(parts, ignore_index=True)
