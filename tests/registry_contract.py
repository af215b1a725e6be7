"""The contract cases every plug-in registry's backends share (pose backends in
test_perception_backends.py, VLM backends in test_stage2_backends.py): one body, so the
two registries are held to the same rules."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import pytest

from readtheroom.errors import ConfigError
from readtheroom.options import OptionSpec, PluginOptions, option_specs
from readtheroom.registry import Registry


def bad_values(spec: OptionSpec) -> list[Any]:
    """Values each option must refuse, from what it declares it accepts."""
    bad: list[Any] = []
    if spec.choices:
        bad.append(f"not-{spec.choices[0]}")
    if spec.min is not None:
        bad.append(spec.min - 1)
    if spec.max is not None:
        bad.append(spec.max + 1)
    if spec.kind in (int, float):
        bad.append("three")
    return bad


def check_declares_its_name_and_options_once(registry: Registry[Any], name: str) -> None:
    plugin = registry.plugin(name)
    assert plugin.factory.name == name
    assert plugin.options is not None and issubclass(plugin.options, PluginOptions)
    defaults = plugin.options()
    assert dataclasses.is_dataclass(defaults)
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(defaults, dataclasses.fields(defaults)[0].name, None)
    assert all(spec.help for spec in option_specs(plugin.options)), "every option needs a help"


def check_options_are_refused_in_one_line(
    registry: Registry[Any], name: str, build: Callable[..., object]
) -> None:
    """``build(name, **options)`` refuses an unknown option and each declared option's
    bad values with a one-line ConfigError naming the backend and the option."""
    with pytest.raises(
        ConfigError, match=rf"{name}.*bad option.*'no_such_option'.*its options are"
    ):
        build(name, no_such_option=1)
    options = registry.plugin(name).options
    assert options is not None
    for spec in option_specs(options):
        for value in bad_values(spec):
            with pytest.raises(ConfigError, match=rf"'{name}': option {spec.name}=") as err:
                build(name, **{spec.name: value})
            assert "\n" not in str(err.value)
