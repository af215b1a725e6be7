"""End to end: the streaming engine, offline and real-time runs, the ROS 2 node."""

from readtheroom.engine.config import EngineConfig
from readtheroom.engine.engine import Engine, Outcome
from readtheroom.engine.ring import FrameRing

__all__ = ["Engine", "EngineConfig", "FrameRing", "Outcome"]
