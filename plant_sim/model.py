"""Arm models behind a small interface; the two-link PUMA 560 of the thesis (eq. 4.1).

No rclpy here. The math is plain float arithmetic on tuples: for 2x2 work numpy's
per-call overhead dominates, and this code runs inside a 1 kHz loop.

Conventions (REP 103): angles in rad, velocities in rad/s, torques in N m. Angles are
measured from the horizontal; gravity acts along -y.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

try:  # the optional compiled step (setup.py builds it where a C compiler is available)
    from plant_sim import _puma_rk4
except ImportError:  # pragma: no cover - depends on the build machine
    _puma_rk4 = None

Vector = tuple[float, ...]
Matrix = tuple[tuple[float, ...], ...]
Dynamics = Callable[[float, Sequence[float], Sequence[float]], Vector]
# step(x, u, period, substeps) -> state at the end of the period; see held_step_function.
HeldStep = Callable[[Sequence[float], Sequence[float], float, int], Vector]

STANDARD_GRAVITY = 9.81
HELD_STEP_IMPLEMENTATIONS = ("auto", "compiled", "python")


def compiled_step_available() -> bool:
    """Whether ``plant_sim._puma_rk4`` (the compiled held RK4 period) was built."""
    return _puma_rk4 is not None


@dataclass(frozen=True)
class PlantConditions:
    """Operating conditions that disturbances change at run time.

    Attributes
    ----------
    payload_kg : float
        Point mass at the end of the last link, kg.
    gravity_scale : float
        Multiplier on gravity (1.0 = 9.81 m/s^2), dimensionless.
    """

    payload_kg: float = 0.0
    gravity_scale: float = 1.0


class ArmModel(Protocol):
    """What the integrator, the simulator and the tools need of an arm.

    A model for another arm implements this; nothing outside the model assumes two joints.
    """

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names, in state order."""

    @property
    def n_joints(self) -> int:
        """Number of joints n; the state has 2n entries (positions, then velocities)."""

    def mass_matrix(self, q: Sequence[float], conditions: PlantConditions) -> Matrix:
        """Joint-space inertia M(q), shape (n, n), kg m^2."""

    def bias_torque(
        self, q: Sequence[float], qd: Sequence[float], conditions: PlantConditions
    ) -> Vector:
        """Coriolis, centripetal, gravity and friction torque, shape (n,), N m."""

    def forward_dynamics(
        self,
        q: Sequence[float],
        qd: Sequence[float],
        tau: Sequence[float],
        conditions: PlantConditions,
    ) -> Vector:
        """Joint accelerations qdd = M^-1 (tau - bias), shape (n,), rad/s^2."""


@dataclass(frozen=True)
class Puma560Params:
    """Constants of eq. 4.1 (kg m^2, N m, m, N m s/rad and N m)."""

    a1: float = 3.82
    a2: float = 2.12
    a3: float = 0.71
    a4: float = 81.82
    a5: float = 24.06
    l1: float = 0.432
    l2: float = 0.432
    v1: float = 1.0
    v2: float = 1.0
    v3: float = 0.5
    v4: float = 0.5
    gravity: float = STANDARD_GRAVITY


def _sign(value: float) -> float:
    if value > 0.0:
        return 1.0
    if value < 0.0:
        return -1.0
    return 0.0


