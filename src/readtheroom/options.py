"""A plug-in's options: a frozen dataclass that validates itself, declared with the
plug-in and registered with it (``Registry.register(name, options=...)``).

Each field is made with :func:`option`, which records what the CLI needs to offer it as
a flag (help, unit, choices, range) and what ``__post_init__`` checks::

    @dataclass(frozen=True)
    class EchoOptions(PluginOptions):
        model: str = option("echo-1", "model name")
        timeout_s: float = option(30.0, "per-request timeout", unit="s", min=0.0)
        mode: str = option("fast", "how to answer", choices=("fast", "slow"))

A bad value is one line that names the option and what it accepts; the registry adds
the plug-in's name in front.
"""

from __future__ import annotations

import dataclasses
import os
import types
import typing
from dataclasses import dataclass
from typing import Any

from readtheroom.errors import ConfigError


class OptionError(ConfigError):
    """An option value outside what the option accepts (its name is in the message)."""


def option(
    default: Any,
    help: str,
    *,
    unit: str = "",
    choices: tuple[Any, ...] = (),
    min: float | None = None,
    max: float | None = None,
    cli: bool = True,
) -> Any:
    """A field of a :class:`PluginOptions` dataclass. ``cli=False`` keeps it out of the
    command line (objects such as an open cache, or constants tuned once)."""
    meta = {"help": help, "unit": unit, "choices": choices, "min": min, "max": max, "cli": cli}
    return dataclasses.field(default=default, metadata=meta)


@dataclass(frozen=True)
class OptionSpec:
    """One option as the CLI sees it: ``kind`` is the scalar type a flag parses to
    (``str``, ``int``, ``float``, ``bool``), or ``None`` for an option no flag can give."""

    name: str
    kind: type | None
    default: Any
    help: str
    unit: str
    choices: tuple[Any, ...]
    min: float | None
    max: float | None
    cli: bool
    is_path: bool = False

    def accepts(self) -> str:
        """``int >= 1``, ``float in [0, 1]``, ``str, one of a, b``: what a value must be."""
        kind = self.kind.__name__ if self.kind else "object"
        if self.choices:
            return f"{kind}, one of {', '.join(map(str, self.choices))}"
        if self.min is not None and self.max is not None:
            return f"{kind} in [{self.min:g}, {self.max:g}]"
        if self.min is not None:
            return f"{kind} >= {self.min:g}"
        if self.max is not None:
            return f"{kind} <= {self.max:g}"
        return kind

    def describe(self) -> str:
        """``detect_every (int >= 1, default 5)``: for help texts."""
        unit = f" {self.unit}" if self.unit else ""
        default = "" if self.default is None else f", default {self.default}{unit}"
        return f"{self.name} ({self.accepts()}{default})"


_SCALARS = (bool, int, float, str)


def _scalar_kind(hint: Any) -> type | None:
    """The one scalar type of a hint (``int | None`` -> int; a path -> str), else None."""
    if hint in _SCALARS:
        return typing.cast(type, hint)
    if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if str in args and all(a is str or typing.get_origin(a) is os.PathLike for a in args):
            return str
        if len(args) == 1:
            return _scalar_kind(args[0])
    return None


_SPECS: dict[type, tuple[OptionSpec, ...]] = {}


def option_specs(cls: type[PluginOptions]) -> tuple[OptionSpec, ...]:
    """The options of ``cls`` in declaration order."""
    if cls in _SPECS:
        return _SPECS[cls]
    hints = typing.get_type_hints(cls)
    specs = []
    for f in dataclasses.fields(cls):
        meta = f.metadata
        specs.append(
            OptionSpec(
                name=f.name,
                kind=_scalar_kind(hints[f.name]),
                default=f.default if f.default is not dataclasses.MISSING else None,
                help=meta.get("help", ""),
                unit=meta.get("unit", ""),
                choices=tuple(meta.get("choices", ())),
                min=meta.get("min"),
                max=meta.get("max"),
                cli=bool(meta.get("cli", True)),
                is_path="PathLike" in str(hints[f.name]),
            )
        )
    _SPECS[cls] = tuple(specs)
    return _SPECS[cls]


def _check(spec: OptionSpec, value: Any) -> None:
    if value is None:
        return  # None means "not set": the plug-in falls back (environment, its own rule)
    kind = spec.kind
    ok = kind is None or isinstance(value, kind) or (kind is float and type(value) is int)
    if kind is str and isinstance(value, os.PathLike):
        ok = True
    if kind in (int, float) and isinstance(value, bool):
        ok = False
    if not ok:
        raise OptionError(f"{spec.name}={value!r}: expected {spec.accepts()}")
    if spec.choices and value not in spec.choices:
        choices = ", ".join(map(str, spec.choices))
        raise OptionError(f"{spec.name}={value!r}: choose one of {choices}")
    if spec.min is not None and value < spec.min:
        raise OptionError(f"{spec.name}={value!r}: must be >= {spec.min:g}")
    if spec.max is not None and value > spec.max:
        raise OptionError(f"{spec.name}={value!r}: must be <= {spec.max:g}")


@dataclass(frozen=True)
class PluginOptions:
    """Base of every plug-in's options: checks each field against its :func:`option`."""

    def __post_init__(self) -> None:
        for spec in option_specs(type(self)):
            _check(spec, getattr(self, spec.name))

    def as_kwargs(self) -> dict[str, Any]:
        """The fields as keyword arguments (shallow: values are not copied)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
