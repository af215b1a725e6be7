"""``--config FILE``: a command's flags read from a TOML or YAML file, the command line on top.

The keys are the command's long flag names without the dashes (``detector``,
``vlm-model``; ``vlm_model`` works too), the values what the flag takes: a number or a
string, ``true`` / ``false`` for a switch, a list for a flag that takes several. The
file only changes the flags' defaults, so a flag given on the command line wins. A key
that is not a flag of the command is refused in one line naming the key and the file
(docs/config.md has a sample).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from readtheroom.errors import ConfigError

FLAG = "--config"
HELP = (
    "TOML or YAML file of the command's flags (keys: the long flag names, e.g. "
    "detector = 'model.skops'); flags on the command line override it"
)
#: Flags a file cannot set: they act at once instead of holding a value.
_ACTING = (argparse._HelpAction, argparse._VersionAction, argparse._SubParsersAction)


def split_config_flag(argv: Sequence[str]) -> tuple[list[str], Path | None]:
    """``argv`` without ``--config FILE`` (before or after the command), and the file."""
    rest: list[str] = []
    found: Path | None = None
    words = iter(argv)
    for word in words:
        if word == "--":  # what follows is positional: leave it alone
            rest.append(word)
            rest.extend(words)
            break
        if word == FLAG or word.startswith(FLAG + "="):
            value = word.partition("=")[2] if "=" in word else next(words, "")
            if not value or value.startswith("-"):
                raise ConfigError(f"{FLAG} needs a file: {FLAG} run.toml")
            if found is not None:
                raise ConfigError(f"{FLAG} given twice ({found}, {value}); give one file")
            found = Path(value)
            continue
        rest.append(word)
    return rest, found


def read_config_file(path: Path) -> dict[str, Any]:
    """The file's keys and values (a TOML table, or a YAML mapping)."""
    suffix = path.suffix.lower()
    if suffix not in (".toml", ".yaml", ".yml"):
        raise ConfigError(f"{path}: a config file must end in .toml, .yaml or .yml")
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(
            f"{path}: cannot read the config file ({err.strerror}); check the path"
        ) from None
    if suffix == ".toml":
        import tomllib

        try:
            data: Any = tomllib.loads(text)
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"{path}: not valid TOML: {err}") from None
    else:
        import yaml

        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as err:
            where = getattr(err, "problem_mark", None)
            line = f" at line {where.line + 1}" if where is not None else ""
            raise ConfigError(f"{path}: not valid YAML{line}; check its syntax") from None
        data = {} if data is None else data
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected key: value pairs at the top level")
    return data


def apply_config_file(parser: argparse.ArgumentParser, argv: Sequence[str], path: Path) -> None:
    """Make the file's values the defaults of the command ``argv`` names (so that the
    command line still overrides them); a flag the file gives is no longer required."""
    values = read_config_file(path)
    command, name = command_parser(parser, argv)
    if command is parser:
        raise ConfigError(f"{FLAG} {path}: name a command, e.g. readtheroom run ... {FLAG} {path}")
    flags = {
        option.removeprefix("--"): action
        for action in command._actions
        if action.help is not argparse.SUPPRESS and not isinstance(action, _ACTING)
        for option in action.option_strings
        if option.startswith("--")
    }
    defaults: dict[str, Any] = {}
    for key, value in values.items():
        action = flags.get(str(key).replace("_", "-"))
        if action is None:
            raise ConfigError(
                f"{path}: {key!r} is not a flag of `readtheroom {name}`; the keys are its "
                f"long flag names (readtheroom {name} --help)"
            )
        if isinstance(action, argparse._AppendAction) and _given(action, argv):
            continue  # a repeated flag adds to its default: the command line replaces the file
        defaults[action.dest] = _value(action, value, f"{path}: {key}")
        action.required = False
        for group in command._mutually_exclusive_groups:
            if action in group._group_actions:
                group.required = False
    command.set_defaults(**defaults)


def command_parser(
    parser: argparse.ArgumentParser, argv: Sequence[str]
) -> tuple[argparse.ArgumentParser, str]:
    """The (sub-)parser of the command ``argv`` runs (``eval stage1`` -> its own parser)
    and the command's words. Global options take no value, so the command is the first
    word that is not an option, its sub-command the next one."""
    current, words = parser, []
    rest = [a for a in argv if not a.startswith("-")]
    while rest:
        subs = next(
            (a for a in current._actions if isinstance(a, argparse._SubParsersAction)), None
        )
        if subs is None or rest[0] not in subs.choices:
            break
        words.append(rest[0])
        current = subs.choices[rest.pop(0)]
    return current, " ".join(words)


def _given(action: argparse.Action, argv: Sequence[str]) -> bool:
    return any(a.partition("=")[0] in action.option_strings for a in argv)


def _value(action: argparse.Action, value: Any, where: str) -> Any:
    """``value`` as the flag would have parsed it."""
    if action.nargs == 0:  # a switch (store_true, --x/--no-x) or a counter (-v)
        if isinstance(action, argparse._CountAction):
            if not isinstance(value, int) or isinstance(value, bool):
                raise ConfigError(f"{where} = {value!r}: expected a whole number")
            return value
        if not isinstance(value, bool):
            raise ConfigError(f"{where} = {value!r}: expected true or false")
        return not value if isinstance(action, argparse._StoreFalseAction) else value
    several = isinstance(action, argparse._AppendAction) or action.nargs in ("+", "*")
    if isinstance(value, list):
        if not several:
            raise ConfigError(f"{where} takes one value, not a list")
        return [_one(action, v, where) for v in value]
    return [_one(action, value, where)] if several else _one(action, value, where)


def _one(action: argparse.Action, value: Any, where: str) -> Any:
    if isinstance(value, (dict, list)):
        raise ConfigError(f"{where} = {value!r}: expected a single value")
    kind: Any = action.type
    try:
        if kind is None:
            out = value if isinstance(value, str) else str(value)
        elif kind in (int, float):
            if isinstance(value, bool):  # true is not 1 here
                raise ValueError
            out = kind(value)
            if not isinstance(value, str) and out != value:  # 2.5 is not a whole number
                raise ValueError
        else:
            out = kind(str(value))
    except (TypeError, ValueError, argparse.ArgumentTypeError):
        what = getattr(kind, "__name__", "value")
        raise ConfigError(f"{where} = {value!r}: expected {what}") from None
    if action.choices is not None and out not in action.choices:
        raise ConfigError(f"{where} = {value!r}: use one of {', '.join(map(str, action.choices))}")
    return out
