"""``eval policies``: every policy x gate on the test split, against the simulator's truth.

Per person, the evaluation replays a stream of 2 s *ticks* (while the person is tracked
within ``far_m``). At each tick the gate sees the person's current belief and the
preamble that fired in the tick, if any; a call buys the Stage II answer for the clip the
engine would send (the preamble's clip, or the last 2 s of the track without one). The
answer arrives when the clip ends (a gaze clip runs 2 s past its preamble), and the
policy acts on it then; Approach or Leave ends the person's episode. A person still
undecided after the last answer is left (the robot moves on): that counts as a miss for
an interactant. The replay follows the streaming engine's rules (``engine/policy.py``),
and ``eval decisions`` scores what the engine actually did, so the two can be compared.

Answers are computed once per tick and shared by all combinations, so every combination
sees the same Stage II behaviour and differs only in when it asks and what it does.
Calibration, the sensor model, the transition model and the preamble likelihood ratios
are fitted on the train split only.
"""

from __future__ import annotations

import io
import logging
import os
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from readtheroom.atomic import write_bytes, write_json
from readtheroom.decisions import (
    Costs,
    DecisionModel,
    IdentityCalibrator,
    SensorModel,
    TransitionModel,
    brier_score,
    choose_calibrator,
    ece_floor,
    expected_calibration_error,
    leave_one_group_out,
    reliability_diagram,
)
from readtheroom.decisions.voi import FOLLOWUP, PREAMBLE, TICK
from readtheroom.errors import ConfigError, EvaluationError
from readtheroom.records import Action, PreambleEvent, ReasoningResult, TriggerKind

logger = logging.getLogger(__name__)

PAPER = ("prompt", "preamble")  # (policy, gate) of the paper's pipeline: the first row


@dataclass(frozen=True)
class Tick:
    """One 2 s step of one person: the preamble (if any) and the answer a call would buy.

    ``answer_t_s`` is when that answer exists (the clip's end: a gaze clip runs on past
    its trigger). ``answer`` may be ``None`` when Stage II failed on this clip.
    """

    t_s: float
    preamble: PreambleEvent | None
    answer: ReasoningResult | None
    answer_t_s: float
    kind: str = TICK  # decisions.voi.clip_kind: gaze, proxemic, followup or tick


@dataclass(frozen=True)
class PersonStream:
    episode_id: str
    person_id: int
    interact: bool  # latent truth: intent == "interact"
    t_first_s: float  # first time the person is tracked within range
    ticks: tuple[Tick, ...]
    t_annotated_s: float | None = None  # end of the annotated decision interval, if any
    day: int | None = None  # the recording day (calibrators are chosen across days)


@dataclass(frozen=True)
class Outcome:
    action: Action  # APPROACH or LEAVE (a timeout is LEAVE with ``timed_out``)
    t_s: float
    vlm_calls: int
    timed_out: bool
    why: str


@dataclass(frozen=True)
class Fitted:
    """What was learned on the train split, and how the calibrator was chosen."""

    model: DecisionModel
    calibration: dict[str, Any] = field(default_factory=dict)


def run_person(
    stream: PersonStream, policy_name: str, gate_name: str, fitted: Fitted, costs: Costs
) -> Outcome:
    """Replay one person's ticks under one policy and gate."""
    policy, gate = _build(policy_name, gate_name, fitted, costs)
    return _replay(stream, policy, gate, fitted)


def _build(
    policy_name: str, gate_name: str, fitted: Fitted, costs: Costs, horizon: int = 1
) -> tuple[Any, Any]:
    return fitted.model.policy(policy_name, costs), fitted.model.gate(gate_name, costs, horizon)


