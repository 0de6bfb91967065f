"""The thesis's adaptive joint law (eqs. 3.19, 3.28; chapter 5) against hand computations.

The independent answer is ``history_gains`` below: it recomputes every gain from the
whole input history as an explicit sum (rectangle rule with or without the current
sample, or trapezoid), instead of the law's running integrals.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from adaptive_joint_ctrl.core.law import (
    INTEGRATION_RULES,
    AdaptiveJointLaw,
    AdaptiveLawConfig,
    GainShaping,
    InertiaEstimate,
    JointSample,
)
from plant_sim.model import PlantConditions, Puma560TwoLink

DT = 1e-3


@pytest.fixture
def law_class():
    """The law under test (one source of truth: core/law.py)."""
    return AdaptiveJointLaw

# (e rad, edot rad/s, reference acceleration rad/s^2) for a few steps.
INPUTS = [(1e-4, 2e-3, 3.0), (-2e-4, 5e-3, 2.5), (3e-4, -1e-3, -1.0), (0.0, 4e-3, 0.5)]


def history_gains(cfg: AdaptiveLawConfig, inputs, dt: float, inertia: float = 1.0):
    """(effort, r, k_i, k_p, k_d, k_f) after the last of ``inputs``, from explicit sums."""
    integrands = []
    for e, edot, acc in inputs:
        mr = inertia * (cfg.p2 * e + cfg.p3 * edot)
        integrands.append(np.array([mr, mr * e, mr * edot, mr * acc]))
    g = np.array(integrands)
    if cfg.integration == "euler_backward":
        integral = dt * g.sum(axis=0)
    elif cfg.integration == "euler_forward":
        integral = dt * g[:-1].sum(axis=0)
    else:
        # Trapezoids between consecutive samples; the first pairs g_0 with the zero
        # integrand of the arm at rest before the start: dt (sum g - g_last / 2).
        integral = dt * (g.sum(axis=0) - 0.5 * g[-1])
    e, edot, acc = inputs[-1]
    r = cfg.p2 * e + cfg.p3 * edot
    m = inertia
    k_i = cfg.c0 * integral[0] + (cfg.k0 * abs(r) * m * r if cfg.accelerator_ki else 0.0)
    k_p = cfg.c1 * integral[1] + cfg.f1(r) * m * r * e
    k_d = cfg.c2 * integral[2] + cfg.f2(r) * m * r * edot
    k_f = cfg.c3 * integral[3] + (cfg.f3(r) * m * r * acc if cfg.accelerator_kf else 0.0)
    effort = k_i + k_p * e + k_d * edot + k_f * acc
    return np.array([effort, r, k_i, k_p, k_d, k_f])


def run(law: AdaptiveJointLaw, inputs, dt: float = DT, inertia: float = 1.0):
    """Feed ``inputs``; return the outputs' (effort, r, k_i, k_p, k_d, k_f) per step."""
    rows = []
    for e, edot, acc in inputs:
        out = law.update(e, edot, acc, dt, inertia)
        rows.append([out.effort, out.r, out.k_i, out.k_p, out.k_d, out.k_f])
    return np.array(rows)


def test_first_step_by_hand_euler_backward(law_class):
    """Thesis joint 1 values, e = 1e-4 rad, edot = 2e-3 rad/s, a_r = 3 rad/s^2, dt = 1 ms:
    r = 8000 e + 800 edot = 2.4; K_i = 10 (1e-3 * 2.4) + 0.02 * 2.4 * 2.4 = 0.1392;
    K_p = 10 * 1e-3 * 2.4 * 1e-4 = 2.4e-6; K_d = 10 * 1e-3 * 2.4 * 2e-3 = 4.8e-5;
    K_f = 1e-3 * 2.4 * 3 + 0.02 * 2.4 * 3 = 0.1512."""
    out = law_class(AdaptiveLawConfig(integration="euler_backward")).update(1e-4, 2e-3, 3.0,
                                                                          DT)
    assert_allclose([out.r, out.k_i, out.k_p, out.k_d, out.k_f],
                    [2.4, 0.1392, 2.4e-6, 4.8e-5, 0.1512], rtol=1e-12)
    expected_effort = 0.1392 + 2.4e-6 * 1e-4 + 4.8e-5 * 2e-3 + 0.1512 * 3.0
    assert_allclose(out.effort, expected_effort, rtol=1e-12)
    assert out.saturated is False


