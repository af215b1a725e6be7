"""Flags built from the plug-in registries, and the deprecated spellings of renamed flags.

A command asks for ``--vlm`` (or ``--pose``) with :func:`add_plugin_choice` and for the
plug-ins' options with :func:`add_option_flags`: one flag per option, shared by every
plug-in that has an option of that name, its help naming the plug-ins, the default and
the unit. :func:`chosen_options` reads back the ones given for the chosen plug-in, so a
new backend's options reach the command line without editing it.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from readtheroom.errors import ConfigError
from readtheroom.options import OptionSpec, option_specs
from readtheroom.registry import Registry

_METAVAR = {int: "N", float: "X", str: "TEXT"}


def _fmt(value: Any, unit: str) -> str:
    return f"{value} {unit}" if unit else str(value)


def add_plugin_choice(
    parser: argparse.ArgumentParser | Any,
    flag: str,
    registry: Registry[Any],
    *,
    default: str | None,
    what: str,
    dest: str | None = None,
) -> None:
    """``--vlm NAME``: the help lists the registered names (the registry checks the
    choice, so an unknown name is the usual one-line error listing them)."""
    names = []
    for plugin in registry:
        extra = f" (pip install 'readtheroom[{plugin.extra}]')" if plugin.extra else ""
        names.append(plugin.name + extra)
    default_text = f" (default: {default})" if default else ""
    parser.add_argument(
        flag,
        dest=dest,
        default=default,
        metavar="NAME",
        help=f"{what}: {', '.join(names)}{default_text}",
    )


def add_option_flags(
    parser: argparse.ArgumentParser,
    registry: Registry[Any],
    *,
    key: str,
    rename: dict[str, str] | None = None,
    deprecated: dict[str, str] | None = None,
) -> None:
    """One flag per command-line option of the registry's plug-ins. ``rename`` maps an
    option name to its flag (``{"model": "--vlm-model"}``), ``deprecated`` a flag to its
    old spelling, kept working. An option whose flag the parser already has for
    something else gets the plug-in's name in front."""
    rename = rename or {}
    deprecated = deprecated or {}
    by_flag: dict[str, list[tuple[str, OptionSpec]]] = {}
    for plugin_name, spec in registry.flag_options():
        flag = rename.get(spec.name, "--" + spec.name.replace("_", "-"))
        if flag in parser._option_string_actions or _clashes(by_flag.get(flag), spec):
            flag = f"--{plugin_name}-{spec.name.replace('_', '-')}"
        by_flag.setdefault(flag, []).append((plugin_name, spec))
    dests: dict[tuple[str, str], str] = {}
    for flag, users in by_flag.items():
        dest = flag.removeprefix("--").replace("-", "_")
        first = users[0][1]
        kwargs: dict[str, Any] = {"dest": dest, "default": None, "help": _help(users)}
        if first.kind is bool:
            kwargs["action"] = argparse.BooleanOptionalAction
        else:
            kwargs["type"] = first.kind
            kwargs["metavar"] = (
                "PATH" if first.is_path else first.unit.upper() or _METAVAR[first.kind or str]
            )
            choices = [c for _, spec in users for c in spec.choices]
            if choices and all(spec.choices for _, spec in users):
                kwargs["choices"] = list(dict.fromkeys(choices))
                kwargs.pop("metavar")
        parser.add_argument(flag, **kwargs)
        if flag in deprecated:
            add_deprecated_alias(parser, deprecated[flag], flag, dest, type=kwargs.get("type"))
        for plugin_name, spec in users:
            dests[(plugin_name, spec.name)] = dest
    parser.set_defaults(**{key: dests})


def _clashes(users: list[tuple[str, OptionSpec]] | None, spec: OptionSpec) -> bool:
    """Two plug-ins can share a flag only if their option parses the same way."""
    return users is not None and users[0][1].kind is not spec.kind