def _replay(stream: PersonStream, policy: Any, gate: Any, fitted: Fitted) -> Outcome:
    """One person, in time order, as the streaming engine sees them: a preamble's call is
    weighed when it fires, a plain clip's when its step ends; a call's answer exists only
    from its ``answer_t_s`` on (a gaze clip waits for its padding), the policy acts when an
    answer arrives, and no plain clip is asked for while a call is still unanswered (the
    engine's ``DecisionLayer`` rules). Preambles are considered regardless."""
    filt = fitted.model.new_filter()
    filt.reset(stream.t_first_s)
    calls = 0
    pending: list[Tick] = []

    def answer(tick: Tick) -> Outcome | None:
        t = max(tick.answer_t_s, filt.t_s if filt.t_s is not None else tick.answer_t_s)
        filt.predict(t, Action.PROBE)
        result = tick.answer if tick.answer is not None else None
        if result is not None and result.p_interact is not None:
            filt.update(fitted.model.calibrate(float(result.p_interact), tick.kind), t)
        choice = policy.decide(filt.p_interact, result, after_preamble=tick.kind != TICK)
        if choice.action is Action.PROBE:
            return None
        return Outcome(choice.action, t, calls, False, choice.why)

    def arrived(by_s: float) -> Outcome | None:
        for done in sorted((p for p in pending if p.answer_t_s <= by_s), key=_answer_time):
            pending.remove(done)
            if (out := answer(done)) is not None:
                return out
        return None

    t_now = stream.t_first_s
    for tick in stream.ticks:
        # the engine weighs a preamble's call when it fires, a plain clip when it ends
        t_call = tick.preamble.t_trigger_s if tick.preamble is not None else tick.t_s
        if (out := arrived(t_call)) is not None:
            return out
        if tick.preamble is None and pending:
            continue  # the gate waits for the answer it already asked for
        t_now = max(t_call, filt.t_s if filt.t_s is not None else t_call)
        b = filt.predict(t_now, Action.PROBE)
        if gate.should_call(b, tick.preamble, t_now, tick.kind):
            calls += 1
            pending.append(tick)
            if (out := arrived(t_now)) is not None:  # a plain clip's answer is there at once
                return out
    if (out := arrived(float("inf"))) is not None:  # the engine waits for calls in flight
        return out
    t_end = max([t_now, filt.t_s or t_now])
    return Outcome(
        Action.LEAVE, t_end, calls, True, "no decision before the person left: the robot moves on"
    )


def _answer_time(tick: Tick) -> float:
    return tick.answer_t_s


@dataclass(frozen=True)
class PolicyRow:
    policy: str
    gate: str
    vlm_calls: int
    accuracy: float
    intrusions: int  # approached a person without intent
    misses: int  # left (or never approached) a person with intent
    mean_time_to_decision_s: float
    people: int
    approached: int
    undecided: int  # timed out (counted as Leave)
    mean_delay_vs_annotation_s: float | None

    @property
    def errors(self) -> int:
        return self.intrusions + self.misses


def score(
    policy: str, gate: str, streams: Sequence[PersonStream], outcomes: Sequence[Outcome]
) -> PolicyRow:
    correct = intr = miss = appr = undecided = 0
    times, delays = [], []
    for s, o in zip(streams, outcomes, strict=True):
        approach = o.action is Action.APPROACH
        appr += approach
        undecided += o.timed_out
        correct += approach == s.interact
        intr += approach and not s.interact
        miss += s.interact and not approach
        times.append(o.t_s - s.t_first_s)
        if s.t_annotated_s is not None and not o.timed_out:
            delays.append(o.t_s - s.t_annotated_s)
    n = len(streams)
    return PolicyRow(
        policy=policy,
        gate=gate,
        vlm_calls=sum(o.vlm_calls for o in outcomes),
        accuracy=correct / n if n else float("nan"),
        intrusions=intr,
        misses=miss,
        mean_time_to_decision_s=float(np.mean(times)) if times else float("nan"),
        people=n,
        approached=appr,
        undecided=undecided,
        mean_delay_vs_annotation_s=float(np.mean(delays)) if delays else None,
    )


def evaluate_streams(
    streams: Sequence[PersonStream],
    fitted: Fitted,
    costs: Costs,
    policies: Iterable[str] = ("prompt", "threshold", "pomdp"),
    gates: Iterable[str] = ("preamble", "voi", "both"),
    horizon: int = 1,
) -> list[PolicyRow]:
    """One row per policy x gate; the paper's pipeline first. ``horizon``: the VoI gates'
    look-ahead (answers)."""
    combos = [(p, g) for p in policies for g in gates]
    combos.sort(key=lambda c: c != PAPER)
    rows = []
    for pol_name, gate_name in combos:
        policy, gate = _build(pol_name, gate_name, fitted, costs, horizon)
        outcomes = [_replay(s, policy, gate, fitted) for s in streams]
        rows.append(score(pol_name, gate_name, streams, outcomes))
        logger.info("%s/%s: %s", pol_name, gate_name, rows[-1])
    return rows


