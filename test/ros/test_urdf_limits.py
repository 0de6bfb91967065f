"""The URDF arms' controllers refuse references beyond the URDF's position and velocity
limits: the params files carry each joint's ``<limit>``, the arm scenarios' motions lie
within them, and a trajectory beyond them (sent by hand or on the stream) is refused
through an executor, by a joint controller and by the computed-torque node (each joint by
its own limits). The PUMA scenarios set no limits."""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree

import pytest
import yaml
from rclpy.node import Node

from adaptive_joint_ctrl.core.guard import JointLimits, limits_refusal
from adaptive_joint_ctrl.core.reference import ReferenceSample
from adaptive_joint_ctrl.core.scenario import list_scenarios, load_scenario
from adaptive_joint_ctrl.interface import conversions, topics
from adaptive_joint_ctrl.interface.conversions import JointTrajectory, JointTrajectoryPoint
from adaptive_joint_ctrl.interface.params_files import (
    PARAMS_DIR,
    computed_torque_values,
    controller_values,
)
from adaptive_joint_ctrl.interface.topics import controller_node_name
from adaptive_joint_ctrl.nodes.computed_torque_controller import ComputedTorqueControllerNode
from adaptive_joint_ctrl.nodes.joint_controller import JointControllerNode
from adaptive_joint_ctrl.runtime.endpoints import publisher
from adaptive_joint_ctrl.testing import overrides, spin_until
from plant_sim.urdf_arm import arm_urdf_path

ARM_SCENARIOS = ("ur5_p3", "ur5_drop", "panda_p3", "panda_drop")
LIMIT_KEYS = ("limits.lower", "limits.upper", "limits.velocity")
JOINT = "panda_joint4"  # -3.0718 to -0.0698 rad, 2.175 rad/s
PERIOD_NS = 1_000_000


def urdf_limits(kind: str) -> dict[str, tuple[float, float, float]]:
    """``(lower, upper, velocity)`` of each joint's ``<limit>``, read from the file."""
    root = ElementTree.parse(str(arm_urdf_path(kind))).getroot()
    return {joint.get("name"): tuple(float(limit.get(k)) for k in ("lower", "upper",
                                                                   "velocity"))
            for joint in root.iter("joint") if (limit := joint.find("limit")) is not None}


def controller_sections(name: str) -> dict[str, dict]:
    text = (PARAMS_DIR / f"{name}.yaml").read_text(encoding="utf-8")
    return {key: value["ros__parameters"] for key, value in yaml.safe_load(text).items()}


@pytest.mark.parametrize("name", ["panda_p3", "ur5_drop"])
def test_a_urdf_arms_params_file_carries_the_urdfs_limits(name):
    scenario = load_scenario(name)
    limits = urdf_limits(scenario.model_kind)
    sections = controller_sections(name)
    for joint in scenario.joint_names:
        values = sections[f"/**/{controller_node_name(joint)}"]
        assert tuple(values[k] for k in LIMIT_KEYS) == limits[joint], joint


def test_the_puma_scenarios_set_no_limits():
    """Their motions exceed the real PUMA 560's speeds (docs/arms.md)."""
    pumas = [n for n in list_scenarios() if load_scenario(n).model_kind.startswith("puma560")]
    assert "sim1_p1" in pumas and "puma6_p3" in pumas
    for name in pumas:
        for key, values in controller_sections(name).items():
            assert not set(LIMIT_KEYS) & set(values), (name, key)


@pytest.mark.parametrize("name", ARM_SCENARIOS)
def test_the_arm_scenarios_references_lie_within_the_limits(name):
    """The reference generator's samples at every control instant pass the check the
    controllers make: the lockstep runs are the offline ones with the limits on."""
    scenario = load_scenario(name)
    dt = scenario.timing.control_period_s
    for joint, ref in zip(scenario.joint_names, scenario.references):
        values = controller_values(scenario, joint)
        limits = JointLimits(*(values[k] for k in LIMIT_KEYS))
        samples = [ref.sample(k * dt) for k in range(scenario.timing.n_steps)]
        refused = [s for s in samples if limits_refusal(s, limits) is not None]
        assert limits.lower < limits.upper and limits.velocity > 0.0
        assert not refused, (joint, refused[:1])


def joint_controller(context):
    values = controller_values(load_scenario("panda_p3"), JOINT)
    return JointControllerNode(controller_node_name(JOINT), context=context,
                               parameter_overrides=overrides(values))


def hand_trajectory(positions, velocities=None, step_ms=100):
    msg = JointTrajectory(joint_names=[JOINT])
    for k, position in enumerate(positions, start=1):
        point = JointTrajectoryPoint(positions=[position], time_from_start=(
            conversions.ns_to_duration(k * step_ms * PERIOD_NS)))
        if velocities is not None:
            point.velocities = [velocities[k - 1]]
        msg.points.append(point)
    return msg