def test_first_step_by_hand_euler_forward_and_trapezoidal(law_class):
    """Forward Euler: the first step's integrals are still zero, only the proportional
    (accelerator) terms act. Trapezoid: half of the backward rectangle."""
    fwd = law_class(AdaptiveLawConfig(integration="euler_forward"))
    out = fwd.update(1e-4, 2e-3, 3.0, DT)
    assert_allclose([out.k_i, out.k_p, out.k_d, out.k_f],
                    [0.02 * 2.4 * 2.4, 0.0, 0.0, 0.02 * 2.4 * 3.0], rtol=1e-12)
    trap = law_class(AdaptiveLawConfig(integration="trapezoidal"))
    out = trap.update(1e-4, 2e-3, 3.0, DT)
    assert_allclose([out.k_i, out.k_p, out.k_d, out.k_f],
                    [10 * 0.5e-3 * 2.4 + 0.1152, 10 * 0.5e-3 * 2.4e-4,
                     10 * 0.5e-3 * 4.8e-3, 0.5e-3 * 7.2 + 0.144], rtol=1e-12)


def test_second_step_by_hand_all_rules(law_class):
    """Step 2 with e = -2e-4, edot = 5e-3, a_r = 2.5: r = -1.6 + 4 = 2.4 again, so the
    int r part of K_i after two steps is 10 dt (2.4 + 2.4) (backward), 10 dt 2.4 (forward:
    the current sample is not in yet) and 10 dt (2.4 / 2 + (2.4 + 2.4) / 2) (trapezoid,
    the first trapezoid starting from the zero integrand at rest)."""
    k0_term = 0.02 * 2.4 * 2.4
    expected_k_i = {
        "euler_backward": 10 * DT * (2.4 + 2.4) + k0_term,
        "euler_forward": 10 * DT * 2.4 + k0_term,
        "trapezoidal": 10 * DT * (0.5 * 2.4 + 0.5 * (2.4 + 2.4)) + k0_term,
    }
    for rule, k_i in expected_k_i.items():
        law = law_class(AdaptiveLawConfig(integration=rule))
        law.update(*INPUTS[0], DT)
        out = law.update(*INPUTS[1], DT)
        assert_allclose(out.r, 2.4, rtol=1e-12)
        assert_allclose(out.k_i, k_i, rtol=1e-12, err_msg=rule)


@pytest.mark.parametrize("rule", INTEGRATION_RULES)
def test_every_step_matches_explicit_sums(rule, law_class):
    cfg = AdaptiveLawConfig(integration=rule, f1=GainShaping("abs_r", 0.3),
                            f2=GainShaping("constant", 0.1))
    law = law_class(cfg)
    got = run(law, INPUTS)
    for k in range(len(INPUTS)):
        assert_allclose(got[k], history_gains(cfg, INPUTS[: k + 1], DT), rtol=1e-12,
                        atol=1e-15, err_msg=f"{rule} step {k}")


