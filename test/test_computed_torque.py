"""Computed torque: inversion of the model, near-zero error explained by the sampling."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from adaptive_joint_ctrl.core.computed_torque import (
    ComputedTorqueController,
    JointGains,
    joint_gains_from_params,
)
from adaptive_joint_ctrl.core.reference import ReferenceSample
from adaptive_joint_ctrl.core.scenario import arm_controller_builders, load_scenario
from adaptive_joint_ctrl.core.simulation import simulate
from plant_sim.model import PlantConditions, Puma560TwoLink

CT = {"controller": {"type": "computed_torque"}}
CT_NOMINAL = {"controller": {"type": "computed_torque_nominal"}}


def _run(name: str, period_s: float, controller: dict, **extra: object):
    overrides = {**controller, "timing.control_period_s": period_s, **extra}
    return simulate(load_scenario(name, overrides))


def test_commanded_torque_produces_the_commanded_acceleration() -> None:
    """forward_dynamics (the plant's own, separately written) of the controller's torque
    gives thetadd_r + K_d edot + K_p e exactly, at arbitrary states."""
    model = Puma560TwoLink()
    conditions = PlantConditions(payload_kg=7.0, gravity_scale=0.8)
    gains = (JointGains(20.0, 0.9), JointGains(35.0, 1.2))
    controller = ComputedTorqueController(model, gains, lambda _t: conditions)
    rng = np.random.default_rng(5)
    for _ in range(20):
        q, qd = rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2)
        refs = [ReferenceSample(*rng.uniform(-2, 2, 3)) for _ in range(2)]
        outputs = controller.compute(0.0, q, qd, refs, 0.001)
        tau = [o.effort for o in outputs]
        expected = [ref.acceleration + g.k_d * (ref.velocity - v) + g.k_p * (ref.position - p)
                    for g, ref, p, v in zip(gains, refs, q, qd)]
        assert_allclose(model.forward_dynamics(q, qd, tau, conditions), expected,
                        rtol=1e-10, atol=1e-9)
        assert_allclose([o.r for o in outputs], expected)


def test_exact_model_error_is_near_zero_and_first_order_in_the_period() -> None:
    """The only model error left is the sampling: the torque is computed at t_k and held
    over the period while thetadd_r, M(q) and b(q, qd) move on, so the residual that
    drives the error dynamics is O(dt), and so is the error (docs/comparison.md)."""
    coarse = np.abs(_run("sim1_p1", 0.001, CT).error).max(axis=0)
    fine = np.abs(_run("sim1_p1", 0.0005, CT).error).max(axis=0)
    # Bound: 0.3 mrad (0.017 deg) at 1 ms, measured 0.12 / 0.25 mrad; the thesis law's
    # error is 3.9 / 6.5 mrad on the same run.
    assert coarse.max() < 3e-4
    assert_allclose(coarse / fine, [2.0, 2.0], rtol=0.1)


def test_nominal_model_pays_for_the_unknown_payload() -> None:
    exact = np.abs(_run("sim1_p1", 0.001, CT).error).max()
    nominal = np.abs(_run("sim1_p1", 0.001, CT_NOMINAL).error).max()
    assert nominal > 50 * exact
    # Without payload the nominal model is the exact one: identical runs.
    same_exact = _run("sim1_p1", 0.001, CT, **{"plant.payload_kg": 0.0,
                                                "timing.duration_s": 1.0})
    same_nominal = _run("sim1_p1", 0.001, CT_NOMINAL, **{"plant.payload_kg": 0.0,
                                                          "timing.duration_s": 1.0})
    assert_allclose(same_exact.effort, same_nominal.effort, rtol=0, atol=0)


def test_exact_model_follows_the_payload_schedule() -> None:
    """sim3_drop drops the payload at 1.5 s: the exact controller is told, so its torque
    jumps at that step; the error stays near zero."""
    result = _run("sim3_drop", 0.001, CT)
    k = int(round(1.5 / 0.001))
    shoulder = result.effort[:, 0]
    assert abs(shoulder[k] - shoulder[k - 1]) > 20.0
    assert np.abs(result.error).max() < 3e-4


def test_registry_and_parameters() -> None:
    assert {"computed_torque", "computed_torque_nominal"} <= set(arm_controller_builders())
    gains = joint_gains_from_params({"natural_frequency": 10.0, "damping_ratio": 0.5})
    assert (gains.k_p, gains.k_d) == (100.0, 10.0)
    with pytest.raises(ValueError, match="unknown computed_torque parameters"):
        joint_gains_from_params({"kp": 1.0})
    with pytest.raises(ValueError, match="natural_frequency"):
        JointGains(natural_frequency=0.0)
    with pytest.raises(ValueError, match="controller.joints.shoulder: unknown key 'p2'"):
        load_scenario("sim1_p1", {"controller": {"type": "computed_torque",
                                                 "joints": {"shoulder": {"p2": 1.0}}}})


def test_effort_limit_clamps() -> None:
    model = Puma560TwoLink()
    controller = ComputedTorqueController(
        model, (JointGains(effort_limit=5.0), JointGains(effort_limit=5.0)),
        lambda _t: PlantConditions(10.0))
    refs = [ReferenceSample(1.0, 0.0, 50.0), ReferenceSample(1.0, 0.0, 50.0)]
    outputs = controller.compute(0.0, (0.0, 0.0), (0.0, 0.0), refs, 0.001)
    assert all(abs(o.effort) == 5.0 and o.saturated for o in outputs)
