"""Which topics of a bag feed which stream: the defaults, then a rule by message type.

Rule when a default topic is absent (documented in docs/formats.md):

* rgb: ``/zed/zed_node/rgb/image_rect_color``, then its ``/compressed`` twin, then any
  sensor_msgs Image/CompressedImage topic whose name does not mention depth, ranked by
  (name mentions rgb/color/image_rect, raw before compressed, most messages, name).
* depth: ``/zed/zed_node/depth/depth_registered``, then image topics whose name mentions
  depth, ranked by (depth_registered first, raw before compressed, most messages, name).
* twist: ``/cmd_vel``, then Twist/TwistStamped topics (cmd_vel in the name first).
* audio: ``/audio/audio``, then AudioData/AudioDataStamped topics.
* skeletons: zed_msgs/msg/ObjectsStamped topics (body_trk in the name first).

An explicit override must exist with a fitting type, else a RecordingError lists the
candidates.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

from readtheroom.errors import RecordingError

from .decode import COMPRESSED_IMAGE, IMAGE, IMAGE_TYPES, TWIST_TYPES
from .typestore import AUDIO_DATA, AUDIO_DATA_STAMPED, AUDIO_INFO, ZED_OBJECTS
from .writer import DEFAULT_AUDIO_TOPIC, DEFAULT_DEPTH_TOPIC, DEFAULT_RGB_TOPIC, DEFAULT_TWIST_TOPIC

AUDIO_TYPES = (AUDIO_DATA, AUDIO_DATA_STAMPED)


@dataclass(frozen=True, slots=True)
class Streams:
    rgb: str
    depth: str | None
    twist: str | None
    audio: str | None
    audio_info: str | None
    skeletons: str | None
    notes: tuple[str, ...]

    def roles(self) -> dict[str, str | None]:
        return {
            "rgb": self.rgb,
            "depth": self.depth,
            "twist": self.twist,
            "audio": self.audio,
            "skeletons": self.skeletons,
        }


def _is_depthlike(name: str) -> bool:
    return "depth" in name.lower()


def _pick(
    role: str,
    where: str,
    topics: Mapping[str, str],
    counts: Mapping[str, int],
    *,
    types: tuple[str, ...],
    notes: list[str],
    override: str | None = None,
    defaults: tuple[str, ...] = (),
    keep: Callable[[str], bool] = lambda t: True,
    rank: Callable[[str], tuple[int, ...]] = lambda t: (),
) -> str | None:
    """The topic for ``role``: ``override``, else the first default present, else the
    best-ranked topic of a fitting type that ``keep`` accepts (ambiguity goes to ``notes``)."""
    if override is not None:
        if topics.get(override) in types:
            return override
        fitting = sorted(t for t, ty in topics.items() if ty in types)
        raise RecordingError(
            f"{where}: {role} topic {override!r} "
            + ("is not in the bag" if override not in topics else f"has type {topics[override]}")
            + f"; {role} topics here: {fitting or 'none'}"
        )
    for name in defaults:
        if topics.get(name) in types:
            return name
    candidates = [t for t, ty in topics.items() if ty in types and keep(t)]
    if not candidates:
        return None
    candidates.sort(key=lambda t: (*rank(t), -counts.get(t, 0), t))
    if len(candidates) > 1:
        notes.append(
            f"several {role} topics ({', '.join(candidates)}): using {candidates[0]} "
            f"(pass {role}_topic= / --{role}-topic to choose)"
        )
    return candidates[0]


def select_streams(
    where: str,
    topics: Mapping[str, str],
    counts: Mapping[str, int],
    *,
    rgb_topic: str | None = None,
    depth_topic: str | None = None,
    twist_topic: str | None = None,
    audio_topic: str | None = None,
) -> Streams:
    """Choose the topic for each stream from ``topics`` (name -> message type)."""
    overrides = {"rgb": rgb_topic, "depth": depth_topic, "twist": twist_topic, "audio": audio_topic}
    rgb, depth, twist, audio, audio_info, skeletons, notes = _choose(
        where, topics, counts, overrides
    )
    if rgb is None:
        found = ", ".join(f"{t} ({ty})" for t, ty in sorted(topics.items())) or "no topics"
        raise RecordingError(
            f"{where}: no RGB image topic (sensor_msgs/msg/{IMAGE.rsplit('/', 1)[-1]} or "
            f"CompressedImage) besides depth; found {found}; record the camera (`readtheroom inspect` lists a "
            "bag's topics)"
        )
    return Streams(rgb, depth, twist, audio, audio_info, skeletons, notes)


def stream_roles(
    where: str, topics: Mapping[str, str], counts: Mapping[str, int]
) -> tuple[dict[str, str | None], tuple[str, ...]]:
    """Each stream's topic (None where the bag has none, the camera included) and the
    notes on ambiguous choices: what ``inspect`` shows for a bag the pipeline cannot run on."""
    rgb, depth, twist, audio, _, skeletons, notes = _choose(where, topics, counts)
    roles = {"rgb": rgb, "depth": depth, "twist": twist, "audio": audio, "skeletons": skeletons}
    return roles, notes


_Choice = tuple[
    str | None, str | None, str | None, str | None, str | None, str | None, tuple[str, ...]
]


def _choose(
    where: str,
    topics: Mapping[str, str],
    counts: Mapping[str, int],
    overrides: Mapping[str, str | None] | None = None,
) -> _Choice:
    """Each stream's topic; ``overrides`` maps a role (rgb, depth, twist, audio) to the
    topic the caller named for it."""
    given = overrides or {}
    rgb_topic = given.get("rgb")
    notes: list[str] = []

    def compressed_last(t: str) -> int:
        return int(topics[t] == COMPRESSED_IMAGE)

    depth = _pick(
        "depth", where, topics, counts,
        override=given.get("depth"),
        defaults=(DEFAULT_DEPTH_TOPIC,),
        types=IMAGE_TYPES,
        keep=lambda t: _is_depthlike(t) and t != rgb_topic,
        rank=lambda t: (int("depth_registered" not in t), compressed_last(t)),
        notes=notes,
    )  # fmt: skip
    rgb = _pick(
        "rgb", where, topics, counts,
        override=rgb_topic,
        defaults=(DEFAULT_RGB_TOPIC, DEFAULT_RGB_TOPIC + "/compressed"),
        types=IMAGE_TYPES,
        keep=lambda t: not _is_depthlike(t) and t != depth,
        rank=lambda t: (
            int(not any(k in t.lower() for k in ("rgb", "color", "image_rect"))),
            compressed_last(t),
        ),
        notes=notes,
    )  # fmt: skip
    twist = _pick(
        "twist", where, topics, counts,
        override=given.get("twist"),
        defaults=(DEFAULT_TWIST_TOPIC,),
        types=TWIST_TYPES,
        rank=lambda t: (int("cmd_vel" not in t),),
        notes=notes,
    )  # fmt: skip
    audio = _pick(
        "audio", where, topics, counts,
        override=given.get("audio"), defaults=(DEFAULT_AUDIO_TOPIC,), types=AUDIO_TYPES,
        notes=notes,
    )  # fmt: skip
    info_topics = sorted(t for t, ty in topics.items() if ty == AUDIO_INFO)
    audio_info = None
    if audio is not None and info_topics:
        audio_info = audio + "_info" if audio + "_info" in info_topics else info_topics[0]
    skeletons = _pick(
        "skeletons", where, topics, counts,
        types=(ZED_OBJECTS,),
        rank=lambda t: (int("body_trk" not in t),),
        notes=notes,
    )  # fmt: skip
    return rgb, depth, twist, audio, audio_info, skeletons, tuple(notes)
