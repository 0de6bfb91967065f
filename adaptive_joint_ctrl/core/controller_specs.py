"""The comparison's controllers by name, and a scenario with one of them. No rclpy here.

A controller of the comparison is a ``ControllerSpec``, read from the arm's file in
``config/comparison`` (``controllers.yaml`` for the thesis's two-link arm,
``controllers_<model>.yaml`` for another): a law type and its gains for that arm, or the
scenario's own thesis gains (``from_scenario``). ``adaptive-joint-compare`` runs them all;
``adaptive-joint-sim`` and ``adaptive-joint-run`` take one by name (``--controller``) in place
of a scenario's own (``with_controller``). An arm given by a URDF path has no file: its
controllers' gains come by the same rules at load time (``rule_controller_spec``).
"""

from __future__ import annotations

import copy
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from adaptive_joint_ctrl.core import gain_scaling
from adaptive_joint_ctrl.core.scenario import PACKAGE_NAME, Scenario
from plant_sim.models import DEFAULT_MODEL, is_urdf_path


@dataclass(frozen=True)
class ControllerSpec:
    """One controller of the comparison.

    Attributes
    ----------
    name : str
        Label in tables and figures.
    type : str
        A law type of ``law_types()`` or a centralized type of ``arm_controller_builders()``.
    from_scenario : bool
        Use the scenario's own per-joint parameters (the thesis gains) under ``type``.
    joints : mapping
        Per-joint parameters of ``type`` otherwise.
    every_joint : mapping
        Parameters added to every joint's (e.g. the improved variant's switches).
    """

    name: str
    type: str
    from_scenario: bool = False
    joints: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    every_joint: Mapping[str, Any] = field(default_factory=dict)


def controllers_path(model: str = DEFAULT_MODEL) -> Path:
    """The comparison's controllers for the arm ``model`` in the source tree or the
    installed share: ``config/comparison/controllers.yaml`` for the thesis's two-link arm,
    ``controllers_<model>.yaml`` for another (its gains are per joint of that arm)."""
    filename = "controllers.yaml" if model == DEFAULT_MODEL else f"controllers_{model}.yaml"
    candidates = [Path(__file__).resolve().parents[2] / "config" / "comparison",
                  Path(sys.prefix) / "share" / PACKAGE_NAME / "config" / "comparison"]
    for directory in candidates:
        path = directory / filename
        if path.is_file():
            return path
    raise FileNotFoundError(f"no {filename} in {[str(c) for c in candidates]}")


def load_controller_specs(path: Path | None = None, model: str = DEFAULT_MODEL
                          ) -> tuple[ControllerSpec, ...]:
    """The controllers of the comparison, in file order: ``path``, or the file of the arm
    ``model``."""
    with open(path or controllers_path(model), encoding="utf-8") as stream:
        raw = yaml.safe_load(stream)
    specs = []
    for entry in raw["controllers"]:
        unknown = set(entry) - {"name", "type", "from_scenario", "joints", "every_joint"}
        if unknown:
            raise ValueError(f"controller {entry.get('name')!r}: unknown keys {sorted(unknown)}")
        specs.append(ControllerSpec(str(entry["name"]), str(entry["type"]),
                                    bool(entry.get("from_scenario", False)),
                                    copy.deepcopy(entry.get("joints") or {}),
                                    dict(entry.get("every_joint") or {})))
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise ValueError(f"controller names must be unique, got {names}")
    return tuple(specs)


def controller_section(spec: ControllerSpec, scenario: Scenario,
                       law_effort_limits: Mapping[str, float] | None = None) -> dict:
    """The scenario file's ``controller`` mapping that selects ``spec`` for ``scenario``.

    ``law_effort_limits`` adds each joint's ``effort_limit`` (N m) to its parameters.
    """
    if spec.from_scenario:
        if scenario.controller_type != "thesis_adaptive":
            raise ValueError(f"{spec.name}: from_scenario needs a thesis_adaptive scenario, "
                             f"{scenario.name} has {scenario.controller_type}")
        joints = copy.deepcopy(dict(scenario.raw["controller"].get("joints") or {}))
    else:
        joints = copy.deepcopy(dict(spec.joints))
    for name in scenario.joint_names:
        joints.setdefault(name, {}).update(copy.deepcopy(dict(spec.every_joint)))
    for name, limit in (law_effort_limits or {}).items():
        joints.setdefault(name, {})["effort_limit"] = float(limit)
    return {"type": spec.type, "joints": joints}


def rule_controller_spec(scenario: Scenario, name: str) -> ControllerSpec:
    """The comparison's controller ``name`` on an arm without a controllers file (a URDF
    path): its gains by the rules of ``core/gain_scaling.py`` from the arm's inertia at the
    scenario's start pose and payload, as the generators compute the known arms' files;
    the thesis law's by the same rule, and the observer laws' over this scenario's poses
    and payloads.

    Raises
    ------
    ValueError
        ``name`` is no law of the comparison, in one line naming the known ones.
    """
    if name not in gain_scaling.COMPARISON_LAWS:
        raise ValueError(f"--controller {name!r}: not a controller of the comparison (for "
                         f"{scenario.model_kind}, by the inertia rule of gain_scaling); "
                         f"known: {', '.join(gain_scaling.COMPARISON_LAWS)}")
    entry = gain_scaling.comparison_controller(name, scenario, own_thesis=False,
                                               observer_scenarios=[scenario])
    return ControllerSpec(entry["name"], entry["type"], joints=entry["joints"])


def with_controller(scenario: Scenario, name: str) -> tuple[Scenario, bool]:
    """``scenario`` with the comparison's controller ``name`` for its arm in place of its
    own, and whether that changed its law (type or gains).

    Raises
    ------
    ValueError
        ``name`` is not a controller of the arm's comparison, or cannot run ``scenario``
        (``from_scenario`` on a scenario without thesis gains), in one line.
    """
    if is_urdf_path(scenario.model_kind):
        spec = rule_controller_spec(scenario, name)
    else:
        specs = {spec.name: spec for spec in load_controller_specs(model=scenario.model_kind)}
        if name not in specs:
            raise ValueError(f"--controller {name!r}: not a controller of the comparison of "
                             f"{scenario.model_kind} "
                             f"({controllers_path(scenario.model_kind).name}); known: "
                             f"{', '.join(specs)}")
        spec = specs[name]
    section = controller_section(spec, scenario)
    own = scenario.raw.get("controller") or {}
    own_joints = own.get("joints") or {}
    unchanged = (section["type"] == scenario.controller_type and section["joints"] == {
        joint: dict(own_joints.get(joint) or {}) for joint in scenario.joint_names})
    return scenario.with_overrides({"controller": section}), not unchanged
