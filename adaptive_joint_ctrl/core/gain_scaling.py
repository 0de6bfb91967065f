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
(it divides by the model's inertia itself). The improved variant (core/improved.py) takes
the thesis law's gains and its two ceilings times the same ``s_j``
(``improved_law_gains``).

The disturbance-observer laws (core/adrc.py) take one model number per joint, the nominal
inertia, and their bandwidths from the sampled loop (core/sampled_loop.py), over the
poses and payloads of every scenario of the arm (``arm_scenarios``):

- ADRC's ``m`` is the joint's largest diagonal inertia ``M_jj`` over the workspace (a
  grid over each joint's range of reference angles) with the heaviest payload any of
  those scenarios carries, 3 significant digits.
- Its bandwidth ``w_c`` (``w_o = 6 w_c``, ``zeta = 1``) is chosen joint by joint, the
  lightest first: the largest value, rounded down to a multiple of 5 rad/s, at most the
  sampled stability limit over ``ADRC_BANDWIDTH_MARGIN``, with the joints chosen before
  at their values and the others at ``FLOOR_BANDWIDTH_RAD_S``. The limit is that of the
  linearised loop at the poses along every reference, with no payload and with the
  heaviest. The lightest joint goes first because the fast antiphase mode of the light
  links is what limits the sampled loop. ``w_o dt`` stays at most ``MAX_OBSERVER_STEP``
  (observer poles at ``z >= 0.6``): a faster discrete observer passes sensor noise and
  quantisation on with its gain ``(1 - beta)^2 / dt``, and the linearised loop leaves out
  what makes a wrist joint's inertia seem constant to it.
- At a period ``dt`` above 1 ms both bandwidths shrink as ``1 ms / dt``
  (``reference_period_s``); the linearised loop then has the same eigenvalues, so the
  margin holds at 2 ms as at 1 ms (``test_adrc`` checks both).
- Time-delay control keeps ADRC's bandwidths and takes ``m`` = ``TDC_INERTIA_FRACTION``
  of its sampled bound (the estimate ``tau(k-1) - m qdd(k-1)`` diverges for a nominal
  inertia far above the arm's): each joint's bound alone, on the smallest inertia it
  drives (``effective_inertias``), then all of them scaled by the largest common factor
  that keeps the coupled loop stable.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from adaptive_joint_ctrl.core.adrc import AdrcConfig, AdrcJointLaw, TdcConfig, TdcJointLaw
from adaptive_joint_ctrl.core.improved import DEFAULT_GAIN_CEILING, DEFAULT_RATE_CEILING
from adaptive_joint_ctrl.core.sampled_loop import spectral_radius
from adaptive_joint_ctrl.core.scenario import Scenario, list_scenarios, load_scenario
from plant_sim.disturbances import PayloadChange, PlantConditions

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
# The disturbance-observer laws' rule (module docstring).
ADRC_OBSERVER_RATIO = 6.0
ADRC_DAMPING_RATIO = 1.0
ADRC_BANDWIDTH_MARGIN = 1.1
BANDWIDTH_STEP_RAD_S = 5.0
FLOOR_BANDWIDTH_RAD_S = 1.0
MAX_OBSERVER_STEP = 0.5
REFERENCE_PERIOD_S = 0.001
TDC_INERTIA_FRACTION = 0.7
TDC_SEARCH_SPAN = 4.0
WORKSPACE_POINTS = 3
PATH_SAMPLES = 5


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


def improved_law_gains(scenario: Scenario) -> dict[str, dict[str, Any]]:
    """The improved variant's parameters per joint (core/improved.py): the thesis law's
    by the rule above (``thesis_law_gains``), and its two ceilings, which produce torque
    too (``G_max``, N m, and ``H_max``, N m/s, per unit of r), times the same ``s_j``
    from their defaults, to 3 significant digits. The normalisation factors
    ``1 / (1 + G / G_max)`` and ``1 / (1 + H / H_max)`` are then the thesis shoulder's on
    every joint; the leakage (1/s) and the integration rule stay the variant's defaults."""
    gains = thesis_law_gains(scenario)
    return {name: {**gains[name],
                   "gain_ceiling": round_significant(DEFAULT_GAIN_CEILING * s),
                   "rate_ceiling": round_significant(DEFAULT_RATE_CEILING * s)}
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


# --- the disturbance-observer laws ----------------------------------------------------

def arm_scenarios(model_kind: str) -> list[Scenario]:
    """Every shipped scenario of the arm ``model_kind``."""
    scenarios = [load_scenario(name) for name in list_scenarios()]
    return [s for s in scenarios if s.model_kind == model_kind]


def heaviest_payload(scenarios: Sequence[Scenario]) -> float:
    """The heaviest payload, kg, that any of ``scenarios`` starts with or changes to."""
    loads = [s.initial_conditions.payload_kg for s in scenarios]
    loads += [d.payload_kg for s in scenarios for d in s.disturbances
              if isinstance(d, PayloadChange)]
    return max(loads, default=0.0)


def workspace_poses(scenarios: Sequence[Scenario], points: int = WORKSPACE_POINTS
                    ) -> list[tuple[float, ...]]:
    """A grid of ``points`` angles per joint over the range its references span."""
    n = len(scenarios[0].joint_names)
    axes = []
    for j in range(n):
        ends = [v for s in scenarios
                for v in (s.references[j].start_rad, s.references[j].goal_rad)]
        axes.append(np.linspace(min(ends), max(ends), points))
    return [tuple(float(v) for v in pose) for pose in itertools.product(*axes)]


def path_poses(scenarios: Sequence[Scenario], samples: int = PATH_SAMPLES
               ) -> list[tuple[float, ...]]:
    """The references' poses at ``samples`` instants over each motion, without repeats."""
    poses = []
    for s in scenarios:
        period = s.references[0].period_s
        start = s.references[0].t0_s
        for k in range(samples):
            t = start + period * k / (samples - 1)
            pose = tuple(round(ref.sample(t).position, 9) for ref in s.references)
            if pose not in poses:
                poses.append(pose)
    return poses


def largest_inertias(scenarios: Sequence[Scenario]) -> tuple[float, ...]:
    """Each joint's largest ``M_jj`` over ``workspace_poses`` with the heaviest payload,
    kg m^2, 3 significant digits."""
    model = scenarios[0].model
    loaded = PlantConditions(heaviest_payload(scenarios), 1.0)
    diagonals = np.array([np.diag(np.array(model.mass_matrix(q, loaded)))
                          for q in workspace_poses(scenarios)])
    return tuple(round_significant(float(v)) for v in diagonals.max(axis=0))


def loop_masses(scenarios: Sequence[Scenario]) -> list[np.ndarray]:
    """``M(q)`` at ``path_poses``, without payload and with the heaviest."""
    model = scenarios[0].model
    loads = sorted({0.0, heaviest_payload(scenarios)})
    return [np.array(model.mass_matrix(q, PlantConditions(kg, 1.0)))
            for q in path_poses(scenarios) for kg in loads]


def _largest_stable(stable: Callable[[float], bool], low: float, high: float) -> float:
    """The largest value in ``[low, high]`` where ``stable`` holds, by bisection on a log
    scale (``stable`` is assumed to hold below a single boundary)."""
    if not stable(low):
        raise ValueError(f"the sampled loop is unstable already at {low:g}")
    if stable(high):
        return high
    for _ in range(30):
        middle = float(np.sqrt(low * high))
        low, high = (middle, high) if stable(middle) else (low, middle)
    return low


def _adrc_laws(inertias: Sequence[float], bandwidths: Sequence[float]) -> list[AdrcJointLaw]:
    return [AdrcJointLaw(AdrcConfig(m, w, ADRC_OBSERVER_RATIO, ADRC_DAMPING_RATIO,
                                    REFERENCE_PERIOD_S)) for m, w in zip(inertias, bandwidths)]


def _tdc_laws(inertias: Sequence[float], bandwidths: Sequence[float]) -> list[TdcJointLaw]:
    return [TdcJointLaw(TdcConfig(m, w, ADRC_DAMPING_RATIO, REFERENCE_PERIOD_S))
            for m, w in zip(inertias, bandwidths)]


def adrc_bandwidths(inertias: Sequence[float], masses: Sequence[np.ndarray],
                    dt: float = REFERENCE_PERIOD_S) -> tuple[float, ...]:
    """ADRC's ``w_c`` per joint by the rule of the module docstring, rad/s."""
    chosen = [FLOOR_BANDWIDTH_RAD_S] * len(inertias)
    for j in np.argsort(inertias, kind="stable"):
        def stable(w: float, j: int = int(j)) -> bool:
            trial = list(chosen)
            trial[j] = w
            return spectral_radius(_adrc_laws(inertias, trial), masses, dt) < 1.0
        limit = _largest_stable(stable, FLOOR_BANDWIDTH_RAD_S, 2000.0)
        step = BANDWIDTH_STEP_RAD_S
        ceiling = min(limit / ADRC_BANDWIDTH_MARGIN,
                      MAX_OBSERVER_STEP / (ADRC_OBSERVER_RATIO * dt))
        chosen[j] = max(step, step * np.floor(ceiling / step))
    return tuple(float(w) for w in chosen)


def effective_inertias(masses: Sequence[np.ndarray]) -> tuple[float, ...]:
    """Each joint's smallest ``1 / (M^-1)_jj`` over ``masses``, kg m^2: the inertia a
    torque on joint j moves when every other joint's torque is held."""
    return tuple(float(v) for v in
                 np.min([1.0 / np.diag(np.linalg.inv(m)) for m in masses], axis=0))


def _bound_below(stable: Callable[[float], bool], high: float) -> float:
    """The upper edge of the stable interval below ``high``: the first stable point of a
    descending grid of ``high / 20`` steps, then bisection to the next grid point up. A
    time-delay loop is unstable at both ends: above its bound, and at a nominal inertia
    so small that its weak PD lets a slow mode grow."""
    grid = [high * k / 20.0 for k in range(20, 0, -1)]
    low = next((v for v in grid if stable(v)), None)
    if low is None:
        raise ValueError("no nominal inertia keeps time-delay control's sampled loop stable")
    return _largest_stable(stable, low, min(high, low + high / 20.0))


def tdc_inertias(bandwidths: Sequence[float], masses: Sequence[np.ndarray],
                 dt: float = REFERENCE_PERIOD_S) -> tuple[float, ...]:
    """Time-delay control's ``m`` per joint by the rule of the module docstring, kg m^2."""
    alone = []
    for m_eff, w in zip(effective_inertias(masses), bandwidths):
        plant = [np.array([[m_eff]])]
        alone.append(_bound_below(
            lambda m, w=w, plant=plant: spectral_radius(_tdc_laws([m], [w]), plant, dt) < 1.0,
            TDC_SEARCH_SPAN * m_eff))

    def stable(c: float) -> bool:
        return spectral_radius(_tdc_laws([c * b for b in alone], bandwidths), masses,
                               dt) < 1.0

    scale = _bound_below(stable, 1.0)
    return tuple(round_significant(TDC_INERTIA_FRACTION * scale * b) for b in alone)


def observer_law_gains(model_kind: str, scenarios: Sequence[Scenario] | None = None
                       ) -> dict[str, dict[str, dict[str, float]]]:
    """``{"adrc": {joint: params}, "tdc": {joint: params}}`` for the arm ``model_kind``,
    from every shipped scenario of that arm, or from ``scenarios`` (a URDF path's arm
    has no shipped scenario: its own scenario serves)."""
    if scenarios is None:
        scenarios = arm_scenarios(model_kind)
    if not scenarios:
        raise ValueError(f"no scenario of the arm {model_kind!r}")
    names = scenarios[0].joint_names
    inertias = largest_inertias(scenarios)
    masses = loop_masses(scenarios)
    bandwidths = adrc_bandwidths(inertias, masses)
    tdc = tdc_inertias(bandwidths, masses)
    common = {"damping_ratio": ADRC_DAMPING_RATIO, "reference_period_s": REFERENCE_PERIOD_S}
    return {
        "adrc": {n: {"inertia": m, "bandwidth": w, "observer_ratio": ADRC_OBSERVER_RATIO,
                     **common} for n, m, w in zip(names, inertias, bandwidths)},
        "tdc": {n: {"inertia": m, "bandwidth": w, **common}
                for n, m, w in zip(names, tdc, bandwidths)},
    }


# --- the comparison's controllers, by the rules above ------------------------------------

Observers = Callable[[], dict[str, dict[str, dict[str, float]]]]
# name: (law type, its per-joint gains on a scenario's arm, given the observer laws' rule),
# in the order of the generated controllers files.
COMPARISON_RULES: dict[str, tuple[str, Callable[[Scenario, Observers], dict[str, Any]]]] = {
    "thesis": ("thesis_adaptive", lambda s, observers: thesis_law_gains(s)),
    "improved": ("improved_adaptive", lambda s, observers: improved_law_gains(s)),
    "pid": ("pid", lambda s, observers: pid_law_gains(s)),
    "seraji1989": ("seraji1989", lambda s, observers: seraji_law_gains(s)),
    "computed_torque": ("computed_torque",
                        lambda s, observers: computed_torque_gains(s.joint_names)),
    "computed_torque_nominal": ("computed_torque_nominal",
                                lambda s, observers: computed_torque_gains(s.joint_names)),
    "adrc": ("adrc", lambda s, observers: observers()["adrc"]),
    "tdc": ("tdc", lambda s, observers: observers()["tdc"]),
}
COMPARISON_LAWS = tuple(COMPARISON_RULES)


def _observers(scenario: Scenario, scenarios: Sequence[Scenario] | None) -> Observers:
    """``observer_law_gains`` of ``scenario``'s arm, computed once, when first asked."""
    return functools.cache(lambda: observer_law_gains(scenario.model_kind, scenarios))


def comparison_controller(name: str, scenario: Scenario, own_thesis: bool = True,
                          observer_scenarios: Sequence[Scenario] | None = None,
                          observers: Observers | None = None) -> dict[str, Any]:
    """The comparison's controller ``name`` (``COMPARISON_LAWS``) on ``scenario``'s arm at
    its start pose and payload, as a controllers file's entry: ``name``, ``type`` and
    per-joint ``joints``.

    ``own_thesis`` makes the thesis law the scenario's own gains (``from_scenario``, as the
    generated files have it), else the rule's (``thesis_law_gains``). The observer laws
    take ``observer_scenarios`` (default: every shipped scenario of the arm).
    """
    if name not in COMPARISON_RULES:
        raise ValueError(f"no law {name!r} of the comparison; known: "
                         f"{', '.join(COMPARISON_LAWS)}")
    law_type, rule = COMPARISON_RULES[name]
    if name == "thesis" and own_thesis:
        return {"name": name, "type": law_type, "from_scenario": True}
    observers = observers or _observers(scenario, observer_scenarios)
    return {"name": name, "type": law_type, "joints": rule(scenario, observers)}


def comparison_controllers(scenario: Scenario) -> list[dict[str, Any]]:
    """Every controller of the comparison on ``scenario``'s arm, as the generated
    ``controllers_<arm>.yaml`` lists them (the thesis law ``from_scenario``)."""
    observers = _observers(scenario, None)
    return [comparison_controller(name, scenario, observers=observers)
            for name in COMPARISON_LAWS]
