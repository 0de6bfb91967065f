"""All nodes in one EventsExecutor: lockstep parity with the offline runner."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.core.simulation import simulate
from adaptive_joint_ctrl.interface.topics import PLANT_NODE
from adaptive_joint_ctrl.testing import run_in_one_executor, scenario_nodes
from plant_sim.model import compiled_step_available

# Full length for the two issue scenarios; ch5_est_p3 (coupled inertia) is cut to 1 s.
CASES = [("sim1_p1", 3.0), ("sim4_all", 3.0), ("ch5_est_p3", 1.0)]


@pytest.mark.parametrize("name,duration", CASES)
def test_lockstep_parity_in_one_process(name, duration, context, executor):
    scenario = load_scenario(name, {"timing.duration_s": duration})
    offline = simulate(scenario)
    nodes, collector, online = run_in_one_executor(
        scenario, context, executor, {PLANT_NODE: {"extra_subscribers": 1}})
    assert len(online.t) == len(offline.t) == scenario.timing.n_steps
    assert_allclose(online.t, offline.t, rtol=0, atol=0)  # k * period, as offline
    assert_allclose(online.theta, offline.theta, rtol=0, atol=1e-9)
    assert_allclose(online.thetadot, offline.thetadot, rtol=0, atol=1e-7)
    assert_allclose(online.effort, offline.effort, rtol=1e-9, atol=1e-9)
    assert_allclose(online.applied_effort, offline.applied_effort, rtol=1e-9, atol=1e-9)
    assert_allclose(online.external_torque, offline.external_torque, rtol=0, atol=0)
    assert_allclose(online.theta_r, offline.theta_r, rtol=0, atol=0)
    for gain in ("k_i", "k_p", "k_d", "k_f", "r"):
        assert_allclose(getattr(online, gain), getattr(offline, gain), rtol=1e-9, atol=1e-9)
    assert collector.bad_messages == 0
    # The gains really adapt (a frozen controller would match nothing above, but say it).
    assert np.ptp(online.k_i[:, 0]) > 0.0


@pytest.mark.skipif(not compiled_step_available(), reason="plant_sim._puma_rk4 was not built")
def test_python_plant_step_gives_the_compiled_run(context, executor):
    """``plant_step: python`` against an offline run on the compiled step: the same doubles,
    so a machine without a C compiler reproduces the same runs."""
    scenario = load_scenario("sim4_all", {"timing.duration_s": 3.0})
    offline = simulate(scenario)
    nodes, _, online = run_in_one_executor(scenario, context, executor, {
        PLANT_NODE: {"extra_subscribers": 1, "plant_step": "python"}})
    assert nodes[PLANT_NODE].plant_step == "python"
    assert nodes[PLANT_NODE].stepper.implementation == "python"
    assert_allclose(online.theta, offline.theta, rtol=0, atol=0)
    assert_allclose(online.thetadot, offline.thetadot, rtol=0, atol=0)


def test_plant_refuses_a_compiled_step_that_was_not_built(context, monkeypatch):
    monkeypatch.setattr("plant_sim.model._puma_rk4", None)
    scenario = load_scenario("sim1_p1", {"timing.duration_s": 0.1})
    with pytest.raises(ValueError, match="plant_step is 'compiled'"):
        scenario_nodes(scenario, context, {PLANT_NODE: {"plant_step": "compiled"}})


