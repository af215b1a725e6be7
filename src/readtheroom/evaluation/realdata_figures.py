"""Per-window probability traces of a real clip: one panel per labelled person.

Turns toward the camera are shaded green with their hit window (the 2 s after the turn,
+- the tolerance) hatched; every other labelled stretch is shaded grey. Hits are green
triangles, false alarms red crosses. Small PNGs (docs embed them).
"""

from __future__ import annotations

import os
from pathlib import Path

from readtheroom.evaluation.realdata import ClipLabel, ClipResult
from readtheroom.evaluation.stage1_figures import _save


def plot_trace(
    result: ClipResult,
    labels: list[ClipLabel],
    path: str | os.PathLike[str],
    threshold: float = 0.5,
    window_s: float = 2.0,
    tolerance_s: float = 0.5,
) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    people = list(result.people)
    fig = Figure(figsize=(6.4, 0.4 + 1.25 * max(len(people), 1)), dpi=80)
    axes = fig.subplots(max(len(people), 1), 1, sharex=True, squeeze=False)[:, 0]
    for ax, person in zip(axes, people, strict=False):
        for lab in labels:
            if lab.person != person:
                continue
            if lab.toward_camera:
                ax.axvspan(lab.t_start_s, lab.t_end_s, color="tab:green", alpha=0.35, lw=0)
                ax.axvspan(
                    lab.t_end_s - tolerance_s,
                    lab.t_end_s + window_s + tolerance_s,
                    facecolor="none",
                    edgecolor="tab:green",
                    hatch="//",
                    alpha=0.4,
                    lw=0,
                )
            else:
                ax.axvspan(lab.t_start_s, lab.t_end_s, color="0.85", lw=0)
        for tid in result.people[person]:
            t, p = result.traces.get(tid, ((), ()))
            ax.plot(t, p, lw=1.0, label=f"track {tid}")
        for se in result.events:
            if se.person != person:
                continue
            hit = se.outcome == "hit"
            ax.plot(
                se.event.t_trigger_s,
                1.04,
                "^" if hit else "x",
                color="tab:green" if hit else "tab:red",
                ms=7,
                clip_on=False,
            )
        ax.axhline(threshold, color="k", lw=0.6, ls="--")
        ax.set_ylim(0, 1.08)
        ax.set_ylabel(person, fontsize=8)
        ax.tick_params(labelsize=7)
        if len(result.people[person]) > 1:
            ax.legend(fontsize=6, loc="upper left", ncol=4, frameon=False)
    axes[0].set_title(
        f"{result.clip} at {result.size} ({result.width_px}x{result.height_px}), "
        f"{result.detector}: {result.hits}/{result.turns} turns, "
        f"{result.false_alarms} false alarm(s)",
        fontsize=8,
    )
    axes[-1].set_xlabel("time (s)", fontsize=8)
    return _save(fig, path)


__all__ = ["plot_trace"]
