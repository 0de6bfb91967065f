"""The law registry (dotted parameter names) and the decentralized arm controller."""

from __future__ import annotations

import math

import pytest
from numpy.testing import assert_allclose

from adaptive_joint_ctrl.core.controllers import (
    DecentralizedController,
    build_joint_law,
    law_types,
)
from adaptive_joint_ctrl.core.law import (
    AdaptiveJointLaw,
    AdaptiveLawConfig,
    GainShaping,
    InertiaEstimate,
    adaptive_config_from_params,
    inertia_estimate_from_params,
    inertia_parameter_specs,
)
from adaptive_joint_ctrl.core.params import flatten_params
from adaptive_joint_ctrl.core.reference import ReferenceSample

DT = 1e-3
JOINTS = ("shoulder", "elbow")


def test_registry_lists_the_thesis_law_with_its_parameters():
    types = law_types()
    assert "thesis_adaptive" in types
    names = [spec.name for spec in types["thesis_adaptive"].parameters]
    assert len(names) == len(set(names))
    assert set(names) == {"p2", "p3", "c0", "c1", "c2", "c3", "k0", "f1.kind", "f1.value",
                          "f2.kind", "f2.value", "f3.kind", "f3.value", "accelerator_ki",
                          "accelerator_kf", "integration", "effort_limit"}


def test_parameter_defaults_are_the_config_defaults():
    """Every spec's default, fed back, must give the default config (0 = no effort limit)."""
    specs = law_types()["thesis_adaptive"].parameters
    from_specs = adaptive_config_from_params({spec.name: spec.default for spec in specs})
    assert from_specs == AdaptiveLawConfig()
    for spec in specs:
        if spec.min_value is not None:
            assert spec.min_value <= spec.default <= spec.max_value, spec.name
        if spec.choices:
            assert spec.default in spec.choices, spec.name


def test_nested_and_dotted_names_build_the_same_law():
    nested = {"p2": 5000.0, "k0": 0.01, "f3": {"kind": "abs_r", "value": 0.03},
              "integration": "trapezoidal", "effort_limit": 80.0, "accelerator_kf": False}
    dotted = flatten_params(nested)
    assert dotted["f3.kind"] == "abs_r" and dotted["f3.value"] == 0.03
    a = build_joint_law("thesis_adaptive", nested)
    b = build_joint_law("thesis_adaptive", dotted)
    assert isinstance(a, AdaptiveJointLaw)
    expected = AdaptiveLawConfig(p2=5000.0, k0=0.01, f3=GainShaping("abs_r", 0.03),
                                 integration="trapezoidal", effort_limit=80.0,
                                 accelerator_kf=False)
    assert a.config == b.config == expected


def test_partial_shaping_keeps_the_other_field():
    cfg = adaptive_config_from_params({"f3.value": 0.005})
    assert cfg.f3 == GainShaping("constant", 0.005)
    cfg = adaptive_config_from_params({"f1": {"kind": "abs_r"}})
    assert cfg.f1 == GainShaping("abs_r", 0.0)


def test_effort_limit_zero_means_none():
    assert adaptive_config_from_params({"effort_limit": 0.0}).effort_limit is None
    assert adaptive_config_from_params({"effort_limit": 12.0}).effort_limit == 12.0


@pytest.mark.parametrize("params, message", [
    ({"p4": 1.0}, "unknown"),
    ({"f3": {"kind": "constant", "gain": 1.0}}, "unknown"),
    ({"f4.kind": "constant"}, "unknown"),
    ({"accelerator_ki": "yes"}, "accelerator_ki"),
    ({"accelerator_kf": 1}, "accelerator_kf"),
    ({"c0": -1.0}, "c0"),
    ({"k0": math.nan}, "k0"),
    ({"integration": "rk4"}, "integration"),
    ({"f2": {"kind": "quadratic"}}, "kind"),
    ({"effort_limit": -3.0}, "effort_limit"),
])
def test_bad_law_parameters_refused(params, message):
    with pytest.raises(ValueError, match=message):
        build_joint_law("thesis_adaptive", params)


def test_unknown_law_type_refused():
    with pytest.raises(ValueError, match="unknown controller type"):
        build_joint_law("pid_magic", {})


