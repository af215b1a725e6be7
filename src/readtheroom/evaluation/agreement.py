"""Annotator agreement and merging, as in the paper's "Expert Annotations" section.

Decision timing of one annotator for one person is the start of the first 2 s interval
whose decision is not ``probe``. Cohen's kappa is computed on the per-interval binary
label "a decision is possible now" (the decision is not ``probe``), aligned by
(episode, person, interval start). Disagreements are resolved by taking the earlier
decision timing (:func:`readtheroom.formats.merge.merge_earliest`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from readtheroom.errors import FormatError


def cohen_kappa(a: Sequence[object], b: Sequence[object]) -> float:
    """Cohen's kappa of two equally long label sequences (any hashable labels)."""
    if len(a) != len(b):
        raise ValueError(f"kappa needs equally long label lists, got {len(a)} and {len(b)}")
    if len(a) == 0:
        return float("nan")
    labels = sorted({*a, *b}, key=str)
    index = {lab: i for i, lab in enumerate(labels)}
    m = np.zeros((len(labels), len(labels)))
    for x, y in zip(a, b, strict=True):
        m[index[x], index[y]] += 1
    n = m.sum()
    p_observed = np.trace(m) / n
    p_expected = float((m.sum(axis=1) * m.sum(axis=0)).sum()) / (n * n)
    if p_expected == 1.0:
        return 1.0
    return float((p_observed - p_expected) / (1.0 - p_expected))


def _aligned(df: pd.DataFrame, first: str, second: str) -> pd.DataFrame:
    keys = ["episode_id", "person_id", "t_start_s"]
    a = df[df["annotator"] == first].set_index(keys)["decision"]
    b = df[df["annotator"] == second].set_index(keys)["decision"]
    joined = pd.concat({"a": a, "b": b}, axis=1, join="inner")
    if joined.empty:
        raise FormatError(f"annotators {first!r} and {second!r} share no intervals to compare")
    return joined


def decision_timing_kappa(df: pd.DataFrame, first: str = "a", second: str = "b") -> float:
    """Kappa between two annotators on decision timing (decided vs keep probing)."""
    joined = _aligned(df, first, second)
    return cohen_kappa(list(joined["a"] != "probe"), list(joined["b"] != "probe"))


def decision_kappa(df: pd.DataFrame, first: str = "a", second: str = "b") -> float:
    """Kappa between two annotators on the three-way decision label."""
    joined = _aligned(df, first, second)
    return cohen_kappa(list(joined["a"]), list(joined["b"]))
