"""Quality of the keypoint ``heuristic`` Stage II reasoner on a simulated dataset.

    .venv/bin/readtheroom simulate --out /tmp/e2/kp --keypoints-only
    .venv/bin/readtheroom train /tmp/e2/kp --out /tmp/e2/model.skops
    .venv/bin/python -m bench.bench_heuristic /tmp/e2/kp --model /tmp/e2/model.skops
    .venv/bin/python -m bench.bench_heuristic /tmp/e2/kp --model /tmp/e2/model.skops --fit

The clips are the ones ``eval policies`` feeds Stage II (evaluation/streams.py):
every Stage I event (gaze or proxemic) of each interactant, and every other 2 s tick.
Scores, per split:

- AUC of ``ReasoningResult.p_interact`` (the vote fraction) against the person's latent
  intent (``interact`` vs ``donot`` / ``unaware``, dataset.json);
- action accuracy against the merged annotation decision at the clip's end, with the
  matching rules of evaluation/stage2.py (``GroundTruth``): ``right`` when equal
  (Probe is right while the annotators still say probe), ``ambiguous`` when early but
  the way the annotators decide later;
- the fraction of Probe, and of Approach for people without intent.

``--fit`` fits the logistic regression of stage2/cues.py on the TRAIN split's cue
vectors and prints the constants to ship (the test split is never used for fitting).
"""

from __future__ import annotations

import argparse
import logging
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from readtheroom.evaluation.rundir import RunItem
from readtheroom.evaluation.stage2 import GroundTruth
from readtheroom.evaluation.streams import build_streams
from readtheroom.formats import read_annotations, read_dataset
from readtheroom.stage1 import GateConfig, GazeShiftDetector
from readtheroom.stage2 import ClipContext, Reasoner, create_backend
from readtheroom.stage2.cues import cue_vector


@dataclass(frozen=True)
class Row:
    episode: str
    person: int
    kind: str  # gaze | proxemic | tick
    intent: str  # interact | donot | unaware
    p_interact: float
    action: str
    deferred: bool
    verdict: str | None  # right | ambiguous | wrong (None: no annotation)
    vector: np.ndarray
    decision_now: str | None = None  # the annotated decision at the clip's end
    decision_later: str | None = None
    u_sc: float = 0.0


class _Recording:
    """A reasoner that remembers each clip's context (for the cue vectors)."""

    def __init__(self, inner: Reasoner) -> None:
        self.inner = inner
        self.contexts: dict[str, ClipContext] = {}

    async def reason(self, clip: Any, ctx: ClipContext) -> Any:
        self.contexts[ctx.event.event_id] = ctx
        return await self.inner.reason(clip, ctx)


def collect(data_dir: str, model: str, split: str, **backend_kw: Any) -> list[Row]:
    ds = read_dataset(data_dir)
    episodes = ds.split(split)
    detector = GazeShiftDetector.load(model)
    rec = _Recording(Reasoner(create_backend("heuristic", **backend_kw), strategy="consistency"))
    streams, _ = build_streams(ds, episodes, detector, rec, GateConfig(fps=ds.fps))
    truth = GroundTruth(
        pd.concat([read_annotations(ds.path(e, "annotations")) for e in episodes]), ds
    )
    intents = {(e.episode_id, p.person_id): p.intent for e in episodes for p in e.people}
    rows = []
    for s in streams:
        for tick in s.ticks:
            res = tick.answer
            if res is None:
                continue
            ctx = rec.contexts[res.event_id]
            ev = ctx.event.to_dict()
            call = {"clip_t_start_s": ctx.t_start_s, "clip_t_end_s": ctx.t_end_s}
            item = RunItem(res.event_id, s.episode_id, res.event_id, ev, call, "")
            t = truth.truth(item)
            verdict = None
            if t is not None:
                a = res.action.value
                verdict = (
                    "right"
                    if a == t.decision_now
                    else "ambiguous"
                    if t.decision_now == "probe" and a == t.decision_later != "probe"
                    else "wrong"
                )
            track = ctx.focal_track.sort_values("t_s")
            vec = cue_vector(track, ctx.fps)[0].as_array() if len(track) >= 3 else None
            rows.append(
                Row(
                    s.episode_id,
                    s.person_id,
                    "tick" if tick.preamble is None else tick.preamble.kind.value,
                    intents[(s.episode_id, s.person_id)],
                    float(res.p_interact if res.p_interact is not None else 0.5),
                    res.action.value,
                    res.deferred,
                    verdict,
                    vec if vec is not None else np.full(7, np.nan),
                    None if t is None else t.decision_now,
                    None if t is None else t.decision_later,
                    res.uncertainty,
                )
            )
    return rows


def _auc(rows: list[Row]) -> float | None:
    from sklearn.metrics import roc_auc_score

    y = [r.intent == "interact" for r in rows]
    if not 0 < sum(y) < len(y):
        return None
    return float(roc_auc_score(y, [r.p_interact for r in rows]))