class Puma560TwoLink:
    """Joints 2 and 3 of a PUMA 560 as a vertical two-link arm (thesis eq. 4.1).

    ``tau = M0 qdd + N0 + G0 + H + m_l J^T (J qdd + Jdot qd + g)``

    Parameters
    ----------
    params : Puma560Params, optional
        Model constants; the thesis's values by default.
    joint_names : sequence of str, optional
        Names of the two joints, default ``("shoulder", "elbow")``: the PUMA's joints 2
        and 3, the thesis's joints 1 and 2.
    """

    def __init__(
        self,
        params: Puma560Params | None = None,
        joint_names: Sequence[str] = ("shoulder", "elbow"),
    ) -> None:
        if len(joint_names) != 2:
            raise ValueError(f"the two-link PUMA model needs 2 joint names, got {joint_names!r}")
        self._p = params if params is not None else Puma560Params()
        self._names = tuple(joint_names)
        self._acceleration = _acceleration_function(self._p)

    @property
    def params(self) -> Puma560Params:
        return self._p

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self._names

    @property
    def n_joints(self) -> int:
        return 2

    def jacobian(self, q: Sequence[float]) -> Matrix:
        """Planar end-point Jacobian J(q), shape (2, 2), m/rad."""
        p = self._p
        s1, c1 = math.sin(q[0]), math.cos(q[0])
        s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
        return (
            (-p.l1 * s1 - p.l2 * s12, -p.l2 * s12),
            (p.l1 * c1 + p.l2 * c12, p.l2 * c12),
        )

    def jacobian_rate(self, q: Sequence[float], qd: Sequence[float]) -> Matrix:
        """Time derivative of the Jacobian, shape (2, 2), m/(rad s)."""
        p = self._p
        s1, c1 = math.sin(q[0]), math.cos(q[0])
        s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
        w12 = qd[0] + qd[1]
        return (
            (-p.l1 * qd[0] * c1 - p.l2 * w12 * c12, -p.l2 * w12 * c12),
            (-p.l1 * qd[0] * s1 - p.l2 * w12 * s12, -p.l2 * w12 * s12),
        )

    def mass_matrix(self, q: Sequence[float], conditions: PlantConditions) -> Matrix:
        p = self._p
        c2 = math.cos(q[1])
        jac = self.jacobian(q)
        m = conditions.payload_kg
        jtj11 = jac[0][0] ** 2 + jac[1][0] ** 2
        jtj12 = jac[0][0] * jac[0][1] + jac[1][0] * jac[1][1]
        jtj22 = jac[0][1] ** 2 + jac[1][1] ** 2
        m11 = p.a1 + p.a2 * c2 + m * jtj11
        m12 = p.a3 + 0.5 * p.a2 * c2 + m * jtj12
        m22 = p.a3 + m * jtj22
        return ((m11, m12), (m12, m22))

    def gravity_torque(self, q: Sequence[float], conditions: PlantConditions) -> Vector:
        """G0 + m_l J^T g with gravity scaled, shape (2,), N m."""
        p = self._p
        scale = conditions.gravity_scale
        c1 = math.cos(q[0])
        c12 = math.cos(q[0] + q[1])
        jac = self.jacobian(q)
        weight = conditions.payload_kg * p.gravity * scale
        return (
            scale * (p.a4 * c1 + p.a5 * c12) + weight * jac[1][0],
            scale * p.a5 * c12 + weight * jac[1][1],
        )

    def friction_torque(self, qd: Sequence[float]) -> Vector:
        """Viscous plus Coulomb friction H(qd), shape (2,), N m."""
        p = self._p
        return (
            p.v1 * qd[0] + p.v2 * _sign(qd[0]),
            p.v3 * qd[1] + p.v4 * _sign(qd[1]),
        )

    def velocity_torque(
        self, q: Sequence[float], qd: Sequence[float], conditions: PlantConditions
    ) -> Vector:
        """Coriolis and centripetal torque N0 + m_l J^T Jdot qd, shape (2,), N m."""
        p = self._p
        s2 = math.sin(q[1])
        n1 = -p.a2 * s2 * (qd[0] * qd[1] + 0.5 * qd[1] * qd[1])
        n2 = 0.5 * p.a2 * s2 * qd[0] * qd[0]
        m = conditions.payload_kg
        if m == 0.0:
            return (n1, n2)
        jac = self.jacobian(q)
        jd = self.jacobian_rate(q, qd)
        acc_x = jd[0][0] * qd[0] + jd[0][1] * qd[1]
        acc_y = jd[1][0] * qd[0] + jd[1][1] * qd[1]
        return (
            n1 + m * (jac[0][0] * acc_x + jac[1][0] * acc_y),
            n2 + m * (jac[0][1] * acc_x + jac[1][1] * acc_y),
        )

    def bias_torque(
        self, q: Sequence[float], qd: Sequence[float], conditions: PlantConditions
    ) -> Vector:
        vel = self.velocity_torque(q, qd, conditions)
        grav = self.gravity_torque(q, conditions)
        fric = self.friction_torque(qd)
        return (vel[0] + grav[0] + fric[0], vel[1] + grav[1] + fric[1])

    def forward_dynamics(
        self,
        q: Sequence[float],
        qd: Sequence[float],
        tau: Sequence[float],
        conditions: PlantConditions,
    ) -> Vector:
        return self._acceleration(q[0], q[1], qd[0], qd[1], tau[0], tau[1],
                                  conditions.payload_kg, conditions.gravity_scale)

    def derivative_function(self, conditions: PlantConditions) -> Dynamics:
        """Fast ``f(t, x, u)`` for ``x = (q1, q2, qd1, qd2)``: see ``arm_derivative``."""
        acceleration = self._acceleration
        payload = conditions.payload_kg
        scale = conditions.gravity_scale

        def derivative(_t: float, x: Sequence[float], u: Sequence[float]) -> Vector:
            w1 = x[2]
            w2 = x[3]
            qdd1, qdd2 = acceleration(x[0], x[1], w1, w2, u[0], u[1], payload, scale)
            return (w1, w2, qdd1, qdd2)

        return derivative

    def held_step_function(self, conditions: PlantConditions,
                           implementation: str = "auto") -> HeldStep:
        """Fused ``step(x, u, period, substeps)``: one control period with ``u`` held.

        ``step`` returns exactly what
        ``integrate_held(self.derivative_function(conditions), t, x, u, period, substeps)``
        returns, bit for bit, at any ``t`` (the dynamics are time-invariant within a
        period): it performs the same floating-point operations in the same order, on
        scalar locals instead of lists and tuples, and calls the fused acceleration
        directly. The compiled step (``plant_sim/_puma_rk4.c``) is the same operations in
        C, about 20 times faster, with the same results and the same exceptions.

        Parameters
        ----------
        conditions : PlantConditions
            Payload and gravity scale, fixed for every call of the returned ``step``.
        implementation : {"auto", "compiled", "python"}
            ``auto`` takes the compiled step where it was built, else the Python one;
            ``compiled`` raises ``RuntimeError`` where it was not built.

        Returns
        -------
        callable
            ``step(x, u, period, substeps) -> tuple`` with ``x = (q1, q2, qd1, qd2)``
            (rad, rad/s), ``u = (tau1, tau2)`` held (N m), ``period`` in s (> 0) and
            ``substeps`` (>= 1) equal RK4 steps; returns the state at the period's end.
            Raises ``ValueError`` for a bad ``period`` or ``substeps``, as
            ``integrate_held`` does.
        """
        if implementation not in HELD_STEP_IMPLEMENTATIONS:
            raise ValueError(f"implementation must be one of {HELD_STEP_IMPLEMENTATIONS}, "
                             f"got {implementation!r}")
        if implementation == "compiled" and _puma_rk4 is None:
            raise RuntimeError("plant_sim._puma_rk4 was not built (no C compiler at install "
                               "time?): use implementation='python'")
        if implementation != "python" and _puma_rk4 is not None:
            return self._compiled_held_step(conditions)
        return self._python_held_step(conditions)

    def _compiled_held_step(self, conditions: PlantConditions) -> HeldStep:
        p = self._p
        constants = (-p.l1, -p.l2, p.l1, p.l2, p.a1, p.a2, 0.5 * p.a2, -p.a2, p.a3, p.a4,
                     p.a5, p.v1, p.v2, p.v3, p.v4, p.gravity, float(conditions.payload_kg),
                     float(conditions.gravity_scale))
        held_step = _puma_rk4.held_step

        def step(x: Sequence[float], u: Sequence[float], period: float,
                 substeps: int) -> Vector:
            _check_period(period, substeps)
            return held_step(constants, x, u, period, substeps)

        return step

    def _python_held_step(self, conditions: PlantConditions) -> HeldStep:
        acceleration = self._acceleration
        m = conditions.payload_kg
        s = conditions.gravity_scale

        def step(x: Sequence[float], u: Sequence[float], period: float,
                 substeps: int) -> Vector:
            _check_period(period, substeps)
            h = period / substeps
            half = 0.5 * h
            sixth = h / 6.0
            tau1 = u[0]
            tau2 = u[1]
            q1, q2, w1, w2 = x
            # Each line mirrors rk4_step's ``xi + half * ki`` (``xi + h * ki`` for the
            # last stage) and ``xi + sixth * (a + 2.0 * b + 2.0 * c + d)``; for the
            # positions ki is the velocity of the stage state.
            for _ in range(substeps):
                a1, b1 = acceleration(q1, q2, w1, w2, tau1, tau2, m, s)
                w1b = w1 + half * a1
                w2b = w2 + half * b1
                a2, b2 = acceleration(q1 + half * w1, q2 + half * w2, w1b, w2b,
                                      tau1, tau2, m, s)
                w1c = w1 + half * a2
                w2c = w2 + half * b2
                a3, b3 = acceleration(q1 + half * w1b, q2 + half * w2b, w1c, w2c,
                                      tau1, tau2, m, s)
                w1d = w1 + h * a3
                w2d = w2 + h * b3
                a4, b4 = acceleration(q1 + h * w1c, q2 + h * w2c, w1d, w2d,
                                      tau1, tau2, m, s)
                q1 = q1 + sixth * (w1 + 2.0 * w1b + 2.0 * w1c + w1d)
                q2 = q2 + sixth * (w2 + 2.0 * w2b + 2.0 * w2c + w2d)
                w1 = w1 + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
                w2 = w2 + sixth * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
            return (q1, q2, w1, w2)

        return step

    def potential_energy(self, q: Sequence[float], conditions: PlantConditions) -> float:
        """Potential energy whose gradient is ``gravity_torque``, J (zero at q = 0 height)."""
        p = self._p
        scale = conditions.gravity_scale
        s1 = math.sin(q[0])
        s12 = math.sin(q[0] + q[1])
        payload_height = p.l1 * s1 + p.l2 * s12
        return scale * (
            p.a4 * s1 + p.a5 * s12 + conditions.payload_kg * p.gravity * payload_height
        )

    def kinetic_energy(
        self, q: Sequence[float], qd: Sequence[float], conditions: PlantConditions
    ) -> float:
        """Kinetic energy 0.5 qd^T M(q) qd, J."""
        (m11, m12), (_, m22) = self.mass_matrix(q, conditions)
        return 0.5 * (m11 * qd[0] ** 2 + 2.0 * m12 * qd[0] * qd[1] + m22 * qd[1] ** 2)


