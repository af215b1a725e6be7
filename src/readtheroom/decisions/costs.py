"""The explicit costs behind every decision rule (paper appendix "POMDP Soundness").

State is binary, Interact (I) or not (N: no intent, or unaware). The per-person episode
ends with Approach or Leave; Probe defers at a small cost:

=========  ===========  =============
action     s = I        s = N
=========  ===========  =============
approach   ``+r_hit``   ``-c_intrude``
leave      ``-c_miss``  ``0``
probe      ``-c_probe`` ``-c_probe``
=========  ===========  =============

Approach beats Leave iff ``b * r_hit - (1 - b) * c_intrude > -b * c_miss``, that is iff
``b > tau* = c_intrude / (r_hit + c_miss + c_intrude)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from readtheroom.errors import ConfigError
from readtheroom.records import Action

#: Order of the terminal-and-probe actions in every value array of this package.
ACTIONS: tuple[Action, ...] = (Action.APPROACH, Action.LEAVE, Action.PROBE)


@dataclass(frozen=True, slots=True)
class Costs:
    """Rewards and costs, in one arbitrary utility unit (an intrusion = 1).

    Defaults make the two errors equally bad, as the paper's evaluation (and
    ``eval policies``' intrusions + misses) counts them: a miss forgoes ``r_hit`` and adds
    ``c_miss``, an intrusion costs ``c_intrude``, and ``r_hit + c_miss = c_intrude``, so
    ``tau* = 1/2``. One probe step (2 s of hovering, a little awkward) costs 5 % of an
    intrusion and one Stage II call (five analyses, ~10 s of latency budget and a fee) 2 %.
    (``c_probe`` was checked on the train splits of four simulated deployments against
    0.02, 0.01 and 0.005: 0.05 made the fewest errors there; docs/decisions.md.)
    """

    r_hit: float = 0.5  # approaching a person who wants to interact
    c_intrude: float = 1.0  # approaching a person without intent
    c_miss: float = 0.5  # leaving a person with intent (beyond forgoing r_hit)
    c_probe: float = 0.05  # one probe step (2 s) of deferral
    c_vlm: float = 0.02  # one Stage II call

    def __post_init__(self) -> None:
        for name in ("r_hit", "c_intrude", "c_miss", "c_probe", "c_vlm"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ConfigError(f"Costs.{name} = {value!r}; costs must be finite and >= 0")
        if self.r_hit + self.c_miss + self.c_intrude <= 0:
            raise ConfigError("Costs: r_hit + c_miss + c_intrude must be > 0")

    @property
    def tau(self) -> float:
        """Belief in Interact above which Approach beats Leave (the myopic threshold)."""
        return self.c_intrude / (self.r_hit + self.c_miss + self.c_intrude)

    def reward_matrix(self) -> npt.NDArray[np.float64]:
        """``R[a, s]`` for a in :data:`ACTIONS`, s in (I, N)."""
        return np.array(
            [
                [self.r_hit, -self.c_intrude],
                [-self.c_miss, 0.0],
                [-self.c_probe, -self.c_probe],
            ]
        )

    def utilities(self, p_interact: float | npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Expected one-step utility of each action at belief ``p_interact``.

        Shape ``(3,)`` for a scalar belief, ``(n, 3)`` for ``n`` beliefs.
        """
        p = np.asarray(p_interact, dtype=float)
        b = np.stack([p, 1.0 - p], axis=-1)
        out: npt.NDArray[np.float64] = b @ self.reward_matrix().T
        return out
