"""VLM backends, one per module, behind :class:`VLMBackend`; chosen by name from
:data:`VLM_BACKENDS` (heavy SDK imports happen only in the chosen backend)."""

from readtheroom.stage2.backends.base import (
    VLM_BACKENDS,
    VLMBackend,
    VLMReply,
    VLMRequest,
    create_backend,
    estimate_cost_usd,
)

__all__ = [
    "VLM_BACKENDS",
    "VLMBackend",
    "VLMReply",
    "VLMRequest",
    "create_backend",
    "estimate_cost_usd",
]
