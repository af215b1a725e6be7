"""Dataset manifest ``dataset.json``: the episodes of a deployment, their day and split,
their files (relative to the dataset folder) and the people in them."""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from readtheroom.atomic import write_json
from readtheroom.errors import FormatError

MANIFEST = "dataset.json"
INTENTS = ("interact", "donot", "unaware")


@dataclass(frozen=True, slots=True)
class PersonEntry:
    person_id: int
    intent: str  # interact | donot | unaware (latent ground truth, where known)
    role: str = "main"  # main | companion | bystander
    interactant: bool = True  # an annotated person the robot probed
    disposed: bool = False


@dataclass(frozen=True, slots=True)
class EpisodeEntry:
    episode_id: str
    day: int
    split: str  # train | test
    duration_s: float
    files: dict[str, str]  # bag, keypoints, annotations -> path relative to the dataset
    people: tuple[PersonEntry, ...] = ()
    group: bool = False
    disposal: bool = False
    seated: bool = True

    @property
    def main_person(self) -> PersonEntry | None:
        return next((p for p in self.people if p.role == "main"), None)


@dataclass(frozen=True)
class Dataset:
    root: Path
    episodes: tuple[EpisodeEntry, ...]
    fps: float = 15.0
    meta: dict[str, Any] = field(default_factory=dict)

    def split(self, name: str) -> tuple[EpisodeEntry, ...]:
        return tuple(e for e in self.episodes if e.split == name)

    def days(self, days: set[int]) -> tuple[EpisodeEntry, ...]:
        return tuple(e for e in self.episodes if e.day in days)

    def path(self, episode: EpisodeEntry, kind: str) -> Path:
        try:
            return self.root / episode.files[kind]
        except KeyError:
            raise FormatError(
                f"{self.root / MANIFEST}: episode {episode.episode_id} has no {kind!r} file "
                f"(has: {', '.join(episode.files) or 'none'})"
            ) from None

    def episode(self, episode_id: str) -> EpisodeEntry:
        for e in self.episodes:
            if e.episode_id == episode_id:
                return e
        raise FormatError(f"{self.root / MANIFEST}: no episode {episode_id!r}")

    def to_json(self) -> dict[str, Any]:
        return {
            "version": 1,
            "fps": self.fps,
            **self.meta,
            "episodes": [
                {**asdict(e), "people": [asdict(p) for p in e.people]} for e in self.episodes
            ],
        }

    def write(self) -> None:
        write_json(self.root / MANIFEST, self.to_json())


def read_dataset(root: str | os.PathLike[str]) -> Dataset:
    r = Path(root)
    path = r / MANIFEST if r.is_dir() else r
    if not path.is_file():
        raise FormatError(
            f"{path}: no dataset manifest; create one with `readtheroom simulate` "
            "or write dataset.json as docs/formats.md describes"
        )
    try:
        raw = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise FormatError(f"{path}: not valid JSON ({err})") from err
    try:
        episodes = tuple(
            EpisodeEntry(
                episode_id=str(e["episode_id"]),
                day=int(e["day"]),
                split=str(e.get("split", "train" if int(e["day"]) in (2, 3, 4) else "test")),
                duration_s=float(e.get("duration_s", 0.0)),
                files={str(k): str(v) for k, v in e.get("files", {}).items()},
                people=tuple(
                    PersonEntry(
                        person_id=int(p["person_id"]),
                        intent=str(p.get("intent", "unknown")),
                        role=str(p.get("role", "main")),
                        interactant=bool(p.get("interactant", True)),
                        disposed=bool(p.get("disposed", False)),
                    )
                    for p in e.get("people", [])
                ),
                group=bool(e.get("group", False)),
                disposal=bool(e.get("disposal", False)),
                seated=bool(e.get("seated", True)),
            )
            for e in raw["episodes"]
        )
    except (KeyError, TypeError, ValueError) as err:
        raise FormatError(
            f"{path}: malformed episode entry ({err!r}); see docs/formats.md"
        ) from err
    meta = {k: v for k, v in raw.items() if k not in ("episodes", "fps", "version")}
    return Dataset(root=path.parent, episodes=episodes, fps=float(raw.get("fps", 15.0)), meta=meta)
