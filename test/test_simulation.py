"""The offline closed loop: step bookkeeping, divergence handling and the fused plant step."""

import numpy as np
import pytest

from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.core.simulation import simulate
from plant_sim.disturbances import (
    ConstantTorque,
    DisturbanceSchedule,
    GravityScale,
    PayloadChange,
    RandomTorque,
)
from plant_sim.model import PlantConditions, Puma560TwoLink
from plant_sim.stepper import PlantStepper


def test_one_row_per_control_step_at_k_times_period():
    scenario = load_scenario("sim1_p1", {"timing.duration_s": 0.05})
    result = simulate(scenario)
    assert result.diverged_at_s is None
    np.testing.assert_array_equal(result.t, np.arange(50) * 0.001)
    assert result.theta.shape == (50, 2)
    np.testing.assert_allclose(result.theta[0], [-np.pi / 2, 0.0])


@pytest.mark.parametrize("period_s", [0.005, 0.01])
def test_overflow_inside_a_period_is_reported_as_divergence(period_s):
    # At these periods sim1_p1 runs away so fast that RK4 overflows within one period.
    result = simulate(load_scenario("sim1_p1", {"timing.control_period_s": period_s}))
    assert result.diverged_at_s is not None
    assert result.diverged_at_s < 0.5
    assert len(result.t) == len(result.theta) == len(result.effort)
    assert result.diverged_at_s == pytest.approx(result.t[-1] + 2 * period_s) or \
        result.diverged_at_s == pytest.approx(result.t[-1] + period_s)


class _HideFusedStep:
    """Delegates to the wrapped model but hides ``held_step_function``, so PlantStepper
    takes the generic ``integrate_held(arm_derivative(...))`` path."""

    def __init__(self, model, hide=("held_step_function",)) -> None:
        self._model = model
        self._hide = hide

    def __getattr__(self, name):
        if name in self._hide:
            raise AttributeError(name)
        return getattr(self._model, name)


class _CountFusedSteps(_HideFusedStep):
    """Delegates everything and counts the fused steps built."""

    def __init__(self, model) -> None:
        super().__init__(model, hide=())
        self.built = 0

    def held_step_function(self, conditions, implementation="auto"):
        self.built += 1
        return self._model.held_step_function(conditions, implementation)


def _plant(model):
    schedule = DisturbanceSchedule(
        ("shoulder", "elbow"),
        [PayloadChange(0.1, 0.0), GravityScale(0.2, 0.5), PayloadChange(0.3, 5.0),
         RandomTorque(0.05, 0.25, amplitude=10.0, seed=3),
         ConstantTorque({"elbow": 2.0}, t_start_s=0.15)],
        initial=PlantConditions(payload_kg=10.0))
    return PlantStepper(model, schedule, (200.0, None), 1e-3, 3, (-np.pi / 2, 0.0, 0.0, 0.0))


def test_plant_stepper_fused_path_equals_generic_path_bit_for_bit():
    """400 periods through payload and gravity changes, external torque and an effort
    limit: the fused RK4 step and the generic integrate_held give identical states."""
    counting = _CountFusedSteps(Puma560TwoLink())
    paths = {"fused": _plant(counting), "generic": _plant(_HideFusedStep(Puma560TwoLink())),
             "forward_dynamics": _plant(_HideFusedStep(
                 Puma560TwoLink(), hide=("held_step_function", "derivative_function")))}
    for k in range(400):
        t = k * 1e-3
        # A PD pull towards a moving goal: on the 200 N m limit for most of the run.
        goal = (0.5 * np.sin(3.0 * t), 1.0 - np.cos(2.0 * t))
        q, qd = paths["fused"].positions(), paths["fused"].velocities()
        efforts = [float(400.0 * (goal[j] - q[j]) - 30.0 * qd[j]) for j in range(2)]
        returned = {name: plant.advance(efforts) for name, plant in paths.items()}
        states = {name: plant.state for name, plant in paths.items()}
        assert states["fused"] == states["generic"] == states["forward_dynamics"], k
        assert returned["fused"] == returned["generic"] == returned["forward_dynamics"], k
    # One fused step per distinct condition (initial, payload 0, gravity x0.5, payload 5).
    assert counting.built == 4
    paths["fused"].reset()
    assert paths["fused"].state == (-np.pi / 2, 0.0, 0.0, 0.0)


def test_extra_torque_goes_in_after_the_limit():
    """``advance(efforts, extra)`` holds clamp(efforts) + extra + the schedule's torque:
    the same state as an unlimited plant fed the clamped efforts plus the extra torque."""
    schedule = DisturbanceSchedule(("shoulder", "elbow"), (), PlantConditions(0.0, 1.0))
    start = (-np.pi / 2, 0.0, 0.0, 0.0)
    limited = PlantStepper(Puma560TwoLink(), schedule, (20.0, 5.0), 1e-3, 4, start)
    unlimited = PlantStepper(Puma560TwoLink(), schedule, (None, None), 1e-3, 4, start)
    without = PlantStepper(Puma560TwoLink(), schedule, (20.0, 5.0), 1e-3, 4, start)
    extra = (3.0, -2.0)
    for k in range(50):
        efforts = (100.0 * np.sin(0.1 * k), 1.0 + k)
        applied, external, saturated = limited.advance(efforts, extra)
        without.advance(efforts)
        clamped = (max(-20.0, min(20.0, efforts[0])), max(-5.0, min(5.0, efforts[1])))
        assert applied == clamped and external == (0.0, 0.0)
        assert saturated == sum(a != e for a, e in zip(clamped, efforts))
        unlimited.advance([c + x for c, x in zip(clamped, extra)])
        assert limited.state == unlimited.state, k
    assert limited.state != without.state  # the extra torque did act
