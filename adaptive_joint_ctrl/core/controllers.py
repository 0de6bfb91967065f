"""Arm-level controllers built from per-joint laws, and the registry of law types.

No rclpy here. ``DecentralizedController`` runs one independent ``JointLaw`` per joint,
as the thesis's parallel processors do; the only cross-joint information it passes is
the previous sample's position of a joint that an inertia estimate names explicitly.
Centralized controllers (computed torque) implement ``ArmController`` directly.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from adaptive_joint_ctrl.core.law import (
    INTEGRATION_RULES,
    LAW_STEP_IMPLEMENTATIONS,
    AdaptiveJointLaw,
    AdaptiveLawConfig,
    GainShaping,
    InertiaEstimate,
    JointLaw,
    JointSample,
    LawOutput,
    adaptive_joint_law,
)
from adaptive_joint_ctrl.core.reference import ReferenceSample


class ArmController(Protocol):
    """Computes every joint's effort for one control step."""

    def compute(self, t: float, q: Sequence[float], qd: Sequence[float],
                refs: Sequence[ReferenceSample], dt: float) -> list[LawOutput]:
        """Efforts and internals, one per joint, in model joint order."""

    def reset(self) -> None:
        """Back to the initial state."""


class DecentralizedController:
    """One independent law per joint.

    Parameters
    ----------
    joint_names : sequence of str
        Joint order, as in the model.
    laws : mapping of str to JointLaw
        The law of each joint.
    inertia_estimates : mapping of str to InertiaEstimate, optional
        Chapter 5 effective-inertia estimates of the joints that use one.
    """

    def __init__(self, joint_names: Sequence[str], laws: Mapping[str, JointLaw],
                 inertia_estimates: Mapping[str, InertiaEstimate] | None = None) -> None:
        self.joint_names = tuple(joint_names)
        missing = [n for n in self.joint_names if n not in laws]
        if missing:
            raise ValueError(f"no law for joints {missing}")
        self.laws = [laws[n] for n in self.joint_names]
        estimates = dict(inertia_estimates or {})
        self._estimates: list[tuple[InertiaEstimate, int] | None] = []
        for name in self.joint_names:
            est = estimates.get(name)
            if est is None:
                self._estimates.append(None)
                continue
            coupled = est.coupled_joint
            if coupled is not None and coupled not in self.joint_names:
                raise ValueError(f"inertia estimate of {name} couples to unknown joint "
                                 f"{coupled!r}")
            index = self.joint_names.index(coupled) if coupled is not None else -1
            self._estimates.append((est, index))
        self._previous_q: tuple[float, ...] | None = None

    def reset(self) -> None:
        for law in self.laws:
            law.reset()
        self._previous_q = None

    def _inertia(self, joint: int, q: Sequence[float]) -> float:
        entry = self._estimates[joint]
        if entry is None:
            return 1.0
        est, coupled = entry
        if coupled < 0:
            return est()
        # Eq. 5.1 uses the previous sample; at the first step there is none, so the
        # current one stands in (the arm starts at rest).
        source = self._previous_q if self._previous_q is not None else q
        return est(source[coupled])

    def compute(self, t: float, q: Sequence[float], qd: Sequence[float],
                refs: Sequence[ReferenceSample], dt: float) -> list[LawOutput]:
        outputs = []
        for j, law in enumerate(self.laws):
            ref = refs[j]
            sample = JointSample(q[j], qd[j], ref.position, ref.velocity, ref.acceleration,
                                 self._inertia(j, q))
            outputs.append(law.compute(sample, dt))
        self._previous_q = tuple(q)
        return outputs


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


@dataclass(frozen=True)
class LawType:
    """A selectable per-joint law: how to build it and which parameters it takes."""

    name: str
    build: Callable[[Mapping[str, Any]], JointLaw]
    parameters: tuple[ParameterSpec, ...]
    description: str = ""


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


def _check_known(params: Mapping[str, Any], specs: Sequence[ParameterSpec], what: str) -> None:
    known = {spec.name for spec in specs}
    unknown = sorted(set(params) - known)
    if unknown:
        raise ValueError(f"unknown {what} parameters {unknown}; known: {sorted(known)}")




def _adaptive_specs() -> tuple[ParameterSpec, ...]:
    d = AdaptiveLawConfig()
    specs = [
        ParameterSpec("p2", d.p2, "weight of e in r = p2 e + p3 edot, 1/s^0", 1e-9, 1e9),
        ParameterSpec("p3", d.p3, "weight of edot in r, s", 0.0, 1e9),
        ParameterSpec("c0", d.c0, "adaptation rate of int r in K_i", 0.0, 1e9),
        ParameterSpec("c1", d.c1, "adaptation rate of int r e in K_p", 0.0, 1e9),
        ParameterSpec("c2", d.c2, "adaptation rate of int r edot in K_d", 0.0, 1e9),
        ParameterSpec("c3", d.c3, "adaptation rate of int r a_r in K_f", 0.0, 1e9),
        ParameterSpec("k0", d.k0, "convergence accelerator weight on |r| r in K_i",
                      0.0, 1e9),
    ]
    for key, label in (("f1", "K_p"), ("f2", "K_d"), ("f3", "K_f")):
        shaping: GainShaping = getattr(d, key)
        specs.append(ParameterSpec(f"{key}.kind", shaping.kind,
                                   f"{label} proportional term: constant k' or k |r|",
                                   choices=("constant", "abs_r")))
        specs.append(ParameterSpec(f"{key}.value", shaping.value,
                                   f"{label} proportional term weight k' or k", 0.0, 1e9))
    specs += [
        ParameterSpec("accelerator_ki", d.accelerator_ki, "include k0 |r| r in K_i"),
        ParameterSpec("accelerator_kf", d.accelerator_kf, "include f3 r a_r in K_f"),
        ParameterSpec("integration", d.integration, "rule that advances the integrals",
                      choices=INTEGRATION_RULES),
        ParameterSpec("effort_limit", 0.0, "symmetric effort clamp, N m; 0 = none",
                      0.0, 1e6),
    ]
    return tuple(specs)


