"""All nodes in one EventsExecutor: lockstep parity with the offline runner."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from adaptive_joint_ctrl.bringup import RunCollector, result_from_record
from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.core.simulation import simulate
from adaptive_joint_ctrl.ros_params import PLANT_NODE
from adaptive_joint_ctrl.testing import scenario_nodes

# Full length for the two issue scenarios; ch5_est_p3 (coupled inertia) is cut to 1 s.
CASES = [("sim1_p1", 3.0), ("sim4_all", 3.0), ("ch5_est_p3", 1.0)]


def run_in_process(scenario, context, executor, changes=None, timeout_s=120.0):
    nodes = scenario_nodes(scenario, context, changes, extra_readers=1)
    collector = RunCollector(scenario.joint_names, scenario.timing.control_period_ns,
                             context=context)
    for node in (*nodes.values(), collector):
        executor.add_node(node)
    executor.spin_until_future_complete(collector.done, timeout_sec=timeout_s)
    assert collector.done.done(), "the run did not finish in time"
    return nodes, collector, result_from_record(collector.record, scenario)


@pytest.mark.parametrize("name,duration", CASES)
def test_lockstep_parity_in_one_process(name, duration, context, executor):
    scenario = load_scenario(name, {"timing.duration_s": duration})
    offline = simulate(scenario)
    _, collector, online = run_in_process(
        scenario, context, executor, {PLANT_NODE: {"extra_subscribers": 1}})
    assert len(online.t) == len(offline.t) == scenario.timing.n_steps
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