def test_inertia_estimate_from_params():
    assert inertia_estimate_from_params(None) is None
    assert inertia_estimate_from_params({"constant": 0.0}) is None
    nested = inertia_estimate_from_params(
        {"constant": 7.55248, "cos_coefficient": 5.85248, "coupled_joint": "elbow"})
    dotted = inertia_estimate_from_params(
        {"inertia_estimate.constant": 7.55248, "inertia_estimate.cos_coefficient": 5.85248,
         "inertia_estimate.coupled_joint": "elbow"})
    assert nested == dotted == InertiaEstimate(7.55248, 5.85248, "elbow")
    assert inertia_estimate_from_params({"constant": 2.5}) == InertiaEstimate(2.5)
    specs = {spec.name for spec in inertia_parameter_specs()}
    assert specs == {"inertia_estimate.constant", "inertia_estimate.cos_coefficient",
                     "inertia_estimate.coupled_joint"}
    with pytest.raises(ValueError, match="unknown"):
        inertia_estimate_from_params({"constant": 1.0, "sin_coefficient": 1.0})


def refs(e1: float, e2: float, acc: float = 0.0) -> list[ReferenceSample]:
    """References ahead of q = (0, 0) by e1 and e2."""
    return [ReferenceSample(e1, 0.0, acc), ReferenceSample(e2, 0.0, acc)]


def test_decentralized_joints_are_independent():
    """Each joint's effort depends on its own error only, and equals a lone law's."""
    laws = {n: AdaptiveJointLaw() for n in JOINTS}
    ctrl = DecentralizedController(JOINTS, laws)
    lone = AdaptiveJointLaw()
    for k, e2 in enumerate((1e-3, -2e-3, 5e-4)):
        out = ctrl.compute(k * DT, (0.0, 0.0), (0.0, 0.0), refs(0.0, e2), DT)
        assert [out[0].effort, out[0].k_i] == [0.0, 0.0]
        expected = lone.update(e2, 0.0, 0.0, DT)
        assert_allclose(out[1].effort, expected.effort, rtol=1e-15)


def test_inertia_estimate_uses_the_previous_sample_of_the_coupled_joint():
    """Eq. 5.1: m11_hat from the elbow angle of the previous step (the current one at the
    first step); joint 2's constant estimate needs no other joint."""
    shoulder_est = InertiaEstimate(7.0, 5.0, "elbow")
    ctrl = DecentralizedController(
        JOINTS, {n: AdaptiveJointLaw() for n in JOINTS},
        {"shoulder": shoulder_est, "elbow": InertiaEstimate(2.5)})
    shoulder_ref, elbow_ref = AdaptiveJointLaw(), AdaptiveJointLaw()
    elbow_angles = [0.3, 1.1, -0.4]
    previous = elbow_angles[0]
    for k, q2 in enumerate(elbow_angles):
        q = (0.0, q2)
        out = ctrl.compute(k * DT, q, (0.0, 0.0), refs(1e-3, q2 + 1e-3), DT)
        exp1 = shoulder_ref.update(1e-3, 0.0, 0.0, DT, 7.0 + 5.0 * math.cos(previous))
        exp2 = elbow_ref.update(1e-3, 0.0, 0.0, DT, 2.5)
        assert_allclose([out[0].effort, out[1].effort], [exp1.effort, exp2.effort],
                        rtol=1e-9, err_msg=f"step {k}")  # (q2 + 1e-3) - q2 rounds
        previous = q2
    ctrl.reset()
    shoulder_ref.reset()
    out = ctrl.compute(0.0, (0.0, 0.9), (0.0, 0.0), refs(1e-3, 0.9), DT)
    exp = shoulder_ref.update(1e-3, 0.0, 0.0, DT, 7.0 + 5.0 * math.cos(0.9))
    assert_allclose(out[0].effort, exp.effort, rtol=1e-13)


def test_reset_zeroes_every_joint():
    ctrl = DecentralizedController(JOINTS, {n: AdaptiveJointLaw() for n in JOINTS})
    for k in range(5):
        ctrl.compute(k * DT, (0.0, 0.0), (0.0, 0.0), refs(1e-3, -1e-3), DT)
    ctrl.reset()
    assert all(law.integrals == (0.0, 0.0, 0.0, 0.0) for law in ctrl.laws)


def test_controller_refuses_missing_laws_and_unknown_couplings():
    with pytest.raises(ValueError, match="no law"):
        DecentralizedController(JOINTS, {"shoulder": AdaptiveJointLaw()})
    with pytest.raises(ValueError, match="unknown joint"):
        DecentralizedController(JOINTS, {n: AdaptiveJointLaw() for n in JOINTS},
                                {"shoulder": InertiaEstimate(7.0, 5.0, "wrist")})