def adaptive_config_from_params(params: Mapping[str, Any]) -> AdaptiveLawConfig:
    """An ``AdaptiveLawConfig`` from nested or dotted parameters; unknown names refused."""
    flat = flatten_params(params)
    _check_known(flat, _adaptive_specs(), "thesis_adaptive")
    values: dict[str, Any] = {}
    for key in ("p2", "p3", "c0", "c1", "c2", "c3", "k0"):
        if key in flat:
            values[key] = float(flat[key])
    defaults = AdaptiveLawConfig()
    for key in ("f1", "f2", "f3"):
        base: GainShaping = getattr(defaults, key)
        if f"{key}.kind" in flat or f"{key}.value" in flat:
            values[key] = GainShaping(str(flat.get(f"{key}.kind", base.kind)),
                                      float(flat.get(f"{key}.value", base.value)))
    for key in ("accelerator_ki", "accelerator_kf"):
        if key in flat:
            if not isinstance(flat[key], bool):
                raise ValueError(f"{key} must be true or false, got {flat[key]!r}")
            values[key] = flat[key]
    if "integration" in flat:
        values["integration"] = str(flat["integration"])
    limit = flat.get("effort_limit")
    if limit is not None and float(limit) != 0.0:
        values["effort_limit"] = float(limit)
    return AdaptiveLawConfig(**values)


def law_types() -> dict[str, LawType]:
    """Registry of decentralized law types, by the name used in scenarios and parameters."""
    # Imported here: those modules import this one for ParameterSpec.
    from adaptive_joint_ctrl.core import baselines, improved

    return {
        "thesis_adaptive": LawType(
            "thesis_adaptive",
            lambda params: AdaptiveJointLaw(adaptive_config_from_params(params)),
            _adaptive_specs(),
            "Tagami's adaptive law (eqs. 3.19, 3.28)"),
        "pid": LawType("pid", baselines.pid_law_from_params, baselines.pid_specs(),
                       "PID with reference feedforward and anti-windup (pid_controller)"),
        "seraji1989": LawType("seraji1989", baselines.seraji_law_from_params,
                              baselines.seraji_specs(),
                              "Seraji's 1989 decentralized adaptive law"),
        "improved_adaptive": LawType(
            "improved_adaptive", improved.improved_law_from_params,
            _adaptive_specs() + improved.improvement_specs(),
            "thesis law with normalised gains, leakage and anti-windup (core/improved.py)"),
    }


def build_joint_law(law_type: str, params: Mapping[str, Any], law_step: str = "python"
                    ) -> JointLaw:
    """Build one joint's law of type ``law_type`` from nested or dotted parameters.

    ``law_step`` is one of ``LAW_STEP_IMPLEMENTATIONS``: ``compiled`` (the thesis law's
    step in C, ``CompiledAdaptiveJointLaw``), ``python``, or ``auto`` (compiled where it
    exists and was built). Only ``thesis_adaptive`` has a compiled step.
    """
    types = law_types()
    if law_type not in types:
        raise ValueError(f"unknown controller type {law_type!r}; known: {sorted(types)}")
    if law_step not in LAW_STEP_IMPLEMENTATIONS:
        raise ValueError(f"law_step must be one of {LAW_STEP_IMPLEMENTATIONS}, got "
                         f"{law_step!r}")
    flat = flatten_params(params)
    if law_type == "thesis_adaptive":
        return adaptive_joint_law(adaptive_config_from_params(flat), law_step)
    if law_step == "compiled":
        raise ValueError(f"law_step 'compiled' exists only for thesis_adaptive, not "
                         f"{law_type!r}")
    return types[law_type].build(flat)


def inertia_parameter_specs() -> tuple[ParameterSpec, ...]:
    """Parameters of the chapter 5 inertia estimate (``inertia_estimate.*``)."""
    return (
        ParameterSpec("inertia_estimate.constant", 0.0,
                      "m_hat = constant + cos_coefficient cos(q_coupled), kg m^2; 0 = off",
                      0.0, 1e6),
        ParameterSpec("inertia_estimate.cos_coefficient", 0.0,
                      "cos term of the inertia estimate, kg m^2", -1e6, 1e6),
        ParameterSpec("inertia_estimate.coupled_joint", "",
                      "joint whose previous angle the estimate uses; empty = none"),
    )


def inertia_estimate_from_params(params: Mapping[str, Any] | None) -> InertiaEstimate | None:
    """An ``InertiaEstimate`` from nested or dotted ``inertia_estimate`` values, or None.

    Accepts ``{constant, cos_coefficient, coupled_joint}`` or the dotted names of
    ``inertia_parameter_specs``; a constant of 0 means no estimate.
    """
    if not params:
        return None
    flat = flatten_params(params)
    flat = {k if k.startswith("inertia_estimate.") else f"inertia_estimate.{k}": v
            for k, v in flat.items()}
    _check_known(flat, inertia_parameter_specs(), "inertia estimate")
    constant = float(flat.get("inertia_estimate.constant", 0.0))
    if constant == 0.0:
        return None
    coupled = flat.get("inertia_estimate.coupled_joint") or None
    return InertiaEstimate(constant, float(flat.get("inertia_estimate.cos_coefficient", 0.0)),
                           coupled)