#: c_vlm values swept for the cost-aware gates: the VLM-calls / decision-quality curve.
C_VLM_SWEEP: tuple[float, ...] = (0.0, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2)


def frontier(
    streams: Sequence[PersonStream],
    fitted: Fitted,
    costs: Costs,
    c_vlms: Sequence[float] = C_VLM_SWEEP,
    policies: Iterable[str] = ("threshold", "pomdp"),
    gates: Iterable[str] = ("voi", "both"),
) -> list[dict[str, Any]]:
    """Rows of ``evaluate_streams`` for each ``c_vlm``: how calls trade against errors."""
    out = []
    pols, gts = tuple(policies), tuple(gates)
    for c in c_vlms:
        swept = replace(costs, c_vlm=c)
        for row in evaluate_streams(streams, fitted, swept, pols, gts):
            out.append({"c_vlm": c, **asdict(row)})
    return out


# --- fitting on the train split -------------------------------------------------------


def fit_on_train(
    streams: Sequence[PersonStream],
    annotation_sequences: Iterable[Sequence[tuple[bool, Action | None]]] = (),
    calibrate: bool = True,
    sensor_bins: int = 5,
    min_per_kind: int = 20,
) -> Fitted:
    """Calibrator, priors, sensor model, transitions and preamble ratios from train people."""
    p_raw, y, kinds = answers_of(streams, with_kinds=True)
    groups = answer_groups(streams)
    if p_raw.size == 0 or len(set(y.tolist())) < 2:
        raise EvaluationError(
            "eval policies: the train split gave no Stage II answers of both classes; "
            "simulate more episodes (readtheroom simulate --episodes ...)"
        )
    if calibrate:
        choice = choose_calibrator(p_raw, y, groups=groups)
        cal, cal_name = choice.calibrator, choice.name
        cv = {
            "cv_brier": dict(choice.cv_brier),
            "cv_ece": dict(choice.cv_ece),
            "cv_folds": f"by recording day ({len(set(groups.tolist()))} groups)",
        }
    else:
        cal, cal_name, cv = IdentityCalibrator().fit(p_raw, y), "identity", {}
    clip_rate = float(np.clip(y.mean(), 0.01, 0.99))
    pooled = DecisionModel(calibrator=cal, bridge_prior=clip_rate)
    kind_cals, kind_priors = {}, {}
    for kind in (TICK, FOLLOWUP, *(k.value for k in TriggerKind)):
        m = kinds == kind
        n_min = int(min(y[m].sum(), (1 - y[m]).sum())) if m.any() else 0
        if calibrate and n_min >= min_per_kind:
            kind_cals[kind] = choose_calibrator(p_raw[m], y[m], groups=groups[m]).calibrator
            kind_priors[kind] = float(y[m].mean())
    pooled = replace(pooled, kind_calibrators=kind_cals, kind_priors=kind_priors)
    q = np.array([pooled.calibrate(float(v), str(k)) for v, k in zip(p_raw, kinds, strict=True)])
    kind_sensors = {
        k: SensorModel.fit(q[kinds == k], y[kinds == k], n_bins=sensor_bins) for k in kind_cals
    }
    at_preamble = np.isin(kinds, [k.value for k in TriggerKind])
    if at_preamble.any():
        kind_sensors[PREAMBLE] = SensorModel.fit(q[at_preamble], y[at_preamble], n_bins=sensor_bins)
    person_rate = float(np.clip(np.mean([s.interact for s in streams]), 0.01, 0.99))
    transitions = TransitionModel.fit(annotation_sequences)
    model = DecisionModel(
        calibrator=cal,
        prior_interact=person_rate,
        bridge_prior=clip_rate,
        sensor=SensorModel.fit(q, y, n_bins=sensor_bins),
        transitions=transitions,
        preamble_lr=preamble_ratios(streams),
        p_depart=1.0 / max(1.0, float(np.mean([len(s.ticks) for s in streams]))),
        kind_calibrators=kind_cals,
        kind_priors=kind_priors,
        kind_sensors=kind_sensors,
        preamble_rate=preamble_rate(streams),
    )
    # Diagnostic only: the evidence weight the belief's log loss would pick. Fitted weights
    # (0.4-0.7 on the simulator) calibrate the belief better but leave the one-step gate
    # nothing to buy, so the model keeps w = 1 (docs/decisions.md has the measurements).
    weight, losses = fit_evidence_weight(streams, model)
    info = {
        "calibrator": cal_name,
        "kind_calibrators": {k: type(c).__name__ for k, c in kind_cals.items()},
        **cv,
        "evidence_weight_by_log_loss": weight,
        "belief_log_loss_by_evidence_weight": losses,
        "train_clips": int(p_raw.size),
        "train_interact_rate": float(y.mean()),
    }
    return Fitted(model, info)


