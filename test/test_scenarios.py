"""Every scenario file, run offline, against what the thesis claims and our runs establish.

The runs are shared within this module (one simulation per scenario), so the whole file
costs about as much as ``adaptive-joint-sim --all``.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable

import numpy as np
import pytest
from numpy.testing import assert_allclose

from adaptive_joint_ctrl.core.law import AdaptiveJointLaw, AdaptiveLawConfig, GainShaping
from adaptive_joint_ctrl.core.scenario import list_scenarios, load_scenario, scenario_from_dict
from adaptive_joint_ctrl.core.simulation import SimulationResult, simulate
from adaptive_joint_ctrl.tools.reproduction_report import (
    replace_block,
    sampled_data_margin,
    velocity_gain,
)
from adaptive_joint_ctrl.tools.sim_cli import apply_overrides

RESULT_ARRAYS = ("t", "theta_r", "theta", "thetadot_r", "thetadot", "effort",
                 "applied_effort", "external_torque", "r", "k_i", "k_p", "k_d", "k_f")

THESIS_SCENARIOS = ("sim1_p1", "sim1_p3", "sim2_p1", "sim2_p3", "sim3_drop", "sim4_all",
                    "ch5_est_p1", "ch5_est_p3", "ch5_const_p05", "ch5_est_p05")


@pytest.fixture(scope="module")
def run() -> Callable[[str], SimulationResult]:
    """``run(name)``: the scenario's offline result, simulated once per module."""
    cache: dict[str, SimulationResult] = {}

    def get(name: str) -> SimulationResult:
        if name not in cache:
            cache[name] = simulate(load_scenario(name))
        return cache[name]
    return get


def sign_changes(values: np.ndarray) -> int:
    """How often ``values`` changes sign (exact zeros skipped)."""
    signs = np.sign(values[values != 0.0])
    return int(np.count_nonzero(np.diff(signs)))


def test_every_thesis_case_has_a_faithful_file():
    names = set(list_scenarios())
    assert set(THESIS_SCENARIOS) <= names
    for name in THESIS_SCENARIOS:
        scenario = load_scenario(name)
        assert scenario.thesis_figure, name
        assert scenario.timing.control_period_s == 0.001, name


# The six-joint scenarios have their own, shorter runs: test_puma6.py.
TWO_LINK_SCENARIOS = [n for n in list_scenarios()
                      if load_scenario(n).model_kind == "puma560_2link"]


@pytest.mark.parametrize("name", TWO_LINK_SCENARIOS)
def test_scenario_stays_finite_or_diverges_as_its_file_says(run, name):
    scenario = load_scenario(name)
    result = run(name)
    if scenario.expect_divergence:
        # The reason must be stated, and the run must really diverge (not just be slow).
        assert len(scenario.expect_divergence) > 40
        assert result.diverged_at_s is not None, f"{name} was expected to diverge"
        assert result.diverged_at_s < scenario.timing.duration_s
        return
    assert result.diverged_at_s is None, f"{name} diverged at {result.diverged_at_s} s"
    assert len(result.t) == scenario.timing.n_steps
    for attr in RESULT_ARRAYS:
        assert np.all(np.isfinite(getattr(result, attr))), (name, attr)
    # Every stable case ends at rest on the goal: the reference is held after t = p and
    # the integral terms remove the gravity error.
    goals = [ref.sample(scenario.timing.duration_s).position for ref in scenario.references]
    assert_allclose(result.theta_r[-1], goals, atol=1e-12)
    assert np.max(np.abs(result.error[-1])) < 1e-4, name


def test_sim1_p1_basically_coincides_with_the_reference(run):
    """The thesis: "the actual trajectory and the reference trajectory basically coincide".

    Bound: max |e| < 8 mrad (0.46 deg) on both joints, rms < 2.5 mrad, final < 5e-5 rad.
    The run gives max 3.9 mrad (shoulder) and 6.6 mrad (elbow), rms 1.0 and 1.8 mrad,
    final 1.6e-5 and 2e-6 rad (the shoulder dithers on its Coulomb friction at rest). On
    the thesis's figures (a 90 deg swing) 0.5 deg is about a line width, so the bound is
    the claim itself; it leaves 20 % margin over the elbow's 6.6 mrad for legitimate
    changes (euler_backward gives 6.52 mrad, a 0.25 ms period 6.57 mrad), while the run
    without the accelerator (13.2 and 9.1 mrad) or a law with a wrong sign (diverges)
    fails it.
    """
    result = run("sim1_p1")
    metrics = result.metrics()
    for joint, m in metrics.items():
        assert m.max_abs_error_rad < 8e-3, joint
        assert m.rms_error_rad < 2.5e-3, joint
        assert m.final_abs_error_rad < 5e-5, joint
    # An independent look at the same claim: e is what the columns say it is.
    assert_allclose(result.error, result.theta_r - result.theta, rtol=0, atol=0)


@pytest.mark.parametrize("period", ["p1", "p3"])
def test_accelerator_smooths_effort_and_error(run, period):
    """Simulation 2: without the accelerator, "torque ... and tracking error both oscillate
    before they settle down". Measured: effort total variation 7 to 16 % of sim 2's, max
    error 1.4x to 11x lower, and the error changes sign 2 to 3 times against 18 to 24."""
    with_acc = run(f"sim1_{period}")
    without = run(f"sim2_{period}")
    m_with, m_without = with_acc.metrics(), without.metrics()
    for j, joint in enumerate(with_acc.joint_names):
        assert (m_with[joint].effort_total_variation
                < 0.5 * m_without[joint].effort_total_variation), joint
        assert m_with[joint].max_abs_error_rad < 0.75 * m_without[joint].max_abs_error_rad
        assert sign_changes(with_acc.error[:, j]) * 2 < sign_changes(without.error[:, j])


