"""``eval policies`` one task per episode: an episode's person streams (Stage I and the
keypoint ``heuristic``'s answers, :func:`~readtheroom.evaluation.streams.build_streams`)
as plain JSON, so any executor can run it and a rerun can resume from the kept results.

The JSON is lossless for what the replay and the fit read: every float as Python writes
it back, the events and answers through their own ``to_dict`` / ``from_dict``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from readtheroom.decisions.streams import ClipAnswer, PersonStream, Tick
from readtheroom.evaluation.episode_stamp import episode_stamp
from readtheroom.formats.manifest import Dataset, EpisodeEntry
from readtheroom.records import Action, PreambleEvent
from readtheroom.stage1.config import GateConfig
from readtheroom.stage1.detectors import Detector
from readtheroom.stage2.reasoner import result_from_dict, result_to_dict

#: What the transition fit reads of a person: ``(is_interact, action)`` per interval.
Sequence_ = list[tuple[bool, Action | None]]


@dataclass(frozen=True)
class StreamsJob:
    """One episode's streams, as an executor ships it: the manifest (the task reads the
    episode's keypoints and annotations itself), the detector, the gate's config and the
    heuristic reasoner's strategy and seed (the task builds its own reasoner)."""

    dataset: Dataset
    episode: EpisodeEntry
    detector: Detector
    config: GateConfig
    strategy: str
    seed: int

    def stamp(self, detector_id: str) -> str:
        stage2 = {"backend": "heuristic", "strategy": self.strategy, "seed": self.seed}
        return episode_stamp(self.dataset, self.episode, detector_id, self.config, stage2=stage2)


def episode_streams(job: StreamsJob) -> dict[str, Any]:
    """Every person stream of one episode, with its annotation sequence (module-level,
    so a remote executor can ship it). A bad episode raises: the batch reports it."""
    from readtheroom.evaluation.streams import episode_people
    from readtheroom.stage2 import Reasoner, create_backend

    reasoner = Reasoner(create_backend("heuristic"), strategy=job.strategy, seed=job.seed)
    got = episode_people(job.dataset, job.episode, job.detector, reasoner, job.config)
    return {
        "people": [
            {
                "stream": stream_to_dict(s),
                "sequence": [[i, None if a is None else a.value] for i, a in seq],
            }
            for s, seq in got
        ]
    }


def people_of(result: dict[str, Any]) -> list[tuple[PersonStream, Sequence_]]:
    """:func:`episode_streams`' result read back."""
    return [
        (
            stream_from_dict(p["stream"]),
            [(bool(i), None if a is None else Action(a)) for i, a in p["sequence"]],
        )
        for p in result["people"]
    ]


#: The fields of a stream that JSON holds as they are; the others hold records.
_PLAIN_FIELDS = (
    "episode_id",
    "person_id",
    "interact",
    "t_first_s",
    "t_annotated_s",
    "day",
    "n_frames",
    "fps",
)


def stream_to_dict(s: PersonStream) -> dict[str, Any]:
    return {
        **{name: getattr(s, name) for name in _PLAIN_FIELDS},
        "ticks": [
            {
                "t_s": t.t_s,
                "preamble": _event(t.preamble),
                "answer": None if t.answer is None else result_to_dict(t.answer),
                "answer_t_s": t.answer_t_s,
                "kind": t.kind,
            }
            for t in s.ticks
        ],
        "frames": [list(f) for f in s.frames],
        "preambles": [e.to_dict() for e in s.preambles],
        "answers": {k: _answer_to_dict(a) for k, a in s.answers.items()},
    }


def stream_from_dict(d: dict[str, Any]) -> PersonStream:
    return PersonStream(
        **{name: d[name] for name in _PLAIN_FIELDS},
        ticks=tuple(
            Tick(
                t["t_s"],
                None if t["preamble"] is None else PreambleEvent.from_dict(t["preamble"]),
                None if t["answer"] is None else result_from_dict(t["answer"]),
                t["answer_t_s"],
                t["kind"],
            )
            for t in d["ticks"]
        ),
        frames=tuple((f[0], f[1]) for f in d["frames"]),
        preambles=tuple(PreambleEvent.from_dict(e) for e in d["preambles"]),
        answers={k: _answer_from_dict(a) for k, a in d["answers"].items()},
    )


def _event(e: PreambleEvent | None) -> dict[str, Any] | None:
    return None if e is None else e.to_dict()


def _answer_to_dict(a: ClipAnswer) -> dict[str, Any]:
    return {"result": None if a.result is None else result_to_dict(a.result), "t_end_s": a.t_end_s}


def _answer_from_dict(d: dict[str, Any]) -> ClipAnswer:
    result = d["result"]
    return ClipAnswer(None if result is None else result_from_dict(result), d["t_end_s"])