#: Evidence weights tried by :func:`fit_evidence_weight`.
EVIDENCE_WEIGHTS: tuple[float, ...] = (0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)


def belief_log_loss(streams: Iterable[PersonStream], model: DecisionModel) -> float:
    """Mean log loss of the person's belief just after each answer (prequential: each
    belief sees only the answers before it), every answer of every tick folded in."""
    losses = []
    for s in streams:
        filt = model.new_filter()
        filt.reset(s.t_first_s)
        for t in s.ticks:
            if t.answer is None or t.answer.p_interact is None:
                continue
            t_s = max(t.answer_t_s, filt.t_s if filt.t_s is not None else t.answer_t_s)
            filt.predict(t_s, Action.PROBE)
            b = filt.update(model.calibrate(float(t.answer.p_interact), t.kind), t_s)
            losses.append(-np.log(b if s.interact else 1.0 - b))
    return float(np.mean(losses)) if losses else float("nan")


def fit_evidence_weight(
    streams: Sequence[PersonStream],
    model: DecisionModel,
    weights: Sequence[float] = EVIDENCE_WEIGHTS,
) -> tuple[float, dict[str, float]]:
    """The ``BayesBridge`` evidence weight with the lowest belief log loss on ``streams``."""
    losses = {w: belief_log_loss(streams, replace(model, evidence_weight=w)) for w in weights}
    best = min(losses, key=lambda w: (losses[w], -w))  # ties: the larger weight
    return float(best), {f"{w:g}": v for w, v in losses.items()}


def answer_groups(
    streams: Iterable[PersonStream], by: Literal["day", "person"] = "day"
) -> np.ndarray:
    """Per answer (as :func:`answers_of` orders them), its recording day (or its episode
    where the day is unknown: the folds a calibrator is chosen on), or with
    ``by="person"`` its person (the unit whose answers share a label)."""
    out = []
    for s in streams:
        if by == "person":
            group = f"{s.episode_id}/{s.person_id}"
        else:
            group = f"day {s.day}" if s.day is not None else s.episode_id
        out += [group for t in s.ticks if t.answer is not None and t.answer.p_interact is not None]
    return np.asarray(out, dtype=object)


def answers_of(streams: Iterable[PersonStream], with_kinds: bool = False) -> Any:
    """Raw answers and labels (and the clip kind of each) of every tick with an answer."""
    p, y, k = [], [], []
    for s in streams:
        for t in s.ticks:
            if t.answer is not None and t.answer.p_interact is not None:
                p.append(float(t.answer.p_interact))
                y.append(float(s.interact))
                k.append(t.kind)
    arrays = np.asarray(p, dtype=float), np.asarray(y, dtype=float)
    return (*arrays, np.asarray(k, dtype=object)) if with_kinds else arrays


def preamble_ratios(
    streams: Sequence[PersonStream], alpha: float = 1.0
) -> dict[TriggerKind, float]:
    """Per-tick ``P(preamble of kind | I) / P(preamble of kind | N)``, Laplace-smoothed."""
    out = {}
    for kind in TriggerKind:
        hits = {True: alpha, False: alpha}
        n = {True: 2 * alpha, False: 2 * alpha}
        for s in streams:
            for t in s.ticks:
                n[s.interact] += 1
                hits[s.interact] += t.preamble is not None and t.preamble.kind is kind
        out[kind] = float((hits[True] / n[True]) / (hits[False] / n[False]))
    return out


