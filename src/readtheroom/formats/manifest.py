"""Dataset manifest ``dataset.json``: the episodes of a deployment, their day and split,
their files (relative to the dataset folder) and the people in them."""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

from readtheroom.atomic import write_json
from readtheroom.errors import FormatError

MANIFEST = "dataset.json"
INTENTS = ("interact", "donot", "unaware")
ROLES = ("main", "companion", "bystander")
SPLITS = ("train", "test")
_REQUIRED = object()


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

    def known_people(self) -> dict[str, frozenset[int]]:
        """Episode id -> the person ids the manifest lists (empty when it lists none)."""
        return {e.episode_id: frozenset(p.person_id for p in e.people) for e in self.episodes}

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
    """Read ``dataset.json`` (or the folder holding it). Every field is checked for its
    type and range (booleans are JSON booleans, not "false"), episode ids and person ids
    are unique, and file paths stay inside the dataset folder; a violation is one line
    naming the field, e.g. ``episodes[3].day``."""
    r = Path(root)
    path = r / MANIFEST if r.is_dir() else r
    if not path.is_file():
        raise FormatError(
            f"{path}: no dataset manifest; create one with `readtheroom simulate` "
            "or write dataset.json as docs/formats.md describes"
        )
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as err:
        raise FormatError(f"{path}: not valid JSON ({err}); see docs/formats.md") from err
    f = _Fields(path)
    if not isinstance(raw, dict):
        raise FormatError(f"{path}: the manifest must be a JSON object with an 'episodes' list")
    fps = f.number(raw, "fps", "", default=15.0, positive=True)
    episodes_raw = raw.get("episodes")
    if not isinstance(episodes_raw, list):
        raise FormatError(
            f"{path}: 'episodes' must be a list of episode objects; see docs/formats.md"
        )
    episodes = tuple(f.episode(e, f"episodes[{i}]") for i, e in enumerate(episodes_raw))
    ids = [e.episode_id for e in episodes]
    if len(set(ids)) < len(ids):
        dup = next(i for i, e in enumerate(ids) if e in ids[:i])
        raise FormatError(f"{path}: episodes[{dup}].episode_id {ids[dup]!r} is used twice")
    meta = {k: v for k, v in raw.items() if k not in ("episodes", "fps", "version")}
    return Dataset(root=path.parent, episodes=episodes, fps=fps, meta=meta)


class _Fields:
    """Typed reads of manifest fields, each error naming the file and the field."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def _bad(self, where: str, what: str, value: object) -> FormatError:
        return FormatError(
            f"{self.path}: {where} must be {what}, got {value!r}; see docs/formats.md"
        )

    def _get(self, obj: dict[str, Any], key: str, where: str, default: object) -> object:
        if key not in obj:
            if default is _REQUIRED:
                raise FormatError(f"{self.path}: {where}{key} is missing; see docs/formats.md")
            return default
        return obj[key]

    def number(
        self, obj: dict[str, Any], key: str, where: str, default: object = _REQUIRED,
        positive: bool = False,
    ) -> float:  # fmt: skip
        v = self._get(obj, key, where, default)
        ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
        if not ok or (positive and v <= 0) or (not positive and v < 0):  # type: ignore[operator]
            raise self._bad(
                f"{where}{key}", "a finite number" + (" > 0" if positive else " >= 0"), v
            )
        return float(v)  # type: ignore[arg-type]

    def integer(self, obj: dict[str, Any], key: str, where: str) -> int:
        v = self._get(obj, key, where, _REQUIRED)
        if not isinstance(v, int) or isinstance(v, bool):
            raise self._bad(f"{where}{key}", "a whole number", v)
        return v

    def text(self, obj: dict[str, Any], key: str, where: str, default: object = _REQUIRED,
             choices: tuple[str, ...] = ()) -> str:  # fmt: skip
        v = self._get(obj, key, where, default)
        if not isinstance(v, str) or not v.strip() or (choices and v not in choices):
            raise self._bad(
                f"{where}{key}",
                f"one of {', '.join(choices)}" if choices else "a non-empty string",
                v,
            )
        return v

    def flag(self, obj: dict[str, Any], key: str, where: str, default: bool) -> bool:
        v = self._get(obj, key, where, default)
        if not isinstance(v, bool):
            raise self._bad(f"{where}{key}", "true or false (a JSON boolean)", v)
        return v

    def files(self, obj: dict[str, Any], where: str) -> dict[str, str]:
        v = self._get(obj, "files", where, {})
        if not isinstance(v, dict):
            raise self._bad(f"{where}files", "an object of kind -> relative path", v)
        for kind, rel in v.items():
            p = PurePosixPath(rel) if isinstance(rel, str) else None
            if p is None or not rel or p.is_absolute() or ".." in p.parts or "\\" in rel:
                raise self._bad(
                    f"{where}files.{kind}", "a path relative to the dataset folder, inside it", rel
                )
        return {str(k): str(rel) for k, rel in v.items()}

    def person(self, p: object, where: str) -> PersonEntry:
        if not isinstance(p, dict):
            raise self._bad(where, "a person object", p)
        w = f"{where}."
        return PersonEntry(
            person_id=self.integer(p, "person_id", w),
            intent=self.text(p, "intent", w, "unknown"),
            role=self.text(p, "role", w, "main", ROLES),
            interactant=self.flag(p, "interactant", w, True),
            disposed=self.flag(p, "disposed", w, False),
        )

    def episode(self, e: object, where: str) -> EpisodeEntry:
        if not isinstance(e, dict):
            raise self._bad(where, "an episode object", e)
        w = f"{where}."
        day = self.integer(e, "day", w)
        people_raw = self._get(e, "people", w, [])
        if not isinstance(people_raw, list):
            raise self._bad(f"{w}people", "a list of person objects", people_raw)
        people = tuple(self.person(p, f"{w}people[{i}]") for i, p in enumerate(people_raw))
        pids = [p.person_id for p in people]
        if len(set(pids)) < len(pids):
            raise FormatError(f"{self.path}: {w}people list person_id(s) twice: {pids}")
        return EpisodeEntry(
            episode_id=self.text(e, "episode_id", w),
            day=day,
            split=self.text(e, "split", w, "train" if day in (2, 3, 4) else "test", SPLITS),
            duration_s=self.number(e, "duration_s", w, 0.0),
            files=self.files(e, w),
            people=people,
            group=self.flag(e, "group", w, False),
            disposal=self.flag(e, "disposal", w, False),
            seated=self.flag(e, "seated", w, True),
        )
