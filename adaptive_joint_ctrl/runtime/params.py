"""Declaring a node's parameters from their specs, with descriptors (type, description,
range, choices) that ``ros2 param describe`` shows; rclpy's checks and ours at start-up.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.exceptions import ParameterException
from rclpy.node import Node

from adaptive_joint_ctrl.interface.parameters import RosParam, refusal


def _ros_type(default: Any) -> int:
    if isinstance(default, bool):
        return ParameterType.PARAMETER_BOOL
    if isinstance(default, int):
        return ParameterType.PARAMETER_INTEGER
    if isinstance(default, float):
        return ParameterType.PARAMETER_DOUBLE
    if isinstance(default, str):
        return ParameterType.PARAMETER_STRING
    if isinstance(default, list) and default and isinstance(default[0], str):
        return ParameterType.PARAMETER_STRING_ARRAY
    if isinstance(default, list):
        return ParameterType.PARAMETER_DOUBLE_ARRAY
    raise TypeError(f"unsupported parameter default {default!r}")


def descriptor(param: RosParam) -> ParameterDescriptor:
    """A descriptor with the type, description, range and choices of ``param``."""
    ros_type = _ros_type(param.default)
    desc = ParameterDescriptor(name=param.name, type=ros_type, description=param.description,
                               read_only=param.read_only)
    if param.min_value is not None and ros_type == ParameterType.PARAMETER_DOUBLE:
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(param.min_value), to_value=float(param.max_value), step=0.0)]
    if param.min_value is not None and ros_type == ParameterType.PARAMETER_INTEGER:
        desc.integer_range = [IntegerRange(from_value=int(param.min_value),
                                           to_value=int(param.max_value), step=1)]
    if param.choices:
        desc.additional_constraints = f"one of {list(param.choices)}"
    return desc


def declare(node: Node, params: Iterable[RosParam]) -> dict[str, Any]:
    """Declare every parameter (params-file overrides apply) and return their values.

    Raises
    ------
    ValueError
        When a value from the params file or command line is refused (start-up fails).
    """
    values = {}
    for param in params:
        try:
            value = node.declare_parameter(param.name, param.default, descriptor(param)).value
        except ParameterException as error:  # rclpy's own range and type checks
            raise ValueError(f"parameter {param.name}: {error}") from error
        reason = refusal(param, value)
        if reason:
            raise ValueError(f"parameter {param.name}: {reason}")
        values[param.name] = value
    return values
