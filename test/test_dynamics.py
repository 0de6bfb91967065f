"""The two-link PUMA 560 model (thesis eq. 4.1) against facts of rigid-body dynamics.

Each check uses an answer computed independently of the model's own formulas: finite
differences of M and of the potential energy, the closed-form planar two-link inertia,
energy conservation under RK4, and the identity that the Coriolis/centripetal torque is
built from the Christoffel symbols of M.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from plant_sim.integrator import integrate_held
from plant_sim.model import (
    PlantConditions,
    Puma560Params,
    Puma560TwoLink,
    arm_derivative,
    compiled_step_available,
)

FD_STEP = 1e-6
N_RANDOM = 50
# Both held steps: the compiled one only where setup.py could build it (a C compiler).
IMPLEMENTATIONS = [
    "python",
    pytest.param("compiled", marks=pytest.mark.skipif(
        not compiled_step_available(), reason="plant_sim._puma_rk4 was not built")),
]


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261214)


def random_states(rng: np.random.Generator, n: int = N_RANDOM):
    """Random poses (rad), velocities (rad/s) and operating conditions."""
    for _ in range(n):
        q = rng.uniform(-math.pi, math.pi, size=2)
        qd = rng.uniform(-3.0, 3.0, size=2)
        conditions = PlantConditions(payload_kg=float(rng.uniform(0.0, 20.0)),
                                     gravity_scale=float(rng.uniform(0.0, 2.0)))
        yield q, qd, conditions


def mass(model: Puma560TwoLink, q, conditions) -> np.ndarray:
    return np.array(model.mass_matrix(tuple(q), conditions))


def mass_partials(model: Puma560TwoLink, q, conditions) -> np.ndarray:
    """dM/dq_k by central differences, shape (k, i, j)."""
    partials = []
    for k in range(2):
        step = np.zeros(2)
        step[k] = FD_STEP
        partials.append((mass(model, q + step, conditions) - mass(model, q - step, conditions))
                        / (2.0 * FD_STEP))
    return np.array(partials)


def christoffel_coriolis(model: Puma560TwoLink, q, qd, conditions) -> np.ndarray:
    """C(q, qd) from the Christoffel symbols of the first kind of M, shape (2, 2)."""
    dm = mass_partials(model, q, conditions)  # dm[k, i, j] = dM_ij / dq_k
    coriolis = np.zeros((2, 2))
    for i in range(2):
        for j in range(2):
            coriolis[i, j] = sum(0.5 * (dm[k, i, j] + dm[j, i, k] - dm[i, j, k]) * qd[k]
                                 for k in range(2))
    return coriolis


def no_friction_model() -> Puma560TwoLink:
    return Puma560TwoLink(Puma560Params(v1=0.0, v2=0.0, v3=0.0, v4=0.0))


def test_mass_matrix_symmetric_positive_definite(rng):
    model = Puma560TwoLink()
    for q, _, conditions in random_states(rng):
        m = mass(model, q, conditions)
        assert_allclose(m, m.T, rtol=0.0, atol=0.0)
        assert np.all(np.linalg.eigvalsh(m) > 0.0), (q, conditions, m)


def test_mass_matrix_matches_closed_form_two_link_inertia(rng):
    """M = M0 + m_l J^T J with J^T J of a planar two-link arm written out by hand."""
    p = Puma560Params()
    model = Puma560TwoLink(p)
    for q, _, conditions in random_states(rng):
        c2 = math.cos(q[1])
        m_l = conditions.payload_kg
        expected = np.array([
            [p.a1 + p.a2 * c2 + m_l * (p.l1 ** 2 + p.l2 ** 2 + 2 * p.l1 * p.l2 * c2),
             p.a3 + 0.5 * p.a2 * c2 + m_l * (p.l2 ** 2 + p.l1 * p.l2 * c2)],
            [p.a3 + 0.5 * p.a2 * c2 + m_l * (p.l2 ** 2 + p.l1 * p.l2 * c2),
             p.a3 + m_l * p.l2 ** 2],
        ])
        assert_allclose(mass(model, q, conditions), expected, rtol=1e-13)


def test_velocity_torque_is_christoffel_term_of_mass_matrix(rng):
    """N0 + m_l J^T Jdot qd must equal C(q, qd) qd with C from the Christoffel symbols."""
    model = Puma560TwoLink()
    for q, qd, conditions in random_states(rng):
        expected = christoffel_coriolis(model, q, qd, conditions) @ qd
        actual = np.array(model.velocity_torque(tuple(q), tuple(qd), conditions))
        assert_allclose(actual, expected, rtol=1e-7, atol=1e-7)


def test_mdot_minus_2c_is_skew_symmetric(rng):
    model = Puma560TwoLink()
    for q, qd, conditions in random_states(rng):
        mdot = np.tensordot(qd, mass_partials(model, q, conditions), axes=1)
        skew = mdot - 2.0 * christoffel_coriolis(model, q, qd, conditions)
        assert_allclose(skew, -skew.T, atol=1e-7)
        # Along the motion with the model's own velocity torque C qd:
        # qd^T (Mdot - 2C) qd = qd^T Mdot qd - 2 qd^T N = 0.
        n_vel = np.array(model.velocity_torque(tuple(q), tuple(qd), conditions))
        power = qd @ mdot @ qd - 2.0 * qd @ n_vel
        assert abs(power) < 1e-6 * max(1.0, abs(qd @ mdot @ qd))


def test_gravity_torque_is_gradient_of_potential_energy(rng):
    model = Puma560TwoLink()
    for q, _, conditions in random_states(rng):
        gradient = np.zeros(2)
        for k in range(2):
            step = np.zeros(2)
            step[k] = FD_STEP
            gradient[k] = (model.potential_energy(tuple(q + step), conditions)
                           - model.potential_energy(tuple(q - step), conditions)) / (2 * FD_STEP)
        assert_allclose(model.gravity_torque(tuple(q), conditions), gradient,
                        rtol=1e-7, atol=1e-6)


def test_gravity_is_zero_at_the_start_pose_and_scales_linearly():
    """At q = (-pi/2, 0) the arm hangs straight down: no gravity torque (READING_NOTES)."""
    model = Puma560TwoLink()
    loaded = PlantConditions(payload_kg=10.0)
    assert_allclose(model.gravity_torque((-math.pi / 2, 0.0), loaded), (0.0, 0.0), atol=1e-12)
    # Horizontal arm, q = 0: G = (a4 + a5 + 2 m l g, a5 + m l g) by hand.
    p = model.params
    full = np.array([p.a4 + p.a5 + 10.0 * 9.81 * (p.l1 + p.l2), p.a5 + 10.0 * 9.81 * p.l2])
    assert_allclose(model.gravity_torque((0.0, 0.0), loaded), full, rtol=1e-13)
    half = PlantConditions(payload_kg=10.0, gravity_scale=0.5)
    assert_allclose(model.gravity_torque((0.0, 0.0), half), 0.5 * full, rtol=1e-13)


def test_forward_dynamics_inverts_inverse_dynamics(rng):
    model = Puma560TwoLink()
    for q, qd, conditions in random_states(rng):
        qdd = rng.uniform(-50.0, 50.0, size=2)
        tau = mass(model, q, conditions) @ qdd + np.array(
            model.bias_torque(tuple(q), tuple(qd), conditions))
        actual = model.forward_dynamics(tuple(q), tuple(qd), tuple(tau), conditions)
        assert_allclose(actual, qdd, rtol=1e-9, atol=1e-9)


def test_friction_is_viscous_plus_coulomb():
    model = Puma560TwoLink(Puma560Params(v1=1.5, v2=0.7, v3=0.3, v4=0.2))
    assert_allclose(model.friction_torque((2.0, -3.0)), (1.5 * 2.0 + 0.7, -0.3 * 3.0 - 0.2))
    assert_allclose(model.friction_torque((0.0, 0.0)), (0.0, 0.0))


@pytest.mark.parametrize("payload_kg", [0.0, 10.0])
def test_energy_conserved_without_friction_and_torque(payload_kg):
    model = no_friction_model()
    conditions = PlantConditions(payload_kg=payload_kg)
    f = arm_derivative(model, conditions)
    x = (0.3, -0.8, 2.0, -1.0)

    def energy(state) -> float:
        return (model.kinetic_energy(state[:2], state[2:], conditions)
                + model.potential_energy(state[:2], conditions))

    e0 = energy(x)
    energies = []
    for k in range(2000):  # 2 s of free swinging through large angles
        x = integrate_held(f, k * 1e-3, x, (0.0, 0.0), 1e-3, 4)
        energies.append(energy(x))
    swing = max(abs(model.potential_energy(x[:2], conditions)), abs(e0))
    assert max(abs(e - e0) for e in energies) < 1e-8 * swing


def test_friction_dissipates_energy():
    """A check that the conservation test can fail: with friction the energy must fall."""
    model = Puma560TwoLink()
    conditions = PlantConditions(payload_kg=10.0)
    f = arm_derivative(model, conditions)
    x = (0.3, -0.8, 2.0, -1.0)
    e0 = model.kinetic_energy(x[:2], x[2:], conditions) + model.potential_energy(x[:2],
                                                                                 conditions)
    for k in range(500):
        x = integrate_held(f, k * 1e-3, x, (0.0, 0.0), 1e-3, 4)
    e1 = model.kinetic_energy(x[:2], x[2:], conditions) + model.potential_energy(x[:2],
                                                                                 conditions)
    assert e1 < e0 - 1.0


def inertia_drop(q, payload_kg: float = 10.0) -> np.ndarray:
    """Relative fall of each diagonal inertia M_ii when the payload is dropped at ``q``."""
    model = Puma560TwoLink()
    loaded = np.diag(mass(model, np.asarray(q), PlantConditions(payload_kg)))
    empty = np.diag(mass(model, np.asarray(q), PlantConditions(0.0)))
    return (loaded - empty) / loaded


def test_payload_drop_inertia_change_at_the_drop_pose():
    """Thesis sec. 4, sim. 3: "the effective inertia changes abruptly about 55 % (joint 1)
    and 75 % (joint 2)". Definition: relative fall of the diagonal M_ii, at the pose of the
    drop (t = 1.5 s > p = 1 s, so q = (0, pi/2)).

    By hand: M11 = a1 + a2 c2 + 2 m l^2 (1 + c2), M22 = a3 + m l^2 with c2 = 0, l = 0.432,
    m = 10: M11 7.55248 -> 3.82 (-49.4 %), M22 2.57624 -> 0.71 (-72.4 %). Joint 2's figure
    is near the thesis's 75 %; joint 1's is 49 % rather than 55 % at this pose.
    """
    assert_allclose(inertia_drop((0.0, math.pi / 2)),
                    (1.86624 * 2 / 7.55248, 1.86624 / 2.57624), rtol=1e-12)
    drop = inertia_drop((0.0, math.pi / 2))
    assert abs(drop[1] - 0.75) < 0.05
    # Joint 1 at this pose is 6 points short of the thesis's figure (docs/core.md).
    assert 0.49 < drop[0] < 0.50


def test_payload_drop_inertia_change_closest_to_the_thesis_with_arm_stretched():
    """With the elbow straight (q2 = 0, the start pose) joint 1 falls 55.7 %, the thesis's
    "about 55 %"; joint 2's M22 does not depend on the pose (72.4 %)."""
    drop = inertia_drop((-math.pi / 2, 0.0))
    assert_allclose(drop, (7.46496 / 13.40496, 1.86624 / 2.57624), rtol=1e-12)
    assert abs(drop[0] - 0.55) < 0.01
    assert abs(drop[1] - 0.75) < 0.05


