"""Prompt sets: the Stage II prompts as template files, selected by name or folder.

A set is a folder of ``string.Template`` files (see ``paper/README.md``). ``paper`` is
the paper's appendix; a user's folder may hold only the files it changes, the rest come
from ``paper``.
"""

from __future__ import annotations

import string
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from readtheroom.errors import ConfigError
from readtheroom.records import TriggerKind

PROMPT_FILES: tuple[str, ...] = (
    "gaze_analysis",
    "proxemic_analysis",
    "contradictions",
    "critique",
    "consistency",
    "action",
)
BUILTIN_SETS: tuple[str, ...] = ("paper", "explicit")
BOX_COLOR = {TriggerKind.GAZE: "blue", TriggerKind.PROXEMIC: "orange"}


def format_analyses(analyses: Sequence[str]) -> str:
    """The paper's ``[Analysis i/K]:<analysis>`` block, one analysis per line."""
    k = len(analyses)
    return "\n".join(f"[Analysis {i + 1}/{k}]:{a.strip()}" for i, a in enumerate(analyses))


@dataclass(frozen=True, slots=True)
class PromptSet:
    """The six templates of one set, and how to fill them."""

    name: str
    templates: dict[str, str]

    def _fill(self, which: str, **fields: object) -> str:
        text = string.Template(self.templates[which]).safe_substitute(
            {k: str(v) for k, v in fields.items()}
        )
        return text.strip() + "\n"

    def analysis(self, kind: TriggerKind) -> str:
        which = "gaze_analysis" if kind is TriggerKind.GAZE else "proxemic_analysis"
        return self._fill(which, box_color=BOX_COLOR[kind])

    def contradictions(self, kind: TriggerKind, analyses: Sequence[str]) -> str:
        return self._fill(
            "contradictions",
            k=len(analyses),
            box_color=BOX_COLOR[kind],
            analyses=format_analyses(analyses),
        )

    def critique(
        self,
        kind: TriggerKind,
        analyses: Sequence[str],
        contradictions: str,
        *,
        duration_s: float,
        fps: float,
    ) -> str:
        return self._fill(
            "critique",
            k=len(analyses),
            box_color=BOX_COLOR[kind],
            analyses=format_analyses(analyses),
            contradictions=contradictions.strip(),
            video_duration_s=f"{duration_s:.1f}",
            fps=f"{fps:g}",
        )

    def consistency(self, analyses: Sequence[str]) -> str:
        return self._fill("consistency", k=len(analyses), analyses=format_analyses(analyses))

    def action(self, log_text: str) -> str:
        return self._fill("action", log_text=log_text.strip())


def _read_folder(folder: Path) -> dict[str, str]:
    return {
        name: (folder / f"{name}.txt").read_text(encoding="utf-8")
        for name in PROMPT_FILES
        if (folder / f"{name}.txt").is_file()
    }


def _builtin(name: str) -> dict[str, str]:
    root = resources.files(__name__).joinpath(name)
    out: dict[str, str] = {}
    for file in PROMPT_FILES:
        entry = root.joinpath(f"{file}.txt")
        if entry.is_file():
            out[file] = entry.read_text(encoding="utf-8")
    return out


def load_prompt_set(name_or_folder: str | Path = "paper") -> PromptSet:
    """A built-in set by name (``paper``, ``explicit``) or a folder of ``<prompt>.txt``."""
    base = _builtin("paper")
    key = str(name_or_folder)
    if key in BUILTIN_SETS:
        return PromptSet(name=key, templates={**base, **_builtin(key)})
    folder = Path(name_or_folder)
    if not folder.is_dir():
        raise ConfigError(
            f"prompt set {key!r} is neither a built-in set ({', '.join(BUILTIN_SETS)}) "
            "nor a folder; pass a name or a folder of <prompt>.txt files"
        )
    own = _read_folder(folder)
    if not own:
        raise ConfigError(
            f"{folder}: no prompt files; add one or more of "
            + ", ".join(f"{n}.txt" for n in PROMPT_FILES)
        )
    return PromptSet(name=str(folder), templates={**base, **own})