def test_payload_drop_and_disturbances_are_rejected(run):
    """Simulations 3 and 4: robust to the drop, the halved gravity and the random torque.

    Before the first event, sim3/sim4 are sim1 exactly; afterwards the error stays within
    the 8 mrad bound of sim1 (measured after the events: sim3 2.5 / 0.17 mrad, sim4 2.6 /
    6.8 mrad, shoulder / elbow) and settles below 1e-4 rad.
    """
    base = run("sim1_p1")
    for name, first_event_s in (("sim3_drop", 1.5), ("sim4_all", 0.9)):
        result = run(name)
        before = result.t < first_event_s
        np.testing.assert_array_equal(result.theta[before], base.theta[before])
        after = ~before
        assert np.max(np.abs(result.error[after])) < 8e-3, name
        assert np.max(np.abs(result.error[-1])) < 1e-4, name


def test_same_seed_gives_identical_output(run):
    first = run("sim4_all")
    second = simulate(load_scenario("sim4_all"))
    for attr in RESULT_ARRAYS:
        np.testing.assert_array_equal(getattr(first, attr), getattr(second, attr), attr)
    assert first.event_times == second.event_times


def test_different_seed_gives_different_output(run):
    base_scenario = load_scenario("sim4_all")
    index = next(i for i, d in enumerate(base_scenario.raw["disturbances"])
                 if d["type"] == "random_torque")
    seed = base_scenario.raw["disturbances"][index]["seed"]
    other = scenario_from_dict(apply_overrides(dict(base_scenario.raw),
                                               {f"disturbances.{index}.seed": seed + 1}))
    first, second = run("sim4_all"), simulate(other)
    window = (first.t >= 0.9) & (first.t < 1.6)
    # Identical until the random torque starts, different once it is on.
    before = first.t < 0.9
    np.testing.assert_array_equal(first.theta[before], second.theta[before])
    assert np.all(first.external_torque[before] == 0.0)
    differs = first.external_torque[window] != second.external_torque[window]
    assert np.mean(differs) > 0.9
    assert np.all(np.abs(second.external_torque[window]) <= 10.0)
    assert not np.array_equal(first.theta[~before], second.theta[~before])
    assert math.isfinite(float(np.max(np.abs(second.error))))


def test_velocity_gain_by_hand():
    config = AdaptiveLawConfig(p3=800.0, k0=0.02, f3=GainShaping("constant", 0.02))
    # K_d + m p3 (2 k0 |r| + k3 a_r^2) = 5 + 2 * 800 * (2 * 0.02 * 10 + 0.02 * 3^2) = 933
    assert_allclose(velocity_gain(config, -10.0, 5.0, 3.0, 2.0), 933.0, rtol=1e-14)
    shaped = config.with_changes(f3=GainShaping("abs_r", 0.01))
    # the k|r| shaping doubles its slope: 5 + 1600 * (0.4 + 2 * 0.01 * 10 * 9) = 3525
    assert_allclose(velocity_gain(shaped, 10.0, 5.0, 3.0, 2.0), 3525.0, rtol=1e-14)
    bare = config.with_changes(accelerator_ki=False, accelerator_kf=False)
    assert velocity_gain(bare, 10.0, 5.0, 3.0, 2.0) == 5.0


def test_velocity_gain_is_the_laws_own_derivative():
    """Against the law itself: d tau / d edot by central differences, from a state with
    nonzero integrals, over a step so short that the integrals do not move."""
    law = AdaptiveJointLaw(AdaptiveLawConfig(k0=0.005, f3=GainShaping("constant", 0.005)))
    for k in range(50):
        law.update(1e-3 * math.sin(k), 2e-2 * math.cos(k), 5.0, 0.001, inertia=2.5)
    e, edot, acc, inertia, step = 2e-3, -1e-2, 7.0, 2.5, 1e-6
    outputs = [copy.deepcopy(law).update(e, edot + d, acc, 1e-12, inertia)
               for d in (-step, 0.0, step)]
    numeric = (outputs[2].effort - outputs[0].effort) / (2 * step)
    middle = outputs[1]
    assert middle.k_d != 0.0
    assert_allclose(velocity_gain(law.config, middle.r, middle.k_d, acc, inertia), numeric,
                    rtol=1e-6)


def test_margin_separates_the_safe_from_the_runaway(run):
    safe = sampled_data_margin(load_scenario("sim1_p3"), run("sim1_p3"))
    assert np.max(safe) < 1.0
    runaway_result = run("ch5_const_p05")
    runaway = sampled_data_margin(load_scenario("ch5_const_p05"), runaway_result)
    # It passes 2 well before the state blows up (0.013 s against 0.024 s).
    first = runaway_result.t[np.argmax(runaway > 2.0)]
    assert runaway.max() > 2.0 and first < runaway_result.diverged_at_s - 0.005


def test_report_replaces_only_its_blocks():
    text = ("intro\n<!-- BEGIN generated: t -->\nold\n<!-- END generated: t -->\nrest\n")
    assert replace_block(text, "t", "new") == (
        "intro\n<!-- BEGIN generated: t -->\nnew\n<!-- END generated: t -->\nrest\n")
    with pytest.raises(KeyError):
        replace_block(text, "missing", "x")