def _help(users: list[tuple[str, OptionSpec]]) -> str:
    first = users[0][1]
    if len({spec.help for _, spec in users}) > 1:  # one flag, several meanings: say each
        each = []
        for name, spec in users:
            default = "" if spec.default is None else f", default {_fmt(spec.default, spec.unit)}"
            each.append(f"{name}: {spec.help}{default}")
        return "; ".join(each).replace("%", "%%")
    defaults = {repr(spec.default) for _, spec in users}
    where = ", ".join(name for name, _ in users)
    if len(defaults) == 1:
        default = "" if first.default is None else f"; default {_fmt(first.default, first.unit)}"
        tail = f"{where}{default}"
    else:
        tail = "; ".join(
            f"{name}: default {_fmt(spec.default, spec.unit)}" if spec.default is not None else name
            for name, spec in users
        )
    unit = f", {first.unit}" if first.unit and first.default is None else ""
    return f"{first.help}{unit} [{tail}]".replace("%", "%%")


def chosen_options(
    args: argparse.Namespace, registry: Registry[Any], name: str, key: str
) -> dict[str, Any]:
    """The options given on the command line for plug-in ``name`` (flags left unset are
    not passed, so the plug-in's defaults apply), checked now so that a bad value fails
    before any work starts. Flags of other plug-ins are ignored."""
    dests: dict[tuple[str, str], str] = getattr(args, key, {})
    out = {}
    for (plugin_name, option_name), dest in dests.items():
        value = getattr(args, dest, None)
        if plugin_name == name and value is not None:
            out[option_name] = value
    registry.options(name, **out)  # unknown name or bad value: one line naming it
    return out


def parse_key_values(
    items: Sequence[str], registry: Registry[Any], name: str, flag: str
) -> dict[str, Any]:
    """``KEY=VALUE`` options of plug-in ``name``, each value parsed as its option's type."""
    plugin = registry.plugin(name)
    kinds = {s.name: s.kind for s in option_specs(plugin.options)} if plugin.options else {}
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip().replace("-", "_")
        if not sep or not key:
            raise ConfigError(f"{flag} {item!r}: expected KEY=VALUE, e.g. detect_every=3")
        out[key] = _parse(text.strip(), kinds.get(key), f"{flag} {item!r}")
    return out


def _parse(text: str, kind: type | None, where: str) -> Any:
    if kind is None or kind is str:
        return text
    if kind is bool:
        if text.lower() not in ("true", "false"):
            raise ConfigError(f"{where}: expected true or false")
        return text.lower() == "true"
    try:
        return kind(text)
    except ValueError:
        raise ConfigError(f"{where}: expected {kind.__name__}") from None


class _DeprecatedAlias(argparse.Action):
    """The old spelling of a renamed flag: works, and says once on stderr what replaced it."""

    def __init__(self, option_strings: list[str], dest: str, new: str = "", **kwargs: Any) -> None:
        self.new = new
        super().__init__(option_strings, dest, **kwargs)

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        print(
            f"readtheroom: warning: {option_string} is deprecated, use {self.new} "
            "(the old spelling goes in the next release)",
            file=sys.stderr,
        )
        setattr(namespace, self.dest, values)


def add_deprecated_alias(
    parser: argparse.ArgumentParser | Any, old: str, new: str, dest: str, **kwargs: Any
) -> None:
    """``old`` as a hidden spelling of ``new`` (same ``dest``) for one more release."""
    parser.add_argument(
        old,
        dest=dest,
        action=_DeprecatedAlias,
        new=new,
        default=argparse.SUPPRESS,
        help=argparse.SUPPRESS,
        **kwargs,
    )


def add_renamed(
    parser: argparse.ArgumentParser | Any,
    new: str,
    old: str,
    *,
    required: bool = False,
    **kwargs: Any,
) -> None:
    """``new`` with ``old`` kept as a hidden, deprecated alias; ``required`` is met by
    either spelling (not both: they are one mutually exclusive group)."""
    dest = new.removeprefix("--").replace("-", "_")
    group = parser.add_mutually_exclusive_group(required=required)
    group.add_argument(new, dest=dest, **kwargs)
    alias = {k: v for k, v in kwargs.items() if k in ("type", "metavar")}
    add_deprecated_alias(group, old, new, dest, **alias)
