"""The table and the plot of ``eval policies``: one row (one point) per policy x gate."""

from __future__ import annotations

import io
import os
from collections.abc import Mapping, Sequence
from typing import Any

from readtheroom.atomic import write_bytes
from readtheroom.evaluation.replay import PAPER, PolicyRow


def format_table(rows: Sequence[PolicyRow]) -> str:
    head = "| policy | gate | VLM calls | accuracy | intrusions | misses | int.+miss | undecided | mean time to decision (s) |"
    lines = [head, "|" + "---|" * 9]
    for r in rows:
        lines.append(
            f"| {r.policy} | {r.gate} | {r.vlm_calls} | {r.accuracy:.3f} | {r.intrusions} | "
            f"{r.misses} | {r.errors} | {r.undecided} | {r.mean_time_to_decision_s:.1f} |"
        )
    return "\n".join(lines)


def plot_rows(
    path: str | os.PathLike[str],
    rows: Sequence[PolicyRow],
    sweep: Sequence[Mapping[str, Any]] = (),
) -> None:
    """VLM calls (x) against intrusions + misses (y), one labelled point per combination;
    dotted lines: the ``c_vlm`` sweep of each cost-aware policy/gate."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    markers = {"preamble": "o", "voi": "s", "both": "^"}
    colours = {"prompt": "tab:grey", "threshold": "tab:blue", "pomdp": "tab:orange"}
    curves: dict[tuple[str, str], list[tuple[int, int]]] = {}
    for sw in sweep:
        curves.setdefault((sw["policy"], sw["gate"]), []).append(
            (sw["vlm_calls"], sw["intrusions"] + sw["misses"])
        )
    styles = {"voi": ":", "both": "--"}
    for (pol, gate), pts in curves.items():
        xs, ys = zip(*sorted(pts), strict=True)
        ax.plot(
            xs, ys, ls=styles.get(gate, ":"), lw=1, c=colours.get(pol, "k"),
            label=f"{pol}/{gate}, c_vlm sweep",
        )  # fmt: skip
    # Combinations that land on the same point share one label; the paper's is drawn last.
    at: dict[tuple[int, int], list[PolicyRow]] = {}
    for r in sorted(rows, key=lambda r: (r.policy, r.gate) == PAPER):
        at.setdefault((r.vlm_calls, r.errors), []).append(r)
        ax.scatter(
            r.vlm_calls,
            r.errors,
            marker=markers.get(r.gate, "x"),
            c=colours.get(r.policy, "k"),
            s=110 if (r.policy, r.gate) == PAPER else 50,
            edgecolors="k" if (r.policy, r.gate) == PAPER else "none",
            zorder=3 if (r.policy, r.gate) == PAPER else 2,
        )
    placed: list[tuple[int, int]] = []
    for (x, y), here in sorted(at.items()):
        names = ", ".join(f"{r.policy}/{r.gate}" for r in here)
        paper = any((r.policy, r.gate) == PAPER for r in here)
        # neighbours on the same level: stack the labels downwards instead of overprinting
        crowd = sum(abs(x - px) < 12 and abs(y - py) <= 1 for px, py in placed)
        placed.append((x, y))
        ax.annotate(
            f"{names}{' (paper)' if paper else ''}\nacc {here[0].accuracy:.2f}",
            (x, y),
            textcoords="offset points",
            xytext=(6, 4 - 22 * crowd),
            fontsize=7,
        )
    ax.margins(x=0.2)  # room for the labels right of the points
    ax.set_xlabel("VLM calls on the test split")
    ax.set_ylabel("intrusions + misses")
    ax.set_title("Decision quality against VLM calls (paper's pipeline circled)")
    ax.grid(alpha=0.3)
    if curves:
        ax.legend(fontsize=7)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    write_bytes(path, buf.getvalue())
