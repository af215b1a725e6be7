"""A per-person belief over intent, carried across Stage II answers.

The paper decides per 2 s clip without memory (appendix "POMDP Soundness"). Here each
person gets a recursive Bayes filter over ``s in {Interact, Not}``:

- **Bayes bridge**: a calibrated discriminative posterior ``q(s | o)`` becomes a likelihood
  ``Z(o | s) ∝ q(s | o) / pi(s)``, ``pi`` being the prior the calibrator was fitted under
  (the Interact rate of the calibration clips).
- **Transition** ``T(s' | s, a)`` per 2 s step and per robot action: a two-state Markov
  chain with ``lose[a] = P(I -> N)`` and ``gain[a] = P(N -> I)``. Its n-step power has a
  closed form, so the prediction works for any elapsed time:
  ``p(t + n * step) = p_inf + (1 - lose - gain)^n * (p(t) - p_inf)``,
  ``p_inf = gain / (lose + gain)``.
- **Update** ``b'(s) ∝ Z(o | s)^w * sum_s0 T(s | s0, a) b(s0)``: predict to the answer's
  time, then correct. ``w`` (``evidence_weight``, 1 by default) tempers each answer: the
  answers about one person are not independent given the state (the same look is seen by
  two overlapping clips, one person's manner colours every clip), and multiplying them
  as if they were makes the belief overconfident. ``eval policies`` fits ``w`` on the
  train split (the prequential log loss of the belief, docs/decisions.md).

Everything is pure computation: no I/O, no clocks; the caller passes ``t_s``.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from readtheroom.errors import ConfigError, DecisionError
from readtheroom.records import Action

#: Probabilities are kept inside [P_MIN, 1 - P_MIN] so that no single answer is final.
P_MIN = 1e-4


def _check_p(name: str, p: float) -> float:
    if not (np.isfinite(p) and 0.0 <= p <= 1.0):
        raise DecisionError(f"{name} = {p!r}; a probability must lie in [0, 1]")
    return float(p)


@dataclass(frozen=True, slots=True)
class BayesBridge:
    """``Z(o | s) ∝ q(s | o) / pi(s)``: turns a calibrated posterior into a likelihood."""

    prior_interact: float = 0.5  # pi(Interact) of the data the calibrator was fitted on
    evidence_weight: float = 1.0  # w in Z^w: 1 = answers independent given the state

    def __post_init__(self) -> None:
        if not 0.0 < self.prior_interact < 1.0:
            raise ConfigError(
                f"BayesBridge.prior_interact = {self.prior_interact}; need 0 < pi < 1"
            )
        if not 0.0 < self.evidence_weight <= 1.0:
            raise ConfigError(
                f"BayesBridge.evidence_weight = {self.evidence_weight}; need 0 < w <= 1"
            )

    def likelihood_ratio(self, q_interact: float) -> float:
        """``Z(o | I) / Z(o | N) = [q / pi] / [(1 - q) / (1 - pi)]``."""
        q = float(np.clip(_check_p("q_interact", q_interact), P_MIN, 1.0 - P_MIN))
        pi = self.prior_interact
        return (q / pi) / ((1.0 - q) / (1.0 - pi))

    def update(self, belief_interact: float, q_interact: float) -> float:
        """Posterior P(I) after one answer, from belief ``b`` and calibrated ``q``."""
        b = _check_p("belief_interact", belief_interact)
        lr = self.likelihood_ratio(q_interact) ** self.evidence_weight
        post = b * lr / (b * lr + (1.0 - b))
        return float(np.clip(post, P_MIN, 1.0 - P_MIN))


def _default_lose() -> dict[Action | None, float]:
    # An ignored approach (robot approached, the person did not engage) wears intent down
    # more than plain waiting does; leaving ends the person's episode, so it barely matters.
    return {None: 0.02, Action.PROBE: 0.03, Action.APPROACH: 0.10, Action.LEAVE: 0.05}


def _default_gain() -> dict[Action | None, float]:
    # A probing robot draws attention: unaware people may notice it and become interested.
    return {None: 0.02, Action.PROBE: 0.04, Action.APPROACH: 0.03, Action.LEAVE: 0.01}


@dataclass(frozen=True)
class TransitionModel:
    """Per-step (``step_s``) switch probabilities, by the robot's last action.

    ``lose[a] = T(N | I, a)``, ``gain[a] = T(I | N, a)``; key ``None`` is "no action yet".
    Requires ``lose + gain <= 1`` (no oscillating chains) so fractional steps are defined.
    """

    step_s: float = 2.0
    lose: Mapping[Action | None, float] = field(default_factory=_default_lose)
    gain: Mapping[Action | None, float] = field(default_factory=_default_gain)

    def __post_init__(self) -> None:
        if not self.step_s > 0:
            raise ConfigError(f"TransitionModel.step_s = {self.step_s}; must be > 0")
        for a in set(self.lose) | set(self.gain):
            lo, ga = self.lose.get(a, 0.0), self.gain.get(a, 0.0)
            if not (0 <= lo <= 1 and 0 <= ga <= 1 and lo + ga <= 1):
                raise ConfigError(
                    f"TransitionModel for action {a}: lose={lo}, gain={ga}; "
                    "need both in [0, 1] and lose + gain <= 1"
                )

    @classmethod
    def static(cls, step_s: float = 2.0) -> TransitionModel:
        """Intent never changes (the paper's per-clip assumption, extended over time)."""
        return cls(step_s=step_s, lose={}, gain={})

    def rates(self, action: Action | None) -> tuple[float, float]:
        return float(self.lose.get(action, 0.0)), float(self.gain.get(action, 0.0))

    def matrix(self, action: Action | None) -> np.ndarray:
        """One-step ``T[s, s']`` with s, s' in (I, N)."""
        lo, ga = self.rates(action)
        return np.array([[1.0 - lo, lo], [ga, 1.0 - ga]])

    def predict(self, p_interact: float, dt_s: float, action: Action | None) -> float:
        """P(I) after ``dt_s`` seconds under ``action`` (closed-form n-step power)."""
        p = _check_p("p_interact", p_interact)
        if dt_s < 0:
            raise DecisionError(f"belief prediction dt_s = {dt_s}; time must not run backwards")
        lo, ga = self.rates(action)
        if lo + ga == 0.0 or dt_s == 0.0:
            return p
        p_inf = ga / (lo + ga)
        lam = 1.0 - lo - ga
        return float(p_inf + lam ** (dt_s / self.step_s) * (p - p_inf))

    @classmethod
    def fit(
        cls,
        sequences: Iterable[Sequence[tuple[bool, Action | None]]],
        step_s: float = 2.0,
        prior_count: float = 1.0,
        prior: TransitionModel | None = None,
    ) -> TransitionModel:
        """Fit switch rates from per-step ``(is_interact, action_during_step)`` sequences.

        Counts ``I -> N`` and ``N -> I`` moves per action, shrunk towards ``prior`` (the
        defaults) with ``prior_count`` pseudo-steps, so that actions seen rarely keep a
        sensible rate.
        """
        base = prior or cls(step_s=step_s)
        moves: dict[Action | None, np.ndarray] = {}  # a -> [[I->I, I->N], [N->I, N->N]]
        for seq in sequences:
            for (s0, a), (s1, _) in itertools.pairwise(seq):
                m = moves.setdefault(a, np.zeros((2, 2)))
                m[0 if s0 else 1, 0 if s1 else 1] += 1
        lose, gain = dict(base.lose), dict(base.gain)
        for a, m in moves.items():
            lo0, ga0 = base.rates(a)
            lose[a] = (m[0, 1] + prior_count * lo0) / (m[0].sum() + prior_count)
            gain[a] = (m[1, 0] + prior_count * ga0) / (m[1].sum() + prior_count)
            total = lose[a] + gain[a]
            if total > 1.0:  # keep the chain non-oscillating
                lose[a], gain[a] = lose[a] / total, gain[a] / total
        return cls(step_s=step_s, lose=lose, gain=gain)


class BeliefFilter:
    """Streaming belief for one person: ``predict`` between answers, ``update`` at each.

    ``update(q, t_s)`` first predicts from the last time to ``t_s`` under the last action,
    then applies the Bayes bridge. ``predict(t_s, last_action)`` records the action the
    robot took since the last step, which drives later transitions.
    """

    def __init__(
        self,
        prior_interact: float = 0.5,
        transitions: TransitionModel | None = None,
        bridge: BayesBridge | None = None,
    ) -> None:
        self.prior_interact = _check_p("prior_interact", prior_interact)
        self.transitions = transitions or TransitionModel()
        self.bridge = bridge or BayesBridge(prior_interact if 0 < prior_interact < 1 else 0.5)
        self.reset()

    def reset(self, t_s: float | None = None) -> None:
        self.p_interact = self.prior_interact
        self.t_s = t_s
        self.last_action: Action | None = None
        self.n_updates = 0

    def _advance(self, t_s: float) -> None:
        if self.t_s is None:
            self.t_s = t_s
            return
        if t_s < self.t_s:
            raise DecisionError(
                f"belief filter: time went back from {self.t_s:.3f} s to {t_s:.3f} s; "
                "feed answers in time order or reset() the filter"
            )
        self.p_interact = self.transitions.predict(
            self.p_interact, t_s - self.t_s, self.last_action
        )
        self.t_s = t_s

    def predict(self, t_s: float, last_action: Action | None = None) -> float:
        """Propagate to ``t_s``; ``last_action`` is what the robot did in between."""
        if last_action is not None:
            self.last_action = last_action
        self._advance(t_s)
        return self.p_interact

    def update(self, q_interact: float, t_s: float) -> float:
        """Fold in one calibrated Stage II answer at ``t_s``; returns the new P(I)."""
        self._advance(t_s)
        self.p_interact = self.bridge.update(self.p_interact, q_interact)
        self.n_updates += 1
        return self.p_interact
