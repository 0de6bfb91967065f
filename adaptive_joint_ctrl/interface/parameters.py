"""Node parameters as specs: ``RosParam`` (name, default, description, range, choices,
read-only) and ``refusal``, the check every node runs at start-up and on every
``ros2 param set``.

No rclpy here: ``adaptive_joint_ctrl.runtime.params`` declares a spec on a node, with its
descriptor, and ``adaptive_joint_ctrl.interface.params_files`` writes params files from
the same specs. The law's parameters come from the core's ``ParameterSpec`` lists
(``law_types()`` and ``inertia_parameter_specs()``).
"""

from __future__ import annotations

import array
import math
from dataclasses import dataclass
from typing import Any

from adaptive_joint_ctrl.core.controllers import law_types
from adaptive_joint_ctrl.core.law import inertia_parameter_specs
from adaptive_joint_ctrl.core.params import ParameterSpec

PLANT_NODE = "plant_sim"
REFERENCE_NODE = "reference_generator"
# The longest horizon the reference generator builds and publishes in one message, in
# points (100 s at 1 ms): 100 000 points took 1.7 s, 106 MB of the node's memory and a
# 6.4 MB message per joint. Until the rolling horizon (issue 15), a duration /
# control_period beyond it is refused, not served.
MAX_REFERENCE_POINTS = 100_000


def reference_points_refusal(duration_s: float, period_s: float) -> str:
    """Why a horizon of ``duration_s`` at ``period_s`` is refused, or an empty string."""
    points = int(round(duration_s / period_s)) + 1
    if points > MAX_REFERENCE_POINTS:
        return (f"duration / control_period = {points} horizon points, more than the "
                f"{MAX_REFERENCE_POINTS} the reference generator serves")
    return ""


def controller_node_name(joint: str) -> str:
    """Node name of a joint's controller, as the params files and the bring-up use it."""
    return f"{joint}_controller"


@dataclass(frozen=True)
class RosParam:
    """One node parameter: name, default (its type is the parameter's type), description,
    inclusive number range, string choices, and whether it can change at run time."""

    name: str
    default: Any
    description: str
    min_value: float | None = None
    max_value: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = False

    @classmethod
    def from_spec(cls, spec: ParameterSpec, read_only: bool = False) -> RosParam:
        return cls(spec.name, spec.default, spec.description, spec.min_value,
                   spec.max_value, spec.choices, read_only)


def refusal(param: RosParam, value: Any) -> str:
    """Why ``value`` is not acceptable for ``param``, or an empty string."""
    default = param.default
    if isinstance(default, bool):
        return "" if isinstance(value, bool) else f"must be true or false, got {value!r}"
    if isinstance(default, (int, float)):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"must be a number, got {value!r}"
        if isinstance(default, int) and not isinstance(value, int):
            return f"must be an integer, got {value!r}"
        if not math.isfinite(value):
            return f"must be finite, got {value!r}"
        if param.min_value is not None and value < param.min_value:
            return f"must be >= {param.min_value}, got {value!r}"
        if param.max_value is not None and value > param.max_value:
            return f"must be <= {param.max_value}, got {value!r}"
        return ""
    if isinstance(default, str):
        if not isinstance(value, str):
            return f"must be a string, got {value!r}"
        if param.choices and value not in param.choices:
            return f"must be one of {list(param.choices)}, got {value!r}"
        return ""
    if isinstance(default, list):
        # rclpy hands a set_parameters callback a double array as an array.array.
        items = list(value) if isinstance(value, (list, tuple, array.array)) else None
        if items is None:
            return f"must be a list, got {value!r}"
        if default and isinstance(default[0], float) and not all(
                isinstance(v, float) and math.isfinite(v) for v in items):
            return f"must be a list of finite numbers, got {items!r}"
    return ""


def law_params(controller_type: str) -> tuple[RosParam, ...]:
    """The law's parameters plus the chapter 5 inertia estimate's, as ``RosParam``."""
    types = law_types()
    if controller_type not in types:
        raise ValueError(f"unknown controller_type {controller_type!r}; known: "
                         f"{sorted(types)}")
    specs = types[controller_type].parameters + inertia_parameter_specs()
    return tuple(RosParam.from_spec(spec) for spec in specs)


# --- params files from scenarios -------------------------------------------------------

