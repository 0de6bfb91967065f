"""The plant's step: effort limits, disturbances and the held RK4 period.

No rclpy here. ``PlantStepper`` owns the arm's state; the offline closed loop
(``adaptive_joint_ctrl.core.simulation``) and the ``plant_sim`` node both advance it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from plant_sim.disturbances import DisturbanceSchedule
from plant_sim.integrator import integrate_held
from plant_sim.misses import MissModel
from plant_sim.model import ArmModel, arm_derivative


def saturate(value: float, limit: float | None) -> tuple[float, bool]:
    """``value`` clamped to ``[-limit, limit]`` (None: no limit), and whether it was."""
    if limit is None or -limit <= value <= limit:
        return value, False
    return (limit if value > 0.0 else -limit), True


# Past this joint speed (rad/s) a run is declared diverged and stopped: no PUMA joint
# gets near it, and it keeps runaway runs from overflowing.
DIVERGENCE_SPEED_RAD_S = 1e3


class PlantStepper:
    """Owns the plant state and advances it one control period with the torque held.

    This is the plant half of ``ClosedLoop``; the ROS plant node uses it alone. A model
    that offers ``held_step_function(conditions, implementation)`` (the two-link PUMA
    does, in Python and compiled) is integrated through that fused RK4 step, which is
    bit-identical to the generic path; any other ``ArmModel`` goes through
    ``integrate_held`` on ``arm_derivative``.

    ``misses`` (a ``MissModel``) makes steps late on purpose: at a late step the plant
    applies the actuator torque it applied over the previous period (zero at the first
    step), as a realtime deadline miss would, whatever effort it was given.
    """

    def __init__(self, model: ArmModel, schedule: DisturbanceSchedule,
                 effort_limits: Sequence[float | None], period_s: float, substeps: int,
                 initial_state: Sequence[float], implementation: str = "auto",
                 misses: MissModel | None = None) -> None:
        self.model = model
        self.misses = misses if misses is not None and misses.active else None
        # Which fused step to take ("auto", "compiled", "python"; see held_step_function):
        # all give the same doubles.
        self.implementation = implementation
        self.schedule = schedule
        self.effort_limits = tuple(effort_limits)
        self.period_s = period_s
        self.substeps = substeps
        self.initial_state = tuple(initial_state)
        self.reset()

    def reset(self) -> None:
        self.state = self.initial_state
        self.step_index = 0
        self.held_actuator = (0.0,) * self.model.n_joints
        # Late steps drawn by ``misses`` so far, and whether the last step was one.
        self.late_steps = 0
        self.last_step_late = False
        if self.misses is not None:
            self.misses.reset()
        # (conditions, held step ``f(t, x, u) -> x at the period's end``), rebuilt when the
        # disturbance schedule changes the conditions.
        self._dynamics_cache: tuple[object, Callable] | None = None

    @property
    def time_s(self) -> float:
        return self.step_index * self.period_s

    def positions(self) -> tuple[float, ...]:
        return self.state[: self.model.n_joints]

    def velocities(self) -> tuple[float, ...]:
        return self.state[self.model.n_joints:]

    def applied_torque(self, efforts: Sequence[float], t: float
                       ) -> tuple[tuple[float, ...], tuple[float, ...], int]:
        """Actuator torque after the plant's limits, the external torque, and the number of
        joints clamped at time ``t``."""
        external = self.schedule.external_torque(t)
        limits = self.effort_limits
        if limits.count(None) == len(limits):  # no limits: nothing to clamp, per step
            return tuple(efforts), external, 0
        limited = [saturate(u, lim) for u, lim in zip(efforts, limits)]
        actuator = tuple(u for u, _ in limited)
        return actuator, external, sum(1 for _, sat in limited if sat)

    def advance(self, efforts: Sequence[float], extra_torque: Sequence[float] = ()
                ) -> tuple[tuple[float, ...], tuple[float, ...], int]:
        """Integrate one period from the current step with ``efforts`` held.

        The held input is the limited actuator torque, plus ``extra_torque`` if given,
        plus the schedule's external torque; the conditions (payload, gravity scale) are
        those of the schedule at the period's start. At a step that ``misses`` draws late,
        the previous period's actuator torque stands in for ``efforts``.

        Parameters
        ----------
        efforts : sequence of float, shape (n,)
            Commanded joint torques, N m, before the plant's effort limits.
        extra_torque : sequence of float, shape (n,) or empty
            A further torque after the limits, N m (the ROS plant's run-time external
            torque); empty for none.

        Returns
        -------
        actuator : tuple of float, shape (n,)
            Actuator torque applied after the limits, N m (without ``extra_torque``).
        external : tuple of float, shape (n,)
            The schedule's external disturbance torque, N m.
        saturated : int
            Number of joints clamped by the limits.
        """
        t = self.time_s
        self.last_step_late = self.misses is not None and self.misses.late()
        if self.last_step_late:
            self.late_steps += 1
            efforts = self.held_actuator
        actuator, external, saturated = self.applied_torque(efforts, t)
        self.held_actuator = actuator
        conditions = self.schedule.conditions_at(t)
        if self._dynamics_cache is None or self._dynamics_cache[0] != conditions:
            self._dynamics_cache = (conditions, self._held_step(conditions))
        if extra_torque:
            total = tuple(a + x + d for a, x, d in zip(actuator, extra_torque, external))
        else:
            total = tuple(a + d for a, d in zip(actuator, external))
        self.state = self._dynamics_cache[1](t, self.state, total)
        self.step_index += 1
        return actuator, external, saturated

    def _held_step(self, conditions: object) -> Callable:
        """``step(t, x, u)``: one period from ``t`` with ``u`` held, through the model's
        fused step where it has one, else ``integrate_held`` on ``arm_derivative``."""
        fused = getattr(self.model, "held_step_function", None)
        if fused is not None:
            step = fused(conditions, self.implementation)
            return lambda _t, x, u: step(x, u, self.period_s, self.substeps)
        derivative = arm_derivative(self.model, conditions)
        return lambda t, x, u: integrate_held(derivative, t, x, u, self.period_s,
                                              self.substeps)
