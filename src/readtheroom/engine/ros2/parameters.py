"""Declaring :class:`~readtheroom.engine.ros2.settings.ParamSpec`s on an rclpy node.

Each spec becomes a parameter with a ``ParameterDescriptor``: its description (with the
unit and, for strings, the choices), ``IntegerRange`` / ``FloatingPointRange`` for
numbers, ``read_only`` unless it may change at run time. The values come back as plain
Python: a params file and ``-p name:=value`` apply at declaration (rcl's overrides), so
what :func:`declare` returns is what the node runs with.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import Any

from readtheroom.engine.ros2.env import import_rclpy
from readtheroom.engine.ros2.settings import (
    NODE_PARAMS,
    NodeConfig,
    ParamSpec,
    check_choices,
    node_config_from,
    node_values,
    with_defaults,
)
from readtheroom.errors import ConfigError, ReadTheRoomError

import_rclpy()

from rcl_interfaces.msg import (  # noqa: E402
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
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


class NodeParameters:
    """The node's parameters (``base`` gives their defaults) and its engine factory's
    (``factory.parameters``, if any) on one rclpy node: declared with the overrides
    applied, checked, handed to ``factory.configure``; a run-time change of a
    reconfigurable one goes to ``factory.retune(engine(), changes)``, which may refuse it.
    ``values`` is what the node runs with, kept up to date."""

    def __init__(
        self, node: Any, factory: Any, base: NodeConfig, engine: Callable[[], Any]
    ) -> None:
        specs = (
            *with_defaults(NODE_PARAMS, node_values(base)),
            *getattr(factory, "parameters", ()),
        )
        self.values = declare(node, specs)
        check_choices(specs, self.values)
        self.config = node_config_from(self.values, base)
        configure = getattr(factory, "configure", None)
        if configure is not None:
            configure(self.values)
        self._retune = getattr(factory, "retune", None)
        self._engine = engine
        self._retunable = {s.name for s in specs if s.reconfigurable}
        self._node = node
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, params: list[Any]) -> SetParametersResult:
        # rclpy has checked types, ranges and read-only already; what is left is whether
        # the new values make a valid config together (near_m < far_m, ...).
        changes = {p.name: p.value for p in params if p.name in self._retunable}
        if changes and self._retune is not None:
            try:
                self._retune(self._engine(), changes)
            except ReadTheRoomError as err:
                return SetParametersResult(successful=False, reason=str(err))
        self.values.update({p.name: p.value for p in params})
        return SetParametersResult(successful=True)

    def detach(self) -> None:
        self._node.remove_on_set_parameters_callback(self._on_set)