def metrics(rows: list[Row]) -> dict[str, Any]:
    judged = [r for r in rows if r.verdict is not None]
    non = [r for r in rows if r.intent != "interact"]
    non_gaze = [r for r in non if r.kind == "gaze"]
    inter = [r for r in rows if r.intent == "interact"]
    n = max(1, len(judged))
    return {
        "clips": len(rows),
        "interact": len(inter),
        "auc": _auc(rows),
        "action_acc": sum(r.verdict == "right" for r in judged) / n,
        "action_acc_ambig": sum(r.verdict in ("right", "ambiguous") for r in judged) / n,
        "probe": sum(r.action == "probe" for r in rows) / max(1, len(rows)),
        "approach_non": sum(r.action == "approach" for r in non) / max(1, len(non)),
        "approach_non_gaze": sum(r.action == "approach" for r in non_gaze) / max(1, len(non_gaze)),
        "approach_int": sum(r.action == "approach" for r in inter) / max(1, len(inter)),
        "actions": dict(Counter(r.action for r in rows)),
    }


def _fmt(x: Any) -> str:
    if x is None:
        return "-"
    return f"{x:.2f}" if isinstance(x, float) else str(x)


def report(split: str, rows: list[Row]) -> str:
    lines = [
        f"| {split} clips | n | interact | AUC | action acc | acc + ambiguous | Probe | "
        "Approach, no intent | Approach, no intent (gaze) | Approach, intent |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    groups = {
        "events (gaze + proxemic)": [r for r in rows if r.kind != "tick"],
        "gaze events": [r for r in rows if r.kind == "gaze"],
        "proxemic events": [r for r in rows if r.kind == "proxemic"],
        "all ticks": rows,
    }
    for name, g in groups.items():
        m = metrics(g)
        lines.append(
            f"| {name} | {m['clips']} | {m['interact']} | {_fmt(m['auc'])} | "
            f"{_fmt(m['action_acc'])} | {_fmt(m['action_acc_ambig'])} | {_fmt(m['probe'])} | "
            f"{_fmt(m['approach_non'])} | {_fmt(m['approach_non_gaze'])} | "
            f"{_fmt(m['approach_int'])} |"
        )
    return "\n".join(lines)


FEATURES = (
    "yaw_end/90",
    "jitter_end/20",
    "turn_toward/90",
    "longest_look_s",
    "wave_s",
    "torso_turn",
    "retreat_mps",
)


def agreement(rows: list[Row]) -> str:
    """How the K samples agree, by how clear the clip's cue logit is."""
    from readtheroom.stage2.cues import LOGIT_BIAS, LOGIT_WEIGHTS

    ok = [r for r in rows if np.isfinite(r.vector).all()]
    logit = np.array([LOGIT_BIAS + LOGIT_WEIGHTS @ r.vector for r in ok])
    u = np.array([r.u_sc for r in ok])
    out = [f"unanimous (u_SC = 0): {np.mean(u == 0):.2f} of {len(ok)} clips"]
    for lo, hi in ((-99, -3), (-3, -2), (-2, -1), (-1, 0), (0, 1), (1, 99)):
        m = (logit >= lo) & (logit < hi)
        if m.any():
            out.append(
                f"  logit in [{lo}, {hi}): {int(m.sum())} clips, unanimous {np.mean(u[m] == 0):.2f}"
                f", mean u_SC {u[m].mean():.2f}"
            )
    return "\n".join(out)


def cue_stats(rows: list[Row]) -> str:
    """Per-intent means of the cue vector over event clips (is the signal there?)."""
    lines = ["| intent | events | " + " | ".join(FEATURES) + " |"]
    lines.append("|---" * (len(FEATURES) + 2) + "|")
    for intent in ("interact", "donot", "unaware"):
        x = np.array([r.vector for r in rows if r.intent == intent and r.kind != "tick"])
        if not len(x):
            continue
        means = np.nanmean(x, axis=0)
        lines.append(f"| {intent} | {len(x)} | " + " | ".join(f"{v:.2f}" for v in means) + " |")
    return "\n".join(lines)


def fit(rows: list[Row], c: float = 1.0) -> tuple[np.ndarray, float]:
    """Logistic regression of interact on the cue vectors (all clips of the split)."""
    from sklearn.linear_model import LogisticRegression

    ok = [r for r in rows if np.isfinite(r.vector).all()]
    x = np.array([r.vector for r in ok])
    y = np.array([r.intent == "interact" for r in ok])
    lr = LogisticRegression(C=c, max_iter=2000).fit(x, y)
    return lr.coef_[0], float(lr.intercept_[0])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dataset")
    ap.add_argument("--model", required=True)
    ap.add_argument("--fit", action="store_true", help="fit the cue weights on train")
    ap.add_argument("--dump", help="pickle the train rows here (for tuning)")
    ap.add_argument("--noise", type=float, default=None)
    ap.add_argument("--margin", type=float, default=None)
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    kw = {k: v for k, v in (("noise", args.noise), ("margin", args.margin)) if v is not None}
    train = collect(args.dataset, args.model, "train", **kw)
    if args.dump:
        import pickle
        from pathlib import Path

        Path(args.dump).write_bytes(pickle.dumps(train))
    if args.fit:
        w, b = fit(train)
        print("LOGIT_WEIGHTS = np.array([" + ", ".join(f"{v:.2f}" for v in w) + "])")
        print(f"LOGIT_BIAS = {b:.2f}")
        return
    test = collect(args.dataset, args.model, "test", **kw)
    print(report("train", train))
    print()
    print(report("test", test))
    print()
    print("cue means per intent (train events):")
    print(cue_stats(train))
    print("cue means per intent (test events):")
    print(cue_stats(test))
    print("sample agreement (test, all clips):")
    print(agreement(test))


if __name__ == "__main__":
    main()
