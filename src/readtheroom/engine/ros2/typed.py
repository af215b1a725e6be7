"""Typed outputs: readtheroom_msgs and the ROS4HRI (REP-155) engagement topics.

The message packages are built from msgs/ at install time (``make msgs``: the rosidl
generators from PyPI, no ROS installation). When they are not built the node keeps its
JSON topic only and says so once; :func:`typed_messages` returns None then.

ROS4HRI mapping (documented in docs/ros2.md): each tracked person ``k`` is the ROS4HRI
person ``p<k>`` (a topic name token may not start with a digit); its
``/humans/persons/p<k>/engagement_status`` carries hri_msgs/EngagementLevel from the
latest decision: Approach -> ENGAGING, Leave -> DISENGAGED, Probe -> UNKNOWN (Probe is
"not known yet": the robot is still asking). ``/humans/persons/tracked`` lists the
persons of the latest frame.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

from readtheroom.engine.ros2.settings import NodeConfig
from readtheroom.records import Action, Decision, Intent, PreambleEvent

logger = logging.getLogger(__name__)

MSG_PACKAGES = ("readtheroom_msgs", "hri_msgs")


@dataclass(frozen=True)
class TypedMessages:
    """The generated message classes the node publishes."""

    Decision: Any
    CallStatus: Any
    Trigger: Any
    EngagementLevel: Any
    IdsList: Any


def typed_messages() -> TypedMessages | None:
    """The generated classes, or None (with the reason logged) when msgs/ is not built."""
    try:
        from hri_msgs.msg import EngagementLevel, IdsList
        from readtheroom_msgs.msg import CallStatus, Trigger
        from readtheroom_msgs.msg import Decision as DecisionMsg
    except ImportError as err:
        logger.warning(
            "typed topics off: %s (build them with `make msgs`); decisions go out as JSON only",
            err,
        )
        return None
    return TypedMessages(DecisionMsg, CallStatus, Trigger, EngagementLevel, IdsList)


def ros_time(t_s: float) -> Any:
    """Seconds -> builtin_interfaces/Time (rounded to the nanosecond)."""
    from builtin_interfaces.msg import Time

    ns = round(t_s * 1e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def person_id(track_id: int) -> str:
    """The ROS4HRI id of a track: ``p<k>``."""
    return f"p{track_id}"


_ACTIONS = {Action.PROBE: 0, Action.APPROACH: 1, Action.LEAVE: 2}  # Decision.msg constants
_INTENTS = {None: 0, Intent.INTERACT: 1, Intent.NO_INTENT: 2, Intent.INCONCLUSIVE: 3}
_ENGAGEMENT = {Action.APPROACH: "ENGAGING", Action.LEAVE: "DISENGAGED", Action.PROBE: "UNKNOWN"}


def _nan(x: float | None) -> float:
    return math.nan if x is None else float(x)


def decision_message(types: TypedMessages, decision: Decision, t0_s: float, frame_id: str) -> Any:
    """readtheroom_msgs/Decision; its stamp is the decision time on the camera's clock."""
    msg = types.Decision(
        track_id=decision.track_id,
        action=_ACTIONS[decision.action],
        intent=_INTENTS[decision.intent],
        uncertainty=_nan(decision.uncertainty),
        justification=decision.why,
        event_id=decision.event_id or "",
        latency_s=_nan(decision.latency_s),
    )
    msg.header.stamp = ros_time(t0_s + decision.t_s)
    msg.header.frame_id = frame_id
    return msg


def call_status_message(types: TypedMessages, decision: Decision, t0_s: float) -> Any | None:
    """readtheroom_msgs/CallStatus for a Stage II decision; None for a default Probe."""
    if decision.event_id is None:
        return None
    failed = decision.intent is None
    msg = types.CallStatus(
        event_id=decision.event_id,
        track_id=decision.track_id,
        status=types.CallStatus.FAILED if failed else types.CallStatus.ANSWERED,
        error=decision.why if failed else "",
        latency_s=_nan(decision.latency_s),
    )
    msg.header.stamp = ros_time(t0_s + decision.t_s)
    return msg


def trigger_message(types: TypedMessages, event: PreambleEvent, t0_s: float) -> Any:
    """readtheroom_msgs/Trigger; its stamp is the trigger time on the camera's clock."""
    msg = types.Trigger(
        event_id=event.event_id,
        track_id=event.track_id,
        kind=event.kind.value,
        window_start=ros_time(t0_s + event.t_start_s),
        window_end=ros_time(t0_s + event.t_end_s),
        score=float(event.score),
        distance_m=float(event.distance_m),
    )
    msg.header.stamp = ros_time(t0_s + event.t_trigger_s)
    return msg


def engagement_message(types: TypedMessages, action: Action, stamp_s: float) -> Any:
    """hri_msgs/EngagementLevel for a person whose latest decision is ``action``."""
    msg = types.EngagementLevel(level=getattr(types.EngagementLevel, _ENGAGEMENT[action]))
    msg.header.stamp = ros_time(stamp_s)
    return msg


