"""End to end: the streaming engine, offline and real-time runs, the ROS 2 node."""

from readtheroom.engine.config import EngineConfig
from readtheroom.engine.engine import CallRecord, Engine, Outcome
from readtheroom.engine.ring import FrameRing

# ``Outcome``: the name ``CallRecord`` had before (deprecated)
__all__ = ["CallRecord", "Engine", "EngineConfig", "FrameRing", "Outcome"]