def preamble_rate(streams: Sequence[PersonStream], alpha: float = 1.0) -> tuple[float, float]:
    """Per tick, ``P(a preamble of any kind | I)`` and ``P(... | N)``, Laplace-smoothed."""
    hits = {True: alpha, False: alpha}
    n = {True: 2 * alpha, False: 2 * alpha}
    for s in streams:
        for t in s.ticks:
            n[s.interact] += 1
            hits[s.interact] += t.preamble is not None
    return hits[True] / n[True], hits[False] / n[False]


def _kind_q(model: DecisionModel, p_raw: float, kind: str) -> float:
    cal = model.kind_calibrators.get(kind, model.calibrator)
    return float(cal.calibrate([p_raw])[0])


def calibration_report(
    fitted: Fitted,
    test: Sequence[PersonStream],
    out_dir: Path | None = None,
    train: Sequence[PersonStream] = (),
) -> dict[str, Any]:
    """ECE and Brier on held-out (test) clips before and after calibration; the diagram.

    With ``train``, also how far the test ECE can be trusted (``calibration_uncertainty``):
    the ECE a calibrated-by-construction predictor shows on as many (train) people, and
    the ECE with every day held out in turn.
    """
    p_raw, y, kinds = answers_of(test, with_kinds=True)
    if p_raw.size == 0:
        return {**fitted.calibration, "test_clips": 0}
    q = fitted.model.calibrator.calibrate(p_raw)  # the pooled calibrator: P(I | any clip)
    # Each answer by its kind's calibrator, as a probability among that kind's clips.
    q_kind = np.array(
        [_kind_q(fitted.model, float(v), str(k)) for v, k in zip(p_raw, kinds, strict=True)]
    )
    report = {
        **fitted.calibration,
        "test_clips": int(p_raw.size),
        "test_interact_rate": float(y.mean()),
        "ece_raw": expected_calibration_error(p_raw, y),
        "ece_calibrated": expected_calibration_error(q, y),
        "ece_calibrated_by_kind": expected_calibration_error(q_kind, y),
        "brier_raw": brier_score(p_raw, y),
        "brier_calibrated": brier_score(q, y),
        "brier_calibrated_by_kind": brier_score(q_kind, y),
        "test_clips_by_kind": {str(k): int((kinds == k).sum()) for k in sorted(set(kinds))},
        "test_people": len(test),
    }
    curves = {
        "raw (vote fraction)": (p_raw, y),
        f"calibrated ({fitted.calibration.get('calibrator', '?')})": (q, y),
        "calibrated per clip kind": (q_kind, y),
    }
    if train:
        resolution, held = _resolution_report(train, test, len(test))
        report.update(resolution)
        if held is not None:
            curves["every day held out in turn (all days)"] = held
    if out_dir is not None:
        reliability_diagram(
            out_dir / "reliability.png", curves, title="Stage II P(Interact), held-out clips"
        )
    return report


def _resolution_report(
    train: Sequence[PersonStream], test: Sequence[PersonStream], n_people: int
) -> tuple[dict[str, Any], tuple[np.ndarray, np.ndarray] | None]:
    """The test ECE's resolution (from train people only) and ECE with each day held out
    (and those held-out predictions with their labels, for the diagram)."""
    p_tr, y_tr = answers_of(train)
    floor = ece_floor(p_tr, y_tr, answer_groups(train, by="person"), n_people)
    every = [*train, *test]
    p_all, y_all = answers_of(every)
    days = answer_groups(every)
    out: dict[str, Any] = {
        "ece_floor_at_test_size": {
            "people": floor.n_groups,
            "median": floor.median,
            "p05": floor.p05,
            "p95": floor.p95,
        }
    }
    try:
        held = leave_one_group_out(p_all, y_all, days)
    except ConfigError as err:  # one day, or a day whose absence leaves one class
        logger.info("eval policies: no ECE with each day held out: %s", err)
        return out, None
    out["leave_one_day_out"] = {
        "clips": int(p_all.size),
        "days": len(set(days.tolist())),
        "ece_raw": held.ece_raw,
        "ece_calibrated": held.ece,
        "brier_raw": held.brier_raw,
        "brier_calibrated": held.brier,
        "calibrators": dict(Counter(held.chosen)),
    }
    return out, (held.q, y_all)


