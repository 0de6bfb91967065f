"""Per-joint gains for another arm, by one rule from the thesis's chapter 4 choice.

No rclpy here. The thesis tunes its law for the shoulder of its two-link arm (chapter 4:
``p2 = 8000, p3 = 800, C0 = C1 = C2 = 10, C3 = 1, k0 = k3 = 0.02``). A joint ``j`` of
another arm gets those gains with every torque-producing one multiplied by

    s_j = M_jj(q0) / M_11,thesis(q0,thesis)

the joint's effective inertia at its start pose (the diagonal of the mass matrix with the
rotors' armature and the scenario's initial payload) over the thesis shoulder's at
sim1_p1's start pose with its 10 kg (13.4 kg m^2). The adaptation rates ``C_i``, the
accelerator ``k0`` and the shaping weights ``f_i`` scale; ``p2, p3`` do not (they only
weigh ``e`` against ``edot`` in ``r``). With ``tau`` and the plant's acceleration scaled
together, each joint sees the thesis shoulder's closed loop; it is also eq. 5.2's law with
the inertia estimate frozen at the start pose. Values are rounded to 3 significant
digits.

The baselines follow the same inertia: the PID by the two-link comparison's pole placement
``(s + w)^3`` on ``m = M_jj(q0)`` (docs/comparison.md), Seraji's rates scaled by ``s_j``
like the thesis law's, computed torque with the two-link comparison's ``w`` and ``zeta``
(it divides by the model's inertia itself).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from adaptive_joint_ctrl.core.scenario import Scenario, load_scenario

# The thesis scenario whose shoulder (joint 1) defines the reference gains and inertia.
THESIS_REFERENCE = ("sim1_p1", "shoulder")
# Thesis-law parameters that produce torque (scaled), as scenario files name them.
SCALED_THESIS_KEYS = ("c0", "c1", "c2", "c3", "k0")
SCALED_SHAPING_KEYS = ("f1", "f2", "f3")
# The two-link comparison's choices (config/comparison/controllers.yaml, docs/comparison.md).
PID_FREQUENCY_RAD_S = 35.0
SERAJI_SHOULDER_GAINS = {"w_p": 8000.0, "w_v": 800.0, "delta_1": 100.0, "delta_2": 0.2,
                         "alpha_1": 10.0, "beta_1": 10.0, "nu_1": 10.0, "gamma_1": 10.0,
                         "lambda_1": 0.1}
SERAJI_UNSCALED_KEYS = ("w_p", "w_v")
COMPUTED_TORQUE_GAINS = {"natural_frequency": 30.0, "damping_ratio": 1.0}
SIGNIFICANT_DIGITS = 3


def round_significant(value: float, digits: int = SIGNIFICANT_DIGITS) -> float:
    """``value`` to ``digits`` significant digits (``float(f"{value:.{digits}g}")``)."""
    return float(f"{value:.{digits}g}")


def _clean(value: float) -> float:
    """Float noise of the products removed (12 significant digits), so files read well."""
    return float(f"{value:.12g}")


def start_pose_inertias(scenario: Scenario) -> tuple[float, ...]:
    """``M_jj(q0)`` of every joint, kg m^2: the diagonal of the scenario's mass matrix at
    its start pose under its initial payload and gravity (armature included where the
    model has one)."""
    n = len(scenario.joint_names)
    q0 = scenario.initial_state()[:n]
    mass = np.array(scenario.model.mass_matrix(q0, scenario.initial_conditions))
    return tuple(float(v) for v in np.diag(mass))


def thesis_reference() -> tuple[float, dict[str, Any]]:
    """The thesis shoulder's ``M_11(q0)`` (kg m^2) and its chapter 4 parameters, read from
    ``THESIS_REFERENCE``'s scenario file."""
    name, joint = THESIS_REFERENCE
    scenario = load_scenario(name)
    inertia = start_pose_inertias(scenario)[scenario.joint_names.index(joint)]
    return inertia, dict(scenario.raw["controller"]["joints"][joint])


def inertia_scales(scenario: Scenario) -> tuple[float, ...]:
    """``s_j = M_jj(q0) / M_11,thesis``, unrounded, one per joint."""
    reference, _ = thesis_reference()
    return tuple(m / reference for m in start_pose_inertias(scenario))


def scaled_thesis_params(scale: float, base: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` (a joint's thesis-law parameters) with every torque-producing gain times
    ``scale``, rounded to 3 significant digits; ``p2``, ``p3`` and switches unchanged."""
    out: dict[str, Any] = {}
    for key, value in base.items():
        if key in SCALED_THESIS_KEYS:
            out[key] = round_significant(float(value) * scale)
        elif key in SCALED_SHAPING_KEYS:
            shaping = dict(value)
            shaping["value"] = round_significant(float(shaping.get("value", 0.0)) * scale)
            out[key] = shaping
        else:
            out[key] = value
    return out


def thesis_law_gains(scenario: Scenario) -> dict[str, dict[str, Any]]:
    """The thesis law's parameters per joint of ``scenario``, by the rule above."""
    _, base = thesis_reference()
    return {name: scaled_thesis_params(s, base)
            for name, s in zip(scenario.joint_names, inertia_scales(scenario))}


def pid_gains(inertia: float, viscous: float, frequency: float = PID_FREQUENCY_RAD_S
              ) -> dict[str, Any]:
    """Pole placement ``(s + w)^3`` on ``inertia`` rounded to 3 significant digits:
    ``p = 3 m w^2``, ``i = m w^3``, ``d = 3 m w``, feedforward ``m`` on the reference
    acceleration and ``viscous`` (N m s/rad) on its velocity; conditional integration."""
    m = round_significant(inertia)
    w = frequency
    return {"p": _clean(3.0 * m * w * w), "i": _clean(m * w ** 3), "d": _clean(3.0 * m * w),
            "ff_velocity": float(viscous), "ff_acceleration": m,
            "antiwindup": "conditional_integration"}


def joint_viscous_friction(scenario: Scenario) -> tuple[float, ...]:
    """Each joint's viscous friction coefficient in the scenario's model, N m s/rad: the
    slope of its friction torque ``H(qd)`` between 1 and 2 rad/s (the Coulomb part
    cancels); 0 for a model without friction."""
    friction = getattr(scenario.model, "friction_torque", None)
    n = len(scenario.joint_names)
    if friction is None:
        return (0.0,) * n
    fast, slow = friction((2.0,) * n), friction((1.0,) * n)
    return tuple(_clean(a - b) for a, b in zip(fast, slow))


def pid_law_gains(scenario: Scenario) -> dict[str, dict[str, Any]]:
    """The PID's parameters per joint of ``scenario``."""
    return {name: pid_gains(m, b) for name, m, b in zip(
        scenario.joint_names, start_pose_inertias(scenario), joint_viscous_friction(scenario))}


def seraji_law_gains(scenario: Scenario) -> dict[str, dict[str, Any]]:
    """Seraji's parameters per joint: the two-link comparison's, rates times ``s_j``."""
    out = {}
    for name, s in zip(scenario.joint_names, inertia_scales(scenario)):
        out[name] = {k: (v if k in SERAJI_UNSCALED_KEYS else round_significant(v * s))
                     for k, v in SERAJI_SHOULDER_GAINS.items()}
    return out


def computed_torque_gains(joint_names: Sequence[str]) -> dict[str, dict[str, float]]:
    """Computed torque's error dynamics per joint: the two-link comparison's."""
    return {name: dict(COMPUTED_TORQUE_GAINS) for name in joint_names}