@pytest.mark.parametrize("rule", INTEGRATION_RULES)
def test_gains_stay_zero_at_zero_error(rule, law_class):
    law = law_class(AdaptiveLawConfig(integration=rule))
    for acc in (0.0, 0.0, 7.0, -3.0):  # reference acceleration does not matter when r = 0
        out = law.update(0.0, 0.0, acc, DT)
        assert_allclose([out.effort, out.r, out.k_i, out.k_p, out.k_d, out.k_f], 0.0,
                        atol=0.0)
    assert law.integrals == (0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("term, config, expected", [
    # Each term alone, positive error: the effort must push theta towards theta_r (> 0).
    ("int r", dict(c0=10.0), 10.0 * DT * 8000 * 1e-3),
    ("k0 |r| r", dict(k0=0.02), 0.02 * 8.0 * 8.0),
    ("int r e", dict(c1=10.0), 10.0 * DT * 8.0 * 1e-3 * 1e-3),
    ("f1 r e", dict(f1=GainShaping("constant", 2.0)), 2.0 * 8.0 * 1e-3 * 1e-3),
])
def test_each_term_alone_sign_and_magnitude(term, config, expected, law_class):
    zero = dict(c0=0.0, c1=0.0, c2=0.0, c3=0.0, k0=0.0, f3=GainShaping("constant", 0.0))
    zero.update(config)
    # Backward Euler: the first sample's own increment is the integral terms' value.
    cfg = AdaptiveLawConfig(p3=0.0, integration="euler_backward", **zero)
    out = law_class(cfg).update(1e-3, 0.0, 0.0, DT)
    assert out.effort > 0.0, term
    assert_allclose(out.effort, expected, rtol=1e-12, err_msg=term)
    # Every term is odd in e (K_p e = c1 dt p2 e^3 ...): the sign follows the error.
    negative = law_class(cfg).update(-1e-3, 0.0, 0.0, DT)
    assert_allclose(negative.effort, -expected, rtol=1e-12, err_msg=term)


def test_feedforward_and_damping_terms_by_hand(law_class):
    """K_f a_r with r from edot only: r = 800 * 1e-3 = 0.8, a_r = 2:
    K_f = 1 * dt * 0.8 * 2 + 0.02 * 0.8 * 2 = 0.0336; K_d = 10 dt 0.8 * 1e-3 = 8e-6."""
    cfg = AdaptiveLawConfig(c0=0.0, k0=0.0, c1=0.0, integration="euler_backward")
    out = law_class(cfg).update(0.0, 1e-3, 2.0, DT)
    assert_allclose([out.k_f, out.k_d], [0.0336, 8e-6], rtol=1e-12)
    assert_allclose(out.effort, 0.0336 * 2.0 + 8e-6 * 1e-3, rtol=1e-12)


def test_accelerator_switches(law_class):
    base = law_class().update(1e-4, 2e-3, 3.0, DT)
    no_ki = law_class(AdaptiveLawConfig(accelerator_ki=False)).update(1e-4, 2e-3,
                                                                             3.0, DT)
    no_kf = law_class(AdaptiveLawConfig(accelerator_kf=False)).update(1e-4, 2e-3,
                                                                             3.0, DT)
    assert_allclose(base.k_i - no_ki.k_i, 0.02 * 2.4 * 2.4, rtol=1e-12)
    assert_allclose([no_ki.k_p, no_ki.k_d, no_ki.k_f], [base.k_p, base.k_d, base.k_f])
    assert_allclose(base.k_f - no_kf.k_f, 0.02 * 2.4 * 3.0, rtol=1e-12)
    assert_allclose([no_kf.k_i, no_kf.k_p, no_kf.k_d], [base.k_i, base.k_p, base.k_d])


def test_gain_shaping_kinds(law_class):
    r = -2.5
    assert GainShaping("constant", 0.3)(r) == 0.3
    assert_allclose(GainShaping("abs_r", 0.3)(r), 0.75)
    cfg_const = AdaptiveLawConfig(f3=GainShaping("constant", 0.02))
    cfg_abs = AdaptiveLawConfig(f3=GainShaping("abs_r", 0.02))
    a = law_class(cfg_const).update(1e-4, 2e-3, 3.0, DT)
    b = law_class(cfg_abs).update(1e-4, 2e-3, 3.0, DT)
    # Proportional K_f term: 0.02 r a versus 0.02 |r| r a, with r = 2.4.
    assert_allclose(b.k_f - a.k_f, 0.02 * 2.4 * 3.0 * (2.4 - 1.0), rtol=1e-12)


def test_effort_limit_clamps_and_flags(law_class):
    free = law_class().update(1e-2, 0.0, 0.0, DT)
    assert free.effort > 50.0
    limited = law_class(AdaptiveLawConfig(effort_limit=50.0))
    out = limited.update(1e-2, 0.0, 0.0, DT)
    assert out.effort == 50.0 and out.saturated
    assert_allclose([out.k_i, out.k_p], [free.k_i, free.k_p])  # gains are not clamped
    out = law_class(AdaptiveLawConfig(effort_limit=50.0)).update(-1e-2, 0.0, 0.0, DT)
    assert out.effort == -50.0 and out.saturated
    small = law_class(AdaptiveLawConfig(effort_limit=50.0)).update(1e-5, 0.0, 0.0, DT)
    assert not small.saturated and 0.0 < small.effort < 50.0


@pytest.mark.parametrize("rule", INTEGRATION_RULES)
def test_inertia_scales_every_term(rule, law_class):
    """Chapter 5: every integral and proportional term is multiplied by m_hat."""
    cfg = AdaptiveLawConfig(integration=rule, f1=GainShaping("abs_r", 0.3),
                            f2=GainShaping("constant", 0.1))
    unit = run(law_class(cfg), INPUTS)
    scaled = run(law_class(cfg), INPUTS, inertia=2.5)
    assert_allclose(scaled[:, 1], unit[:, 1])  # r does not change
    assert_allclose(scaled[:, [0, 2, 3, 4, 5]], 2.5 * unit[:, [0, 2, 3, 4, 5]], rtol=1e-12,
                    atol=1e-15)
    assert_allclose(scaled[-1], history_gains(cfg, INPUTS, DT, inertia=2.5), rtol=1e-12)


@pytest.mark.parametrize("rule", INTEGRATION_RULES)
def test_reset_returns_to_zero(rule, law_class):
    law = law_class(AdaptiveLawConfig(integration=rule))
    first = run(law, INPUTS)
    assert law.integrals != (0.0, 0.0, 0.0, 0.0)
    law.reset()
    assert law.integrals == (0.0, 0.0, 0.0, 0.0)
    out = law.update(0.0, 0.0, 0.0, DT)
    assert [out.k_i, out.k_p, out.k_d, out.k_f] == [0.0, 0.0, 0.0, 0.0]
    law.reset()
    assert_allclose(run(law, INPUTS), first, rtol=0.0, atol=0.0)


def test_compute_uses_joint_sample_errors(law_class):
    sample = JointSample(position=0.5, velocity=0.1, ref_position=0.5001,
                         ref_velocity=0.102, ref_acceleration=3.0, inertia=1.7)
    via_sample = law_class().compute(sample, DT)
    direct = law_class().update(0.5001 - 0.5, 0.102 - 0.1, 3.0, DT, 1.7)
    assert_allclose(tuple(via_sample[:6]), tuple(direct[:6]), rtol=1e-15)


def test_dt_enters_the_integrals(law_class):
    a = law_class(AdaptiveLawConfig(k0=0.0)).update(1e-3, 0.0, 0.0, 1e-3)
    b = law_class(AdaptiveLawConfig(k0=0.0)).update(1e-3, 0.0, 0.0, 2e-3)
    assert_allclose(b.k_i, 2.0 * a.k_i, rtol=1e-12)


@pytest.mark.parametrize("changes, message", [
    (dict(c0=-1.0), "c0"), (dict(c1=math.nan), "c1"), (dict(c2=math.inf), "c2"),
    (dict(c3=-1e-9), "c3"), (dict(k0=-0.1), "k0"), (dict(p3=-1.0), "p3"),
    (dict(p2=0.0), "p2"), (dict(p2=math.nan), "p2"),
    (dict(integration="runge_kutta"), "integration"),
    (dict(effort_limit=0.0), "effort_limit"), (dict(effort_limit=-5.0), "effort_limit"),
    (dict(effort_limit=math.nan), "effort_limit"),
])
def test_bad_configs_refused(changes, message):
    with pytest.raises(ValueError, match=message):
        AdaptiveLawConfig(**changes)
    with pytest.raises(ValueError, match=message):
        AdaptiveLawConfig().with_changes(**changes)


@pytest.mark.parametrize("kind, value", [("linear", 0.1), ("constant", -0.1),
                                         ("abs_r", math.nan)])
def test_bad_gain_shaping_refused(kind, value):
    with pytest.raises(ValueError):
        GainShaping(kind, value)


def test_inertia_estimate_equals_the_model_diagonal():
    """Eq. 5.1 is exactly the PUMA model's M11 and M22 (l1 = l2): an independent check."""
    model = Puma560TwoLink()
    p = model.params
    shoulder = InertiaEstimate.puma_shoulder(p.a1, p.a2, 10.0, p.l1, "elbow")
    elbow = InertiaEstimate.puma_elbow(p.a3, 10.0, p.l2)
    for q2 in np.linspace(-math.pi, math.pi, 13):
        m = model.mass_matrix((0.3, float(q2)), PlantConditions(payload_kg=10.0))
        assert_allclose([shoulder(float(q2)), elbow()], [m[0][0], m[1][1]], rtol=1e-13)
    # The scenario files' numbers for the 10 kg payload (ch5_*.yaml).
    assert_allclose([shoulder.constant, shoulder.cos_coefficient, elbow.constant],
                    [7.55248, 5.85248, 2.57624], rtol=1e-12)


def test_bad_inertia_estimates_refused():
    with pytest.raises(ValueError, match="coupled_joint"):
        InertiaEstimate(5.0, 1.0)
    with pytest.raises(ValueError, match="> 0"):
        InertiaEstimate(1.0, 2.0, "elbow")
    with pytest.raises(ValueError, match="> 0"):
        InertiaEstimate(0.0)


def _bits(out) -> list:
    """An output's values, floats by their bits (NaN equals NaN, -0.0 differs from 0.0)."""
    return [v.hex() if isinstance(v, float) else v for v in out]
