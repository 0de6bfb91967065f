"""Improved variant: identical to the thesis law when switched off, each modification
against its formula, and stable where the original diverges."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from adaptive_joint_ctrl.core.controllers import build_joint_law, law_types
from adaptive_joint_ctrl.core.improved import ImprovedAdaptiveJointLaw, ImprovementConfig
from adaptive_joint_ctrl.core.law import (
    INTEGRATION_RULES,
    AdaptiveJointLaw,
    AdaptiveLawConfig,
    GainShaping,
)
from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.core.simulation import simulate
from adaptive_joint_ctrl.tools.sweeps import ControllerSpec, build_controller

DT = 0.001
OFF = ImprovementConfig(gain_ceiling=0.0, rate_ceiling=0.0, leakage=0.0,
                        freeze_when_saturated=False)


def _inputs(n: int = 200, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(-0.05, 0.05, (n, 3)) * np.array([1.0, 10.0, 400.0])


@pytest.mark.parametrize("rule", INTEGRATION_RULES)
def test_switched_off_it_is_the_thesis_law(rule: str) -> None:
    cfg = AdaptiveLawConfig(integration=rule, f1=GainShaping("abs_r", 0.001),
                            f2=GainShaping("constant", 0.003), effort_limit=150.0)
    original = AdaptiveJointLaw(cfg)
    improved = ImprovedAdaptiveJointLaw(cfg, OFF)
    for e, edot, acc in _inputs():
        a = original.update(e, edot, acc, DT, inertia=2.5)
        b = improved.update(e, edot, acc, DT, inertia=2.5)
        assert_allclose(b, a, rtol=1e-13, atol=1e-12)


def test_normalised_proportional_gain_is_bounded_by_the_ceiling() -> None:
    """With no integrals (C_i = 0) the effort is the proportional part alone:
    tau = G r / (1 + G / G_max) with G = m (k0 |r| + f3 a_r^2)."""
    cfg = AdaptiveLawConfig(c0=0.0, c1=0.0, c2=0.0, c3=0.0, k0=0.02,
                            f3=GainShaping("constant", 0.02))
    ceiling = 0.25
    law = ImprovedAdaptiveJointLaw(cfg, ImprovementConfig(gain_ceiling=ceiling,
                                                          rate_ceiling=0.0))
    for e, edot, acc in _inputs():
        r = cfg.p2 * e + cfg.p3 * edot
        gain = 1.5 * (0.02 * abs(r) + 0.02 * acc * acc)
        out = law.update(e, edot, acc, DT, inertia=1.5)
        assert out.effort == pytest.approx(gain * r / (1.0 + gain / ceiling), rel=1e-12)
        assert abs(out.effort) <= ceiling * abs(r) * (1 + 1e-12)


def test_rate_normalisation_scales_every_integrand() -> None:
    cfg = AdaptiveLawConfig(c0=10.0, c1=10.0, c2=10.0, c3=1.0)
    ceiling = 100.0
    law = ImprovedAdaptiveJointLaw(cfg, ImprovementConfig(gain_ceiling=0.0,
                                                          rate_ceiling=ceiling))
    e, edot, acc = 0.01, -0.2, 30.0
    law.update(e, edot, acc, DT)
    r = cfg.p2 * e + cfg.p3 * edot
    rate = 10.0 + 10.0 * e * e + 10.0 * edot * edot + 1.0 * acc * acc
    factor = 1.0 / (1.0 + rate / ceiling)
    assert_allclose(law.integrals, np.array([r, r * e, r * edot, r * acc]) * DT * factor,
                    rtol=1e-12)


def test_leakage_converges_to_the_analytic_fixed_point() -> None:
    sigma = 5.0
    cfg = AdaptiveLawConfig(p2=1.0, p3=0.0, k0=0.0, f3=GainShaping())
    law = ImprovedAdaptiveJointLaw(cfg, ImprovementConfig(0.0, 0.0, sigma, False))
    for _ in range(5000):
        law.update(1.0, 0.0, 0.0, DT)
    # I_k = exp(-sigma dt) I_{k-1} + dt g, g = r = 1: fixed point dt / (1 - exp(-sigma dt)).
    assert law.integrals[0] == pytest.approx(DT / (1.0 - math.exp(-sigma * DT)), rel=1e-9)


def test_integrals_freeze_while_clamped() -> None:
    cfg = AdaptiveLawConfig(effort_limit=1.0)
    law = ImprovedAdaptiveJointLaw(cfg, ImprovementConfig(freeze_when_saturated=True))
    out = law.update(0.5, 0.0, 0.0, DT)
    assert out.saturated and out.effort == 1.0
    assert law.integrals == (0.0, 0.0, 0.0, 0.0)
    unfrozen = ImprovedAdaptiveJointLaw(cfg, ImprovementConfig(freeze_when_saturated=False))
    unfrozen.update(0.5, 0.0, 0.0, DT)
    assert unfrozen.integrals[0] > 0.0


def test_registry_builds_it_from_thesis_parameters_plus_its_own() -> None:
    assert "improved_adaptive" in law_types()
    law = build_joint_law("improved_adaptive", {"p2": 8000.0, "f3": {"kind": "constant",
                                                                    "value": 0.02},
                                                "gain_ceiling": 0.5, "leakage": 0.1})
    assert isinstance(law, ImprovedAdaptiveJointLaw)
    assert law.improvement.gain_ceiling == 0.5 and law.config.f3.value == 0.02
    with pytest.raises(ValueError, match="unknown thesis_adaptive parameters"):
        build_joint_law("improved_adaptive", {"ceiling": 1.0})
    with pytest.raises(ValueError, match="leakage"):
        build_joint_law("improved_adaptive", {"leakage": -1.0})


IMPROVED = ControllerSpec("improved", "improved_adaptive", from_scenario=True)


@pytest.mark.parametrize("name, period_s, bound_rad", [
    # The original diverges at 0.068 s; measured improved 9.6 mrad.
    ("sim1_p1", 0.002, 0.015),
    # The original diverges at 0.024 s (p = 0.5 s); measured improved 17 mrad.
    ("ch5_const_p05", 0.001, 0.025),
])
def test_stable_where_the_original_diverges(name: str, period_s: float,
                                            bound_rad: float) -> None:
    scenario = load_scenario(name, {"timing.control_period_s": period_s})
    original = simulate(scenario)
    assert original.diverged_at_s is not None and original.diverged_at_s < 0.1
    result = simulate(scenario, build_controller(IMPROVED, scenario))
    assert result.diverged_at_s is None
    assert np.abs(result.error).max() < bound_rad
    assert np.abs(result.error[-1]).max() < 1e-3


def test_saturation_aware_adaptation_recovers_where_the_original_winds_up() -> None:
    """sim1_p1 with the efforts clamped to the PUMA peak torques (the shoulder needs
    229 N m): the original's integrals wind up and it ends 28 mrad off; holding them
    while clamped (the improved law, also with its normalisations off) recovers."""
    peaks = {"shoulder": 186.4, "elbow": 89.4}
    scenario = load_scenario("sim1_p1", {"plant.effort_limits": peaks})
    limits = {"plant.effort_limits": peaks}

    def final_error(spec: ControllerSpec) -> float:
        result = simulate(scenario.with_overrides(limits),
                          build_controller(spec, scenario, peaks))
        assert result.diverged_at_s is None
        assert np.abs(result.effort).max(axis=0) == pytest.approx([186.4, 89.4])
        return float(np.abs(result.error[-1]).max())

    original = ControllerSpec("thesis", "thesis_adaptive", from_scenario=True)
    freeze_only = ControllerSpec("freeze", "improved_adaptive", True,
                                 every_joint={"gain_ceiling": 0.0, "rate_ceiling": 0.0})
    no_freeze = ControllerSpec("no freeze", "improved_adaptive", True,
                               every_joint={"freeze_when_saturated": False})
    assert final_error(original) > 0.01
    assert final_error(no_freeze) > 0.005
    assert final_error(freeze_only) < 1e-4
    assert final_error(IMPROVED) < 1e-4


def test_robust_to_a_micro_torque_that_destabilises_the_original() -> None:
    """ch5_est_p1 (figure 5.1) at 1 ms is stable for the thesis law only in the small:
    1e-6 N m on the elbow for 0.2 s < t < 0.3 s (1e-8 does not) triggers the
    growing-gain runaway; the improved variant does not notice it."""
    def run(torque: float, spec: ControllerSpec | None):
        scenario = load_scenario("ch5_est_p1", {"disturbances": [
            {"type": "constant_torque", "torques": {"elbow": torque}, "t_start_s": 0.2,
             "t_end_s": 0.3}]})
        return simulate(scenario, None if spec is None else build_controller(spec, scenario))

    assert run(1e-8, None).diverged_at_s is None
    original = run(1e-6, None)
    assert original.diverged_at_s is not None and original.diverged_at_s < 0.5
    improved = run(1e-6, IMPROVED)
    assert improved.diverged_at_s is None
    assert np.abs(improved.error).max() < 0.015


def test_the_variant_keeps_its_own_integration_rule() -> None:
    """The thesis law defaults to euler_forward; the improved variant to euler_backward
    (core/improved.py says why), from its parameters, its specs and its constructor; a
    scenario can still choose."""
    assert AdaptiveLawConfig().integration == "euler_forward"
    assert ImprovedAdaptiveJointLaw().config.integration == "euler_backward"
    assert build_joint_law("improved_adaptive", {}).config.integration == "euler_backward"
    chosen = build_joint_law("improved_adaptive", {"integration": "euler_forward"})
    assert chosen.config.integration == "euler_forward"
    defaults = {p.name: p.default for p in law_types()["improved_adaptive"].parameters}
    assert defaults["integration"] == "euler_backward"
    thesis = {p.name: p.default for p in law_types()["thesis_adaptive"].parameters}
    assert thesis["integration"] == "euler_forward"