def test_model_refuses_wrong_number_of_joint_names():
    with pytest.raises(ValueError, match="2 joint names"):
        Puma560TwoLink(joint_names=("a", "b", "c"))


def test_fused_forward_dynamics_equals_its_parts(rng):
    """forward_dynamics is a fused fast path: it must agree bit for bit with the solve
    built from mass_matrix and bias_torque, with and without payload."""
    model = Puma560TwoLink()
    for q, qd, conditions in random_states(rng):
        for cond in (conditions, PlantConditions(0.0, conditions.gravity_scale)):
            tau = tuple(rng.uniform(-100.0, 100.0, size=2))
            q_t, qd_t = tuple(q), tuple(qd)
            m = np.array(model.mass_matrix(q_t, cond))
            rhs = np.array(tau) - np.array(model.bias_torque(q_t, qd_t, cond))
            det = m[0, 0] * m[1, 1] - m[0, 1] * m[0, 1]
            expected = ((m[1, 1] * rhs[0] - m[0, 1] * rhs[1]) / det,
                        (m[0, 0] * rhs[1] - m[0, 1] * rhs[0]) / det)
            assert_allclose(model.forward_dynamics(q_t, qd_t, tau, cond), expected,
                            rtol=1e-15, atol=0.0)


def random_held_cases(rng: np.random.Generator, n: int = 3000):
    """States, held torques, conditions, substeps and periods for the fused RK4 step.

    Every fourth case starts at rest on one or both joints (the Coulomb ``sgn 0`` branch),
    and payloads alternate between zero and nonzero.
    """
    for i in range(n):
        q = rng.uniform(-math.pi, math.pi, size=2)
        qd = rng.uniform(-30.0, 30.0, size=2)
        if i % 4 == 0:
            qd[:] = 0.0
        elif i % 4 == 1:
            qd[i % 2] = 0.0
        x = tuple(float(v) for v in (*q, *qd))
        u = tuple(float(v) for v in rng.uniform(-150.0, 150.0, size=2))
        payload = 0.0 if i % 2 else float(rng.uniform(0.1, 20.0))
        conditions = PlantConditions(payload_kg=payload,
                                     gravity_scale=float(rng.uniform(0.0, 2.0)))
        substeps = 1 + i % 6
        period = float(rng.choice([1e-4, 5e-4, 1e-3, 2e-3, 0.01, 0.02])) * float(
            rng.uniform(0.5, 1.5))
        yield x, u, conditions, substeps, period


