"""Parameter specifications of the core's laws: names, defaults, ranges, one line each.

No rclpy here. Scenario files and ROS parameters name a law's parameters by the dotted
names of ``ParameterSpec``; the ROS layer turns each spec into a declared parameter.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter of a law type, as scenario files and ROS parameters name it.

    Nested scenario mappings flatten to dotted names (``f3: {kind: .., value: ..}`` is
    ``f3.kind`` and ``f3.value``), which is also how a ROS params file nests them.

    Attributes
    ----------
    name : str
        Dotted parameter name.
    default : float, bool or str
        Default value; its type is the parameter's type.
    description : str
        One line, with the unit.
    min_value, max_value : float or None
        Inclusive range of a number.
    choices : tuple of str
        Allowed values of a string.
    """

    name: str
    default: float | bool | str
    description: str
    min_value: float | None = None
    max_value: float | None = None
    choices: tuple[str, ...] = ()


def flatten_params(params: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mapping to dotted names: ``{"f3": {"kind": "abs_r"}}`` -> ``{"f3.kind": ..}``."""
    flat: dict[str, Any] = {}
    for key, value in params.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten_params(value, f"{name}."))
        else:
            flat[name] = value
    return flat


def check_known(params: Mapping[str, Any], specs: Sequence[ParameterSpec], what: str) -> None:
    known = {spec.name for spec in specs}
    unknown = sorted(set(params) - known)
    if unknown:
        raise ValueError(f"unknown {what} parameters {unknown}; known: {sorted(known)}")