def tracked_message(types: TypedMessages, track_ids: list[int], stamp_s: float) -> Any:
    """hri_msgs/IdsList of the persons in the latest frame."""
    msg = types.IdsList(ids=[person_id(k) for k in sorted(track_ids)])
    msg.header.stamp = ros_time(stamp_s)
    return msg


#: A person's engagement publisher is dropped once it has been out of the frame and
#: without a decision for this long (a robot runs for hours; track ids only grow).
FORGET_PERSON_S = 30.0


class TypedOutputs:
    """The typed publishers of one node: Decision, CallStatus and Trigger on the topics
    ``config`` names ('' for none), and the ROS4HRI engagement and tracked-persons topics
    (``hri_topics``). ``create(type, topic, depth)`` makes a publisher (the node's
    bookkeeping wrapper) and ``destroy`` drops one."""

    def __init__(self, types: TypedMessages, create: Any, destroy: Any, config: NodeConfig) -> None:
        self.types = types
        self._create, self._destroy = create, destroy
        self._frame_id = ""  # the decisions are about people, in no frame of their own

        def maybe(msg_type: Any, topic: str) -> Any:
            return create(msg_type, topic, 100) if topic else None

        self._decision = maybe(types.Decision, config.typed_decision_topic)
        self._status = maybe(types.CallStatus, config.call_status_topic)
        self._trigger = maybe(types.Trigger, config.trigger_topic)
        self._last_event: str | None = None
        self._hri = config.hri_topics
        self._tracked = create(types.IdsList, "/humans/persons/tracked", 10) if self._hri else None
        self._engagement: dict[int, tuple[Any, float]] = {}  # track -> (publisher, last t_s)
        self._action: dict[int, Action] = {}  # track -> its latest decision

    def publish_decision(self, decision: Decision, t0_s: float) -> None:
        types = self.types
        if self._decision is not None:
            self._decision.publish(decision_message(types, decision, t0_s, self._frame_id))
        status = call_status_message(types, decision, t0_s)
        if status is not None and self._status is not None:
            self._status.publish(status)
        if self._hri:
            self._action[decision.track_id] = decision.action
            pub = self._person(decision.track_id, decision.t_s)
            pub.publish(engagement_message(types, decision.action, t0_s + decision.t_s))

    def after_frame(self, engine: Any, t_s: float, t0_s: float) -> None:
        """What a processed frame brings: the engine's new Stage I events, the persons
        in view (``engine.events`` and ``engine.latest_people``, when it has them)."""
        self.publish_triggers(getattr(engine, "events", None), t0_s)
        people = getattr(engine, "latest_people", None)
        if people is not None:
            self.publish_tracked([p.track_id for p in people.people], t_s, t0_s)

    def publish_triggers(self, events: Any, t0_s: float) -> None:
        """The Stage I events not sent yet: ``events`` is the engine's (bounded, oldest
        first) record of them; the ones after the last sent go out."""
        if self._trigger is None or not events:
            return
        new: list[PreambleEvent] = []
        for event in reversed(events):
            if event.event_id == self._last_event:
                break
            new.append(event)
        for event in reversed(new):
            self._trigger.publish(trigger_message(self.types, event, t0_s))
        self._last_event = events[-1].event_id

    def publish_tracked(self, track_ids: list[int], t_s: float, t0_s: float) -> None:
        """The frame's persons on /humans/persons/tracked, and each one's engagement
        again (a ROS4HRI status topic: a late subscriber learns it within a frame)."""
        if self._tracked is None:
            return
        self._tracked.publish(tracked_message(self.types, track_ids, t0_s + t_s))
        for k in track_ids:
            action = self._action.get(k, Action.PROBE)
            self._person(k, t_s).publish(engagement_message(self.types, action, t0_s + t_s))
        for k, (pub, last_s) in list(self._engagement.items()):
            if t_s - last_s > FORGET_PERSON_S:
                self._destroy(pub)
                del self._engagement[k]
                self._action.pop(k, None)

    def _person(self, track_id: int, t_s: float) -> Any:
        if track_id not in self._engagement:
            topic = f"/humans/persons/{person_id(track_id)}/engagement_status"
            self._engagement[track_id] = (self._create(self.types.EngagementLevel, topic, 10), t_s)
        pub = self._engagement[track_id][0]
        self._engagement[track_id] = (pub, t_s)
        return pub


def typed_outputs(config: NodeConfig, create: Any, destroy: Any) -> TypedOutputs | None:
    """The typed publishers ``config`` asks for; None when it asks for none or the
    message packages are not built (the JSON topic stays)."""
    topics = (config.typed_decision_topic, config.call_status_topic, config.trigger_topic)
    if not (any(topics) or config.hri_topics):
        return None
    types = typed_messages()
    if types is None:
        return None
    return TypedOutputs(types, create, destroy, config)