def test_a_trajectory_beyond_the_urdfs_limits_is_refused(context, executor):
    controller = joint_controller(context)
    sender = Node("sender", context=context)
    command = sender.create_publisher(
        JointTrajectory, f"/{controller_node_name(JOINT)}/joint_trajectory", 10)
    stream = publisher(sender, topics.reference(JOINT), depth=10)
    for node in (controller, sender):
        executor.add_node(node)
    assert spin_until(executor, lambda: command.get_subscription_count() > 0
                      and stream.get_subscription_count() > 0, 20.0)
    counters = controller.diagnostics.counters

    def refused(msg, publish=command.publish, count=1):
        publish(msg)
        assert spin_until(executor, lambda: counters["implausible"] == count, 10.0)
        assert controller.reference.trajectory is None

    refused(hand_trajectory([-0.1, 0.0]))  # 0 rad: past the upper limit -0.0698 rad
    refused(hand_trajectory([-1.0, -1.1], [0.0, 3.0]), count=2)  # 3 rad/s > 2.175 rad/s
    # Positions only: 1 rad in 100 ms is a 10 rad/s segment.
    refused(hand_trajectory([-1.0, -2.0]), count=3)
    too_fast = ReferenceSample(-1.0, -2.5, 0.0)
    refused(conversions.reference_msg(JOINT, 0, [0, PERIOD_NS], [too_fast] * 2),
            stream.publish, count=4)
    command.publish(hand_trajectory([-1.0, -1.1], [0.0, -1.0]))  # within: taken
    assert spin_until(executor, lambda: counters["trajectories"] == 1, 10.0)
    assert controller.reference.trajectory.sample(200 * PERIOD_NS).position == -1.1
    assert counters["implausible"] == 4


def test_the_computed_torque_nodes_values_carry_each_joints_urdf_limits():
    scenario = load_scenario("panda_p3", {"controller": {"type": "computed_torque"}})
    limits = urdf_limits(scenario.model_kind)
    values = computed_torque_values(scenario)
    for j, joint in enumerate(scenario.joint_names):
        assert tuple(values[k][j] for k in LIMIT_KEYS) == limits[joint], joint
    puma = computed_torque_values(load_scenario("sim1_p1", {"controller": {
        "type": "computed_torque"}}))
    assert not set(LIMIT_KEYS) & set(puma)


def test_the_computed_torque_node_refuses_a_reference_beyond_its_joints_limits(context,
                                                                               executor):
    scenario = load_scenario("panda_p3", {"controller": {"type": "computed_torque"}})
    controller = ComputedTorqueControllerNode(context=context, parameter_overrides=overrides(
        computed_torque_values(scenario)))
    sender = Node("sender", context=context)
    wide = "panda_joint1"  # -2.8973 to 2.8973 rad
    streams = {j: publisher(sender, topics.reference(j), depth=10) for j in (JOINT, wide)}
    for node in (controller, sender):
        executor.add_node(node)
    assert spin_until(executor, lambda: all(
        s.get_subscription_count() > 0 for s in streams.values()), 20.0)
    counters = controller.diagnostics.counters

    def send(joint, point, key, count):
        streams[joint].publish(conversions.reference_msg(joint, 0, [0, PERIOD_NS],
                                                         [point] * 2))
        assert spin_until(executor, lambda: counters[key] == count, 10.0), (joint, point)

    at_zero = ReferenceSample(0.0, 0.0, 0.0)  # past panda_joint4's upper limit -0.0698 rad
    send(JOINT, at_zero, "implausible", 1)
    send(JOINT, ReferenceSample(-1.0, -2.5, 0.0), "implausible", 2)  # 2.5 > 2.175 rad/s
    send(wide, at_zero, "references", 1)  # within panda_joint1's limits: taken
    send(JOINT, ReferenceSample(-1.0, -1.0, 0.0), "references", 2)
    assert counters["implausible"] == 2


@pytest.mark.parametrize("values, why", [
    ({"limits.upper": [1.0]}, "limits.upper needs 2 values"),
    ({"limits.lower": [0.0, 1.0], "limits.upper": [0.0, 0.5]}, "limits of joint 'elbow'"),
    ({"limits.velocity": [0.0, 2e3]}, "velocity must be <= 1000"),
])
def test_the_computed_torque_node_refuses_bad_limits_in_one_line(values, why, context):
    with pytest.raises(ValueError, match=why):
        ComputedTorqueControllerNode(context=context, parameter_overrides=overrides(values))
