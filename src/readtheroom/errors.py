"""The one exception tree of readtheroom.

Every error the library raises on purpose derives from :class:`ReadTheRoomError`.
Messages are one line, name the file, topic or field at fault, and say what to do.
Third-party errors are converted once, at the boundary where they happen, with
``raise ... from err``. The CLI turns any ``ReadTheRoomError`` into that one line on
stderr and exit code 2.
"""

from __future__ import annotations


class ReadTheRoomError(Exception):
    """Root of every error raised by readtheroom."""


class ConfigError(ReadTheRoomError, ValueError):
    """A bad option, an unknown backend name, a missing optional extra."""


class MissingExtraError(ConfigError, ImportError):
    """An optional dependency is not installed; the message names the pip extra."""

    def __init__(self, feature: str, extra: str, package: str | None = None) -> None:
        pkg = f" ({package})" if package else ""
        super().__init__(
            f"{feature} needs an optional dependency{pkg}: "
            f"install it with `pip install 'readtheroom[{extra}]'`"
        )
        self.extra = extra


class FormatError(ReadTheRoomError, ValueError):
    """A data file (keypoints Parquet, annotations CSV, manifest) does not match its schema."""


class RecordingError(ReadTheRoomError):
    """A recording (bag or video) cannot be opened or decoded."""


class PerceptionError(ReadTheRoomError):
    """Pose estimation, tracking or distance failed."""


class StageOneError(ReadTheRoomError):
    """Feature extraction, the gaze-shift detector or the gate failed."""


class NotFittedError(StageOneError, AttributeError):
    """A learned component was used before ``fit``."""


class StageTwoError(ReadTheRoomError):
    """Clip cutting, prompting, a VLM backend or reply parsing failed."""


class BackendError(StageTwoError):
    """A VLM backend failed after its retries (HTTP error, timeout)."""


class ParseError(StageTwoError, ValueError):
    """A VLM reply could not be parsed."""


class DecisionError(ReadTheRoomError):
    """Calibration, belief filtering or policy computation failed."""


class EvaluationError(ReadTheRoomError):
    """Evaluation, reporting or review failed."""


class ExportError(ReadTheRoomError):
    """Exporting a run (MCAP, Rerun) or exchanging annotations (ELAN) failed."""
