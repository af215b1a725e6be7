"""The plug-in registry and options: one name per plug-in, options checked as they are
built, a broken third-party plug-in skipped with a warning rather than stopping the CLI."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import pytest

from readtheroom.errors import ConfigError
from readtheroom.options import PluginOptions, option, option_specs
from readtheroom.registry import Registry


@dataclass(frozen=True)
class EchoOptions(PluginOptions):
    word: str = option("hi", "what to say", choices=("hi", "bye"))
    times: int = option(1, "how often", min=1, max=3)
    path: str | None = option(None, "where to write")


def test_a_plugin_is_built_from_its_validated_options() -> None:
    reg: Registry[Any] = Registry("echo")

    @reg.register("echo", options=EchoOptions)
    class Echo:
        name = "echo"

        def __init__(self, options: EchoOptions | None = None) -> None:
            self.options = options or EchoOptions()

    built = reg.create("echo", word="bye", times=3)
    assert built.options == EchoOptions("bye", 3) and reg.names() == ["echo"]
    for bad, message in (
        ({"word": "ciao"}, "option word='ciao': choose one of hi, bye"),
        ({"times": 4}, "option times=4: must be <= 3"),
        ({"times": "2"}, "option times='2': expected int in [1, 3]"),
        ({"times": True}, "option times=True: expected int in [1, 3]"),
        ({"loud": 1}, "bad option: unexpected 'loud'; its options are: word, times, path"),
    ):
        with pytest.raises(ConfigError) as err:
            reg.create("echo", **bad)
        assert str(err.value) == f"echo 'echo': {message}"
    with pytest.raises(ConfigError, match=r"unknown echo 'echa'; choose one of: echo"):
        reg.create("echa")
    assert [s.describe() for s in option_specs(EchoOptions)][:2] == [
        "word (str, one of hi, bye, default hi)",
        "times (int in [1, 3], default 1)",
    ]


def test_two_plugins_cannot_share_a_name() -> None:
    def first() -> int:
        return 1

    def second() -> int:
        return 2

    reg: Registry[Any] = Registry("echo")
    reg.register("same")(first)
    reg.register("same")(first)  # the same plug-in again (a module imported twice): fine
    with pytest.raises(ConfigError, match=r"'same' is registered twice.*second.*rename one"):
        reg.register("same")(second)


def test_a_broken_entry_point_is_skipped_with_a_warning(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    reg: Registry[Any] = Registry("echo", entry_points="readtheroom.test_echo")

    def load_good() -> None:
        reg.register("good")(lambda: "good")

    def load_bad() -> None:
        raise ImportError("No module named 'missing_sdk'")

    points = [
        SimpleNamespace(name="good", value="good_mod", load=load_good),
        SimpleNamespace(name="bad", value="bad_mod", load=load_bad),
        SimpleNamespace(name="silent", value="silent_mod", load=lambda: None),
    ]
    monkeypatch.setattr("importlib.metadata.entry_points", lambda group: points)
    caplog.set_level(logging.WARNING)
    assert reg.names() == ["good"]
    assert "plug-in 'bad' (bad_mod) failed to load: No module named 'missing_sdk'" in caplog.text
    assert "entry point 'silent' (silent_mod) registered no echo named 'silent'" in caplog.text


@dataclass(frozen=True)
class _HiddenOptions(PluginOptions):
    verbose: bool = option(False, "say more")
    secret: str = option("", "not on the command line", cli=False)
    layers: tuple[int, ...] = option((), "no flag parses a tuple")


def test_flag_options_are_the_scalar_command_line_ones_of_every_plugin() -> None:
    reg: Registry[Any] = Registry("echo")
    reg.register("echo", options=EchoOptions)(SimpleNamespace)
    reg.register("hidden", options=_HiddenOptions)(SimpleNamespace)
    reg.register("bare")(SimpleNamespace)
    listed = [(name, spec.name) for name, spec in reg.flag_options()]
    assert listed == [("echo", "word"), ("echo", "times"), ("echo", "path"), ("hidden", "verbose")]
