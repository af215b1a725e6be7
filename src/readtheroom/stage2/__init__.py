"""Stage II: cut a clip around a Stage I event, ask a VLM (or the keypoint heuristic)
about the focal person K times, synthesise (self-consistency or self-critique), and pick
Approach / Leave / Probe with a justification.

    clip = cut_clip(frames, event, focal_track, "clips/e1.mp4", fps=15.0)
    reasoner = Reasoner(create_backend("heuristic"), strategy="consistency")
    result = await reasoner.reason(clip, ClipContext.for_event(event, keypoints, 15.0))
"""

from readtheroom.stage2.backends.base import VLM_BACKENDS, VLMBackend, create_backend
from readtheroom.stage2.backends.cached import CachedBackend
from readtheroom.stage2.cache import ResponseCache
from readtheroom.stage2.clips import cut_clip
from readtheroom.stage2.context import ClipContext, clip_window
from readtheroom.stage2.prompts import PromptSet, load_prompt_set
from readtheroom.stage2.reasoner import (
    Reasoner,
    build_reasoner,
    check_backend,
    result_from_dict,
    result_to_dict,
)
from readtheroom.stage2.strategies import STRATEGIES, vote

__all__ = [
    "STRATEGIES",
    "VLM_BACKENDS",
    "CachedBackend",
    "ClipContext",
    "PromptSet",
    "Reasoner",
    "ResponseCache",
    "VLMBackend",
    "build_reasoner",
    "check_backend",
    "clip_window",
    "create_backend",
    "cut_clip",
    "load_prompt_set",
    "result_from_dict",
    "result_to_dict",
    "vote",
]