@pytest.mark.parametrize("implementation", IMPLEMENTATIONS)
def test_fused_held_step_equals_generic_rk4_bit_for_bit(rng, implementation):
    """held_step_function must return exactly integrate_held on derivative_function (==,
    not allclose), for any start time t since the dynamics do not depend on it."""
    model = Puma560TwoLink()
    for x, u, conditions, substeps, period in random_held_cases(rng):
        fused = model.held_step_function(conditions, implementation)(x, u, period, substeps)
        generic = integrate_held(model.derivative_function(conditions),
                                 float(rng.uniform(0.0, 10.0)), x, u, period, substeps)
        assert type(fused) is tuple and len(fused) == 4
        assert fused == generic, (x, u, conditions, substeps, period)
        # Also through arm_derivative on a model that hides every fast path.
        hidden = _OnlyForwardDynamics(model)
        assert integrate_held(arm_derivative(hidden, conditions), 0.0, x, u, period,
                              substeps) == fused


@pytest.mark.parametrize("implementation", IMPLEMENTATIONS)
@pytest.mark.parametrize("substeps", [3, 4])
@pytest.mark.parametrize("payload_kg", [0.0, 10.0])
def test_fused_held_step_equals_generic_rk4_over_a_trajectory(payload_kg, substeps,
                                                              implementation):
    """Chained periods stay identical: no drift of a last bit through repeated steps."""
    model = Puma560TwoLink()
    conditions = PlantConditions(payload_kg=payload_kg, gravity_scale=0.5)
    step = model.held_step_function(conditions, implementation)
    f = model.derivative_function(conditions)
    x_fused = x_generic = (-math.pi / 2, 0.0, 0.0, 0.0)
    for k in range(1000):
        u = (40.0 * math.sin(7.0 * k * 1e-3), -25.0 * math.cos(3.0 * k * 1e-3))
        x_fused = step(x_fused, u, 1e-3, substeps)
        x_generic = integrate_held(f, k * 1e-3, x_generic, u, 1e-3, substeps)
        assert x_fused == x_generic, k


