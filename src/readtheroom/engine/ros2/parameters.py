"""Declaring :class:`~readtheroom.engine.ros2.settings.ParamSpec`s on an rclpy node.

Each spec becomes a parameter with a ``ParameterDescriptor``: its description (with the
unit and, for strings, the choices), ``IntegerRange`` / ``FloatingPointRange`` for
numbers, ``read_only`` unless it may change at run time. The values come back as plain
Python: a params file and ``-p name:=value`` apply at declaration (rcl's overrides), so
what :func:`declare` returns is what the node runs with.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

from readtheroom.engine.ros2.env import import_rclpy
from readtheroom.engine.ros2.settings import ParamSpec
from readtheroom.errors import ConfigError

import_rclpy()

from rcl_interfaces.msg import (  # noqa: E402
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)
from rclpy.exceptions import (  # noqa: E402
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterUninitializedException,
)
from rclpy.parameter import Parameter  # noqa: E402

_TYPES = {
    bool: (ParameterType.PARAMETER_BOOL, Parameter.Type.BOOL),
    int: (ParameterType.PARAMETER_INTEGER, Parameter.Type.INTEGER),
    float: (ParameterType.PARAMETER_DOUBLE, Parameter.Type.DOUBLE),
    str: (ParameterType.PARAMETER_STRING, Parameter.Type.STRING),
}
_INT64_MAX = 2**63 - 1


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ROS descriptor of one spec."""
    text = spec.description + (
        f" [{spec.unit}]" if spec.unit and spec.unit not in spec.description else ""
    )
    d = ParameterDescriptor(
        name=spec.name,
        type=_TYPES[spec.kind][0],
        description=text,
        read_only=not spec.reconfigurable,
    )
    if spec.choices:
        d.additional_constraints = "one of: " + ", ".join(spec.choices)
    if spec.kind is int and (spec.min is not None or spec.max is not None):
        lo = -_INT64_MAX - 1 if spec.min is None else math.ceil(spec.min)
        hi = _INT64_MAX if spec.max is None else math.floor(spec.max)
        d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    elif spec.kind is float and (spec.min is not None or spec.max is not None):
        lo_f = -math.inf if spec.min is None else float(spec.min)
        hi_f = math.inf if spec.max is None else float(spec.max)
        d.floating_point_range = [FloatingPointRange(from_value=lo_f, to_value=hi_f, step=0.0)]
    return d


def declare(node: Any, specs: Iterable[ParamSpec]) -> dict[str, Any]:
    """Declare ``specs`` on ``node``; their values (overrides applied) by name. An option
    whose default is "not set" is declared by type and reads as None until given."""
    values: dict[str, Any] = {}
    for spec in specs:
        default: Any = _TYPES[spec.kind][1] if spec.default is None else spec.default
        if spec.kind is float and isinstance(default, int) and not isinstance(default, bool):
            default = float(default)
        try:
            if not node.has_parameter(spec.name):  # declared already: a reconfigured node
                node.declare_parameter(spec.name, default, descriptor(spec))
        except (InvalidParameterTypeException, InvalidParameterValueException) as err:
            raise ConfigError(f"parameter {spec.name}: {err}; it takes {_kind(spec)}") from err
        try:
            values[spec.name] = node.get_parameter(spec.name).value
        except ParameterUninitializedException:
            values[spec.name] = None
    return values


def _kind(spec: ParamSpec) -> str:
    accepts = spec.accepts()
    return spec.kind.__name__ + (f" ({accepts})" if accepts else "")
