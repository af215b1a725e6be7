"""What the decision model is fitted on and replayed over: one person's stream of 2 s
steps (*ticks*), each with the preamble that fired in it and the Stage II answer its clip
got. ``evaluation.streams`` builds them from a dataset.

A stream may also carry what the streaming engine would see of the person, frame by
frame (``frames``), every Stage I event of theirs (``preambles``), and the answer of every
clip the decision layer might ask for (``answers``). ``evaluation.replay`` drives the
engine's :class:`~readtheroom.decisions.layer.DecisionLayer` with those. A stream built
by hand holds its ticks alone; the replay then sees the person throughout their ticks.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from readtheroom.decisions.voi import TICK
from readtheroom.records import PreambleEvent, ReasoningResult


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
class ClipAnswer:
    """The Stage II answer of one clip (``None``: Stage II failed on it) and the clip's
    end, when the answer exists."""

    result: ReasoningResult | None
    t_end_s: float


@dataclass(frozen=True)
class PersonStream:
    episode_id: str
    person_id: int
    interact: bool  # latent truth: intent == "interact"
    t_first_s: float  # first time the person is tracked within range
    ticks: tuple[Tick, ...]
    t_annotated_s: float | None = None  # end of the annotated decision interval, if any
    day: int | None = None  # the recording day (calibrators are chosen across days)
    #: (t_s, distance_m) of every frame the person is tracked in (empty: built by hand)
    frames: tuple[tuple[float, float], ...] = ()
    #: every Stage I event of the person, in time order (a step may hold two)
    preambles: tuple[PreambleEvent, ...] = ()
    #: by event id: the answer of each preamble's clip and of each step's plain clip
    answers: Mapping[str, ClipAnswer] = field(default_factory=dict)
    #: the recording's frame count and rate (the engine's frame grid)
    n_frames: int = 0
    fps: float = 15.0