def _check_period(period: float, substeps: int) -> None:
    """What ``integrate_held`` refuses, with its messages."""
    if substeps < 1:
        raise ValueError(f"substeps must be >= 1, got {substeps}")
    if not period > 0.0:
        raise ValueError(f"period must be > 0 s, got {period}")


def _acceleration_function(p: Puma560Params) -> Callable[..., Vector]:
    """``qdd(q1, q2, qd1, qd2, tau1, tau2, payload_kg, gravity_scale)`` of eq. 4.1.

    The RK4 loop calls this 16 times per control period, so it fuses ``mass_matrix`` and
    ``bias_torque``: the constants are closure variables, one set of sines and cosines,
    no tuples in between. Every expression repeats those methods' operations in the same
    order, so the result is bit-identical to ``M^-1 (tau - bias)`` built from them
    (test_dynamics.py checks it).
    """
    neg_l1, neg_l2, l1, l2 = -p.l1, -p.l2, p.l1, p.l2
    a1, a3, a4, a5 = p.a1, p.a3, p.a4, p.a5
    a2, half_a2, neg_a2 = p.a2, 0.5 * p.a2, -p.a2
    v1, v2, v3, v4, gravity = p.v1, p.v2, p.v3, p.v4, p.gravity
    sin, cos = math.sin, math.cos

    def acceleration(q1: float, q2: float, w1: float, w2: float, tau1: float, tau2: float,
                     m: float, scale: float) -> Vector:
        s1, c1 = sin(q1), cos(q1)
        s12, c12 = sin(q1 + q2), cos(q1 + q2)
        s2, c2 = sin(q2), cos(q2)
        j11 = neg_l1 * s1 - l2 * s12
        j12 = neg_l2 * s12
        j21 = l1 * c1 + l2 * c12
        j22 = l2 * c12
        m11 = a1 + a2 * c2 + m * (j11 ** 2 + j21 ** 2)
        m12 = a3 + half_a2 * c2 + m * (j11 * j12 + j21 * j22)
        m22 = a3 + m * (j12 ** 2 + j22 ** 2)
        vel1 = neg_a2 * s2 * (w1 * w2 + 0.5 * w2 * w2)
        vel2 = half_a2 * s2 * w1 * w1
        if m != 0.0:
            w12 = w1 + w2
            acc_x = (neg_l1 * w1 * c1 - l2 * w12 * c12) * w1 + (neg_l2 * w12 * c12) * w2
            acc_y = (neg_l1 * w1 * s1 - l2 * w12 * s12) * w1 + (neg_l2 * w12 * s12) * w2
            vel1 = vel1 + m * (j11 * acc_x + j21 * acc_y)
            vel2 = vel2 + m * (j12 * acc_x + j22 * acc_y)
        weight = m * gravity * scale
        grav1 = scale * (a4 * c1 + a5 * c12) + weight * j21
        grav2 = scale * a5 * c12 + weight * j22
        fric1 = v1 * w1 + v2 * (1.0 if w1 > 0.0 else -1.0 if w1 < 0.0 else 0.0)
        fric2 = v3 * w2 + v4 * (1.0 if w2 > 0.0 else -1.0 if w2 < 0.0 else 0.0)
        rhs1 = tau1 - (vel1 + grav1 + fric1)
        rhs2 = tau2 - (vel2 + grav2 + fric2)
        det = m11 * m22 - m12 * m12
        return ((m22 * rhs1 - m12 * rhs2) / det, (m11 * rhs2 - m12 * rhs1) / det)

    return acceleration


def arm_derivative(
    model: ArmModel, conditions: PlantConditions
) -> Dynamics:
    """Return the state derivative ``f(t, x, u)`` of ``model`` under ``conditions``.

    The state is ``x = (q_1..q_n, qd_1..qd_n)``; ``u`` is the joint torque, shape (n,).
    A model may offer a faster equivalent as ``derivative_function(conditions)``; any
    other ``ArmModel`` gets the generic one built on ``forward_dynamics``.
    """
    fast = getattr(model, "derivative_function", None)
    if fast is not None:
        return fast(conditions)
    n = model.n_joints

    def derivative(_t: float, x: Sequence[float], u: Sequence[float]) -> Vector:
        q = x[:n]
        qd = x[n:]
        return tuple(qd) + tuple(model.forward_dynamics(q, qd, u, conditions))

    return derivative