@pytest.mark.parametrize("implementation", IMPLEMENTATIONS)
@pytest.mark.parametrize("period, substeps", [(1e-3, 0), (1e-3, -1), (0.0, 4), (-1e-3, 4),
                                              (math.nan, 4)])
def test_fused_held_step_refuses_what_integrate_held_refuses(period, substeps,
                                                              implementation):
    model = Puma560TwoLink()
    step = model.held_step_function(PlantConditions(), implementation)
    f = model.derivative_function(PlantConditions())
    x, u = (0.1, 0.2, 0.3, 0.4), (1.0, 2.0)
    with pytest.raises(ValueError) as generic:
        integrate_held(f, 0.0, x, u, period, substeps)
    with pytest.raises(ValueError) as fused:
        step(x, u, period, substeps)
    assert str(fused.value) == str(generic.value)


def _outcome(step, x, u, period, substeps):
    """The state a held step returns, or the type of what it raised; NaN == NaN here."""
    try:
        return tuple("nan" if math.isnan(v) else v for v in step(x, u, period, substeps))
    except (ArithmeticError, ValueError) as error:
        return type(error)


@pytest.mark.skipif(not compiled_step_available(), reason="plant_sim._puma_rk4 was not built")
def test_compiled_held_step_equals_python_on_wide_and_diverging_states(rng):
    """The same doubles, or the same exception, far outside the arm's working range too:
    speeds up to 1e160 rad/s (products overflow to infinity, then an infinite angle makes
    math.sin raise ValueError, as in a diverging run), infinities and NaNs, and zero or
    tiny values (the special cases of float ** 2). Of these 3000 cases about 250 raise and
    250 end in NaN."""
    model = Puma560TwoLink()
    specials = [0.0, -0.0, 1.0, -1.0, 1e-200, 1e160, -1e160, math.inf, -math.inf, math.nan]
    for i in range(3000):
        x = rng.uniform(-4.0, 4.0, 4) * 10.0 ** rng.uniform(-3.0, 3.0, 4)
        if i % 3 == 0:
            x[i % 4] = specials[(i // 3) % len(specials)]
        x = tuple(float(v) for v in x)
        u = tuple(float(v) for v in rng.uniform(-1e3, 1e3, 2))
        conditions = PlantConditions(payload_kg=float(i % 2 * rng.uniform(0.0, 20.0)),
                                     gravity_scale=float(rng.uniform(-1.0, 2.0)))
        substeps, period = 1 + i % 5, float(rng.uniform(1e-5, 0.02))
        python = _outcome(model.held_step_function(conditions, "python"), x, u, period,
                          substeps)
        compiled = _outcome(model.held_step_function(conditions, "compiled"), x, u, period,
                            substeps)
        assert compiled == python, (x, u, conditions, substeps, period)


def test_held_step_implementation_choice(monkeypatch):
    model = Puma560TwoLink()
    with pytest.raises(ValueError, match="implementation"):
        model.held_step_function(PlantConditions(), "numba")
    monkeypatch.setattr("plant_sim.model._puma_rk4", None)
    assert not compiled_step_available()
    with pytest.raises(RuntimeError, match="not built"):
        model.held_step_function(PlantConditions(), "compiled")
    auto = model.held_step_function(PlantConditions())
    python = model.held_step_function(PlantConditions(), "python")
    x, u = (0.1, 0.2, 0.3, 0.4), (1.0, 2.0)
    assert auto(x, u, 1e-3, 4) == python(x, u, 1e-3, 4)


class _OnlyForwardDynamics:
    """The PUMA model seen as a plain ArmModel: no derivative_function, no fused step."""

    def __init__(self, model: Puma560TwoLink) -> None:
        self._model = model
        self.joint_names = model.joint_names
        self.n_joints = model.n_joints
        self.mass_matrix = model.mass_matrix
        self.bias_torque = model.bias_torque
        self.forward_dynamics = model.forward_dynamics
