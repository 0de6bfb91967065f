"""The six-joint PUMA 560 scenarios: the gain rule and its files, and the runs offline.

The runs are cut where the whole story is in (the motion and every event); puma6_p3, the
case that must run to the end, runs its full 5 s.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import yaml
from numpy.testing import assert_array_equal

from adaptive_joint_ctrl.core import gain_scaling
from adaptive_joint_ctrl.core.scenario import load_scenario, scenario_from_dict
from adaptive_joint_ctrl.core.simulation import simulate
from adaptive_joint_ctrl.tools import puma6_scenarios, sweeps
from adaptive_joint_ctrl.tools.reproduction_report import sampled_data_margin
from plant_sim.puma560 import JOINT_NAMES, QLIM

PUMA6 = tuple(puma6_scenarios.CASES)


@pytest.fixture(scope="module")
def p1():
    """puma6_p1 over its motion and 0.6 s of settling."""
    scenario = load_scenario("puma6_p1", {"timing.duration_s": 1.6})
    return scenario, simulate(scenario)


def test_files_hold_the_rule_output():
    assert puma6_scenarios.stale_files() == []
    for name in PUMA6:
        path = puma6_scenarios.SCENARIO_DIR / f"{name}.yaml"
        assert yaml.safe_load(path.read_text(encoding="utf-8")) == \
            puma6_scenarios.scenario_raw(name), name
        scenario = load_scenario(name)
        assert scenario.raw["controller"]["joints"] == gain_scaling.thesis_law_gains(scenario)
    assert yaml.safe_load(puma6_scenarios.CONTROLLERS_FILE.read_text(encoding="utf-8")) == \
        puma6_scenarios.controllers_raw()


def test_rule_gives_the_thesis_shoulder_its_own_gains_and_scales_the_rest():
    thesis = load_scenario("sim1_p1")
    gains = gain_scaling.thesis_law_gains(thesis)
    assert gains["shoulder"] == thesis.raw["controller"]["joints"]["shoulder"]
    reference, _ = gain_scaling.thesis_reference()
    assert reference == pytest.approx(13.405, abs=1e-3)
    half = gain_scaling.scaled_thesis_params(0.5, gains["shoulder"])
    assert (half["p2"], half["p3"]) == (8000.0, 800.0)
    assert (half["c0"], half["c3"], half["k0"], half["f3"]["value"]) == (5.0, 0.5, 0.01, 0.01)


def test_pid_rule_is_the_two_link_comparisons_tuning():
    """Applied to the thesis's arm, the PID rule gives controllers.yaml's PID exactly."""
    pid = next(s for s in sweeps.load_controller_specs() if s.name == "pid")
    assert gain_scaling.pid_law_gains(load_scenario("sim1_p1")) == pid.joints


def test_every_scenario_starts_at_rest_on_its_reference_within_the_limits():
    for name in PUMA6:
        scenario = load_scenario(name)
        assert scenario.joint_names == JOINT_NAMES and scenario.model_kind == "puma560"
        n = len(JOINT_NAMES)
        state = scenario.initial_state()
        assert state[n:] == (0.0,) * n
        for ref, (low, high), q in zip(scenario.references, QLIM, state[:n]):
            assert ref.sample(0.0).position == q
            assert low <= ref.start_rad <= high and low <= ref.goal_rad <= high
            assert abs(ref.goal_rad - ref.start_rad) == pytest.approx(math.pi / 2)


def test_puma6_p3_runs_to_the_end_with_the_thesis_law():
    """Measured: max |e| 9.4 mrad (wrist_bend), peak sampled-data margin 0.20."""
    scenario = load_scenario("puma6_p3")
    result = simulate(scenario)
    assert result.diverged_at_s is None
    assert len(result.t) == scenario.timing.n_steps == 5000
    assert np.all(np.isfinite(result.effort))
    assert np.max(np.abs(result.error)) < 15e-3
    assert np.max(sampled_data_margin(scenario, result)) < 0.5


def test_puma6_p1_runs_at_1_ms_with_margin_to_spare(p1):
    """Measured: max |e| 17.9 mrad (wrist_bend), peak margin 0.76 at 0.084 s, from the
    shoulder-elbow antiphase mode (the two-link sim1_p1 peaks at 2.12); at 1.6 s the
    largest error left is wrist_bend's 6.4 mrad."""
    scenario, result = p1
    assert result.diverged_at_s is None
    assert np.max(np.abs(result.error)) < 25e-3
    assert np.max(sampled_data_margin(scenario, result)) < 1.0
    assert np.max(np.abs(result.error[-1])) < 10e-3


@pytest.mark.parametrize("name,first_event_s,duration_s", [("puma6_drop", 1.5, 1.6),
                                                           ("puma6_all", 0.9, 2.1)])
def test_disturbances_are_rejected(p1, name, first_event_s, duration_s):
    """Before the first event the run is puma6_p1 exactly; after it the thesis law stays
    on the reference (measured max |e| after the events: 7.0 mrad flange_rotation on
    puma6_all, under the random torque)."""
    _, base = p1
    result = simulate(load_scenario(name, {"timing.duration_s": duration_s}))
    assert result.diverged_at_s is None
    before = result.t < first_event_s
    assert_array_equal(result.theta[before], base.theta[: int(np.sum(before))])
    assert np.max(np.abs(result.error[~before])) < 25e-3


def test_every_comparison_controller_builds_and_runs_on_six_joints():
    scenario = load_scenario("puma6_p1", {"timing.duration_s": 0.1})
    for spec in sweeps.load_controller_specs(model="puma560"):
        result = simulate(scenario, sweeps.build_controller(spec, scenario))
        assert result.diverged_at_s is None and result.effort.shape == (100, 6), spec.name


@pytest.mark.parametrize("plant,message", [
    ({"model": "puma560", "params": {"a1": 4.0}}, "eq. 4.1 constants"),
    ({"model": "puma560", "friction": "yes"}, "plant.friction: must be a boolean"),
    ({"model": "puma560", "payload_offset_m": [0.0, 0.05]},
     r"plant.payload_offset_m: \[0.0, 0.05\] is too short"),
    ({"model": "puma560", "joint_names": ["a", "b", "c", "d", "e", "f"]}, "joints are"),
    ({"payload_offset_m": [0.0, 0.0, 0.05]}, "options of the puma560 model"),
    ({"model": "puma562"}, "plant.model: 'puma562' is not one of"),
])
def test_plant_options_of_the_wrong_model_are_refused(plant, message):
    # A plant section with a model goes into puma6_p1, one without into sim1_p1.
    base = puma6_scenarios.scenario_raw("puma6_p1") if "model" in plant else \
        copy.deepcopy(dict(load_scenario("sim1_p1").raw))
    base["plant"].update(plant)
    with pytest.raises(ValueError, match=message):
        scenario_from_dict(base)


def test_six_joint_figures_wrap_into_two_bands_of_three():
    import matplotlib.pyplot as plt

    from adaptive_joint_ctrl.output.plotting import _joint_axes

    for n, hidden in ((2, 0), (6, 0), (5, 1)):
        fig, axes = _joint_axes(n, 3, 7.5)
        assert axes.shape == (3, n)
        columns = min(n, 3)
        assert fig.get_size_inches()[0] == pytest.approx(5.0 * columns)
        assert sum(not ax.get_visible() for ax in fig.axes) == 3 * hidden
        if n > 3:  # joint 4 opens the second band, under joint 1
            assert axes[0, 3].get_subplotspec().rowspan.start == 3
            assert axes[0, 3].get_subplotspec().colspan.start == 0
        plt.close(fig)
