"""Seeded deadline misses over ROS: the same seed gives the offline run byte for byte, with
every node in one executor and as separate processes, and a controller fed the recorded
states of such a run from its bag answers as it did."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from adaptive_joint_ctrl.bags.bag_io import read_messages, stamp_ns
from adaptive_joint_ctrl.bringup.collector import RunCollector, result_from_record
from adaptive_joint_ctrl.bringup.run import BringUp
from adaptive_joint_ctrl.bringup.supervision import executable
from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.core.simulation import ClosedLoop, simulate
from adaptive_joint_ctrl.interface.params_files import node_values
from adaptive_joint_ctrl.interface.topics import PLANT_NODE, controller_node_name
from adaptive_joint_ctrl.nodes.bag_replay import BagPlayer, load_recording
from adaptive_joint_ctrl.nodes.joint_controller import JointControllerNode
from adaptive_joint_ctrl.output.run_files import write_run_outputs
from adaptive_joint_ctrl.testing import scenario_nodes, spin_until

# A late fifth of the steps in runs of 3 on average: enough to change the run, not to
# diverge it (the thesis law at p = 1 s survives this seed; test_misses.py).
MISSES = {"timing.miss_rate": 0.2, "timing.miss_seed": 7, "timing.miss_burst": 3.0}


def late_steps(scenario) -> int:
    loop = ClosedLoop(scenario)
    for _ in range(scenario.timing.n_steps):
        loop.step()
    return loop.plant.late_steps


def assert_same_files(online, offline, tmp_path: Path) -> None:
    ours = write_run_outputs(online, tmp_path / "online")
    theirs = write_run_outputs(offline, tmp_path / "offline")
    for key in ("timeseries", "metrics"):
        assert ours[key].read_bytes() == theirs[key].read_bytes(), key


def test_in_process_lockstep_with_misses_is_the_offline_run(context, executor, tmp_path):
    scenario = load_scenario("sim4_all", {**MISSES, "timing.duration_s": 2.1})
    offline = simulate(scenario)
    assert offline.diverged_at_s is None
    collector = RunCollector(scenario.joint_names, scenario.timing.control_period_ns,
                             context=context)
    nodes = scenario_nodes(scenario, context, {PLANT_NODE: {"extra_subscribers": 1}},
                           extra_readers=1)
    for node in (collector, *nodes.values()):
        executor.add_node(node)
    executor.spin_until_future_complete(collector.done, timeout_sec=120.0)
    assert collector.done.done(), "the run did not finish in time"
    online = result_from_record(collector.record, scenario)
    assert_same_files(online, offline, tmp_path)
    plant = nodes[PLANT_NODE]
    expected = late_steps(scenario)
    assert plant.diagnostics.counters["injected_misses"] == expected > 0
    assert plant.diagnostics.counters["safe_actions"] == 0
    # The held torques are in the record as the plant applied them.
    held = np.flatnonzero(np.all(online.applied_effort[1:] == online.applied_effort[:-1],
                                 axis=1)) + 1
    assert len(held) >= expected - 1


@pytest.mark.skipif(executable("plant_sim") is None or executable("bag_record") is None,
                    reason="executables not installed (pip install -e .)")
def test_separate_processes_and_the_bag_replay_give_the_same_run(domain_id, tmp_path,
                                                                   context, executor):
    scenario = load_scenario("sim1_p1", {**MISSES, "timing.duration_s": 0.3})
    bringup = BringUp(scenario, tmp_path / "run", record_bag=True, timeout_s=240.0,
                      log=print)
    online = bringup.run()
    offline = simulate(scenario)
    assert_same_files(online, offline, tmp_path)
    assert int(bringup.record.plant_diagnostics["injected_misses"]) == late_steps(scenario)
    assert all(code == 0 for code in bringup.exit_codes.values()), bringup.exit_codes

    # Controller regression replay from the bag (docs/bags.md): a fresh shoulder
    # controller fed the recorded states, held torques and all, answers as it did.
    bag = tmp_path / "run" / "bag"
    joint = "shoulder"
    name = controller_node_name(joint)
    params = node_values(scenario)[name]
    controller = JointControllerNode(name, context=context, parameter_overrides=[
        Parameter(k, value=v) for k, v in params.items()])
    recording = load_recording(bag, [f"/{joint}/joint_state", f"/{joint}/reference"])
    player = BagPlayer(recording, fast=True,
                       replies={f"/{joint}/joint_state": f"/{joint}/effort"},
                       reply_timeout_s=10.0, context=context)
    listener = Node("effort_listener", context=context)
    efforts: list[JointState] = []
    listener.create_subscription(
        JointState, f"/{joint}/effort", efforts.append,
        QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE))
    for node in (controller, player, listener):
        executor.add_node(node)
    executor.spin_until_future_complete(player.done, timeout_sec=120.0)
    assert player.done.done() and player.missed_replies == 0
    n_steps = scenario.timing.n_steps
    assert spin_until(executor, lambda: len(efforts) >= n_steps, 10.0), len(efforts)
    # By stamp: a controller repeats its answer to a republished state (docs/bags.md).
    recorded = {stamp_ns(m): m.effort[0] for _, m in
                read_messages(bag, [f"/{joint}/effort"])[f"/{joint}/effort"]}
    replayed = {e.header.stamp.sec * 10**9 + e.header.stamp.nanosec: e.effort[0]
                for e in efforts}
    stamps = [k * scenario.timing.control_period_ns for k in range(n_steps)]
    assert sorted(recorded) == sorted(replayed) == stamps
    assert_allclose([replayed[s] for s in stamps], offline.effort[:, 0], rtol=0, atol=0)
    assert_allclose([recorded[s] for s in stamps], offline.effort[:, 0], rtol=0, atol=0)
    for node in (controller, player, listener):
        executor.remove_node(node)
        node.destroy_node()