# --- output ------------------------------------------------------------------------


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


def write_outputs(
    out_dir: Path,
    rows: Sequence[PolicyRow],
    calibration: Mapping[str, Any],
    meta: Mapping[str, Any],
    sweep: Sequence[Mapping[str, Any]] = (),
) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "policies.json", [asdict(r) for r in rows])
    write_json(out_dir / "calibration.json", dict(calibration))
    write_json(out_dir / "meta.json", dict(meta))
    write_json(out_dir / "frontier.json", list(sweep))
    plot_rows(out_dir / "policies.png", rows, sweep)


@dataclass(frozen=True)
class PolicyEvaluation:
    rows: list[PolicyRow]
    calibration: dict[str, Any]
    meta: dict[str, Any]

    def __str__(self) -> str:
        c = self.calibration
        cal = (
            f"calibration ({c.get('calibrator')}, {c.get('test_clips')} held-out clips): "
            f"ECE {c.get('ece_raw', float('nan')):.3f} -> {c.get('ece_calibrated', float('nan')):.3f}, "
            f"Brier {c.get('brier_raw', float('nan')):.3f} -> {c.get('brier_calibrated', float('nan')):.3f}"
        )
        if floor := c.get("ece_floor_at_test_size"):
            cal += (
                f"\n  a calibrated predictor on {floor['people']} people scores ECE "
                f"{floor['median']:.3f} (median; 95th percentile {floor['p95']:.3f})"
            )
        if held := c.get("leave_one_day_out"):
            cal += (
                f"\n  every day held out in turn ({held['clips']} clips, {held['days']} days): "
                f"ECE {held['ece_raw']:.3f} -> {held['ece_calibrated']:.3f}"
            )
        return f"{format_table(self.rows)}\n{cal}"


def evaluate_dataset(
    dataset_dir: str | os.PathLike[str],
    model_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str] | None = None,
    costs: Costs | None = None,
    seed: int = 0,
    strategy: str = "consistency",
) -> PolicyEvaluation:
    """Fit on the train split, replay every policy x gate on the test split, write DIR."""
    from readtheroom.evaluation.policy_streams import build_streams
    from readtheroom.formats import read_dataset
    from readtheroom.stage1 import GateConfig, GazeShiftDetector
    from readtheroom.stage2 import Reasoner, create_backend

    cost = costs or Costs()
    ds = read_dataset(dataset_dir)
    train_eps, test_eps = ds.split("train"), ds.split("test")
    if not train_eps or not test_eps:
        raise EvaluationError(
            f"{ds.root}: eval policies needs train and test episodes (has {len(train_eps)} "
            f"train, {len(test_eps)} test); set 'split' in dataset.json"
        )
    detector = GazeShiftDetector.load(model_path)
    reasoner = Reasoner(create_backend("heuristic"), strategy=strategy, seed=seed)
    cfg = GateConfig(fps=ds.fps)
    train, sequences = build_streams(ds, train_eps, detector, reasoner, cfg)
    test, _ = build_streams(ds, test_eps, detector, reasoner, cfg)
    if not test:
        raise EvaluationError(
            f"{ds.root}: no test person was tracked within range; nothing to score"
        )
    fitted = fit_on_train(train, sequences)
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    calibration = calibration_report(fitted, test, out, train=train)
    rows = evaluate_streams(test, fitted, cost)
    meta = {
        "dataset": str(ds.root),
        "model": str(model_path),
        "costs": asdict(cost),
        "tau": cost.tau,
        "train_people": len(train),
        "test_people": len(test),
        "test_interactants": sum(s.interact for s in test),
        "test_ticks": sum(len(s.ticks) for s in test),
        "decision_model": fitted.model.to_dict(),
        "stage2": {"backend": "heuristic", "strategy": strategy, "seed": seed},
    }
    result = PolicyEvaluation(rows, calibration, meta)
    if out is not None:
        write_outputs(out, rows, calibration, meta, frontier(test, fitted, cost))
        write_json(out / "decision_model.json", fitted.model.to_dict())
    return result
