"""The plant node's parameters to a ``PlantStepper``, without ROS: the checks a params file
needs that a parameter's own range cannot state, and the stepper they configure.

The arm is ``plant_sim.models.build_arm_model``'s, from the same options a scenario's
``plant`` section gives the offline runner: ``model`` (``urdf`` with ``urdf_path`` for a
URDF file), ``locked_joints`` and ``armature`` (YAML/JSON text, as ``disturbances``: a
parameter cannot be an empty array or a mapping), ``engine`` and ``joint_limits``."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import yaml

from plant_sim.disturbances import DisturbanceSchedule, disturbance_from_dict
from plant_sim.misses import MissModel
from plant_sim.model import ArmModel, PlantConditions, Puma560Params
from plant_sim.models import (
    DEFAULT_ENGINE,
    URDF_PATH_MODEL,
    build_arm_model,
    has_compiled_step,
    model_joint_names,
)
from plant_sim.stepper import PlantStepper


def limits_from_param(values: Sequence[float]) -> tuple[float | None, ...]:
    """``effort_limits`` (0 = none) to the ``PlantStepper`` form."""
    return tuple(None if v == 0.0 else float(v) for v in values)


def check_arrays(cfg: Mapping[str, Any], n: int) -> None:
    """Refuse per-joint arrays whose length is not the number of joints ``n``.

    Raises
    ------
    ValueError
        Naming the parameter.
    """
    for name in ("effort_limits", "initial_positions", "initial_velocities"):
        if len(cfg[name]) != n:
            raise ValueError(f"{name} needs {n} values (one per joint), got "
                             f"{len(cfg[name])}")
    if any(v < 0.0 for v in cfg["effort_limits"]):
        raise ValueError("effort_limits must be >= 0 (0 = no limit)")


def arm_kind(cfg: Mapping[str, Any]) -> str:
    """The ``build_arm_model`` kind the parameters name: ``model``, or ``urdf_path`` for
    ``model`` ``urdf``; ``ValueError`` in one line for a path without ``urdf`` or the
    reverse."""
    model, path = cfg["model"], cfg["urdf_path"]
    if model == URDF_PATH_MODEL:
        if not path:
            raise ValueError("model 'urdf' needs urdf_path (the URDF file)")
        return path
    if path:
        raise ValueError(f"urdf_path is for model 'urdf'; model is {model!r}")
    return model


def locked_joints_from_param(text: str) -> dict[str, float]:
    """``locked_joints`` (a YAML/JSON mapping of joint name to position, rad or m)."""
    value = _yaml_value("locked_joints", text) or {}
    if not isinstance(value, dict) or not all(
            isinstance(k, str) and _is_number(v) for k, v in value.items()):
        raise ValueError(f"locked_joints must map joint names to positions, got {text!r}")
    return {k: float(v) for k, v in value.items()}


def armature_from_param(text: str) -> float | dict[str, float] | None:
    """``armature`` (kg m^2: a number, or a YAML/JSON mapping of joint name to number;
    empty: the arm's own, ``None``)."""
    if not text.strip():
        return None
    value = _yaml_value("armature", text)
    if _is_number(value):
        return float(value)
    if isinstance(value, dict) and all(isinstance(k, str) and _is_number(v)
                                       for k, v in value.items()):
        return {k: float(v) for k, v in value.items()}
    raise ValueError(f"armature must be a number or map joint names to numbers (kg m^2), "
                     f"got {text!r}")


def _yaml_value(name: str, text: str) -> Any:
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ValueError(f"{name}: not YAML: {error}".splitlines()[0]) from error


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def default_joint_names(cfg: Mapping[str, Any]) -> tuple[str, ...]:
    """The joints of the arm that ``model``, ``urdf_path`` and ``locked_joints`` name, in
    state order: the ``joint_names`` parameter's default."""
    kind = arm_kind(cfg)
    if kind == cfg["model"]:
        return model_joint_names(kind)
    return build_arm_model(kind, locked_joints=locked_joints_from_param(
        cfg["locked_joints"])).joint_names


def arm_from_params(cfg: Mapping[str, Any], joint_names: Sequence[str],
                    engine: str = DEFAULT_ENGINE, joint_limits: bool = False) -> ArmModel:
    """The arm that a node's parameters ``cfg`` name (``model``, ``urdf_path``,
    ``locked_joints``, ``model_params.*``, ``payload_offset``, ``friction``,
    ``armature``), with ``joint_names``, on ``engine``: ``build_arm_model``'s.

    Raises
    ------
    ValueError
        In one line naming the parameter that cannot be used.
    """
    defaults = Puma560Params()
    # Only the constants that differ from eq. 4.1's, so that the six-joint arm can
    # refuse any that were set.
    changed = {k.split(".", 1)[1]: v for k, v in cfg.items()
               if k.startswith("model_params.")
               and v != getattr(defaults, k.split(".", 1)[1])}
    if len(cfg["payload_offset"]) != 3:
        raise ValueError(f"payload_offset needs 3 values (m), got {cfg['payload_offset']}")
    return build_arm_model(arm_kind(cfg), joint_names, changed, cfg["payload_offset"],
                           cfg["friction"], armature_from_param(cfg["armature"]),
                           locked_joints_from_param(cfg["locked_joints"]), engine,
                           joint_limits)


def build_stepper(cfg: Mapping[str, Any], joint_names: Sequence[str]) -> PlantStepper:
    """The stepper the plant node's parameters ``cfg`` describe (SI units, radians).

    Raises
    ------
    ValueError
        In one line naming the parameter that cannot be used.
    """
    model = arm_from_params(cfg, joint_names, cfg["engine"], cfg["joint_limits"])
    try:
        entries = yaml.safe_load(cfg["disturbances"]) or []
        events = tuple(disturbance_from_dict(entry) for entry in entries)
        schedule = DisturbanceSchedule(joint_names, events, PlantConditions(
            cfg["payload_kg"], cfg["gravity_scale"]))
    except (yaml.YAMLError, TypeError, KeyError, AttributeError) as error:
        raise ValueError(f"disturbances: {error}") from error
    initial = tuple(cfg["initial_positions"]) + tuple(cfg["initial_velocities"])
    if cfg["plant_step"] == "compiled" and not has_compiled_step(cfg["model"]):
        raise ValueError(f"plant_step is 'compiled' but the {cfg['model']} model has no "
                         "compiled step here (plant_sim._puma_rk4 is the two-link arm's, "
                         "built where a C compiler was at install time)")
    if cfg["effort_application"] == "arrival" and cfg["effort_delay"] > 0.0:
        raise ValueError("effort_application 'arrival' cannot combine with effort_delay > 0: "
                         "the arrival is the delay")
    misses = MissModel(cfg["miss_rate"], cfg["miss_seed"], cfg["miss_burst"] or None)
    return PlantStepper(model, schedule, limits_from_param(cfg["effort_limits"]),
                        cfg["control_period"], cfg["plant_substeps"], initial,
                        cfg["plant_step"], misses, cfg["effort_delay"])
