"""The ros2_control interface in one process: the plant presents joint_states and
effort_controller/commands, the controllers (the joint controllers, or the computed-torque
node) read joint_states, the gatherer joins their efforts; a lockstep run is the offline
run, and the plant's robot_description is there for a late reader."""

from __future__ import annotations

import pytest
from numpy.testing import assert_array_equal
from rclpy.node import Node
from std_msgs.msg import String

from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.core.simulation import simulate
from adaptive_joint_ctrl.interface import topics
from adaptive_joint_ctrl.interface.topics import (
    COMPUTED_TORQUE_NODE,
    EFFORT_MUX_NODE,
    PLANT_NODE,
)
from adaptive_joint_ctrl.runtime.endpoints import qos_profile
from adaptive_joint_ctrl.testing import run_in_one_executor, spin_until
from plant_sim.models import build_arm_model
from plant_sim.robot_description import urdf_for_model


@pytest.mark.parametrize("controller", [None, {"type": "computed_torque"}])
def test_a_lockstep_run_on_the_ros2_control_interface_is_the_offline_run(controller, context,
                                                                        executor):
    changes = {"timing.duration_s": 3.0, "interface": "ros2_control"}
    scenario = load_scenario("sim4_all", {**changes, **({"controller": controller}
                                                        if controller else {})})
    offline = simulate(scenario)
    nodes, collector, online = run_in_one_executor(
        scenario, context, executor, {PLANT_NODE: {"extra_subscribers": 1}})
    assert_array_equal(online.theta, offline.theta)
    assert_array_equal(online.thetadot, offline.thetadot)
    assert_array_equal(online.effort, offline.effort)
    assert_array_equal(online.applied_effort, offline.applied_effort)
    plant, mux = nodes[PLANT_NODE], nodes[EFFORT_MUX_NODE]
    assert plant.diagnostics.counters["safe_actions"] == 0
    assert mux.gather.counters["commands"] == scenario.timing.n_steps
    # The loop ran on joint_states and the command alone.
    names = {name for name, _ in plant.get_topic_names_and_types()}
    assert "/effort_controller/commands" in names
    assert not {f"/{j}/joint_state" for j in scenario.joint_names} & names
    for joint in scenario.joint_names:
        controller = nodes.get(COMPUTED_TORQUE_NODE) or nodes[topics.controller_node_name(joint)]
        assert controller.count_subscribers(f"/{joint}/joint_state") == 0
        assert controller.count_publishers(f"/{joint}/effort") == 1
    plant_reads = {t for t, _ in plant.get_subscriber_names_and_types_by_node(PLANT_NODE, "/")}
    assert "/effort_controller/commands" in plant_reads
    assert not {f"/{j}/effort" for j in scenario.joint_names} & plant_reads


def test_the_plant_publishes_its_urdf_for_a_late_reader(context, executor):
    scenario = load_scenario("sim1_p1", {"timing.duration_s": 0.05})
    nodes, _, _ = run_in_one_executor(scenario, context, executor)
    reader = Node("description_reader", context=context)
    got: list[str] = []
    reader.create_subscription(String, topics.ROBOT_DESCRIPTION.name,
                               lambda msg: got.append(msg.data),
                               qos_profile(topics.ROBOT_DESCRIPTION.qos))
    executor.add_node(reader)
    assert spin_until(executor, lambda: got, 10.0), "no robot_description"
    assert got[0] == urdf_for_model(build_arm_model("puma560_2link"))
    assert '<joint name="shoulder"' in got[0] and '<joint name="elbow"' in got[0]
