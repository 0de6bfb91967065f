"""``ros2 topic echo`` / ``ros2 topic hz`` defaults match every topic of the system.

The CLI subscribes reliable or best-effort, volatile, keep-last 10 by default; a
subscription is matched (``get_publisher_count``) only when the QoS are compatible, so
each topic is checked with both default profiles.
"""

from __future__ import annotations

from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.interface.conversions import (
    Clock,
    DiagnosticArray,
    JointState,
    JointTrajectory,
)
from adaptive_joint_ctrl.testing import scenario_nodes, spin_until

TOPICS = {"/joint_states": JointState, "/clock": Clock, "/applied_effort": JointState,
          "/disturbance": JointState, "/diagnostics": DiagnosticArray,
          "/shoulder/joint_state": JointState, "/shoulder/effort": JointState,
          "/shoulder_controller/controller_state": JointState,
          "/shoulder/reference": JointTrajectory,
          "/elbow/reference": JointTrajectory}


def test_cli_default_qos_matches_every_topic(context, executor):
    scenario = load_scenario("sim1_p1", {"timing.duration_s": 0.2})
    nodes = scenario_nodes(scenario, context)
    probe = Node("cli_probe", context=context)
    received: dict[tuple[str, str], int] = {}
    subs = []
    for reliability in (ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT):
        qos = QoSProfile(depth=10, reliability=reliability)
        for topic, msg_type in TOPICS.items():
            key = (topic, reliability.name)
            received[key] = 0
            subs.append((key, probe.create_subscription(
                msg_type, topic, lambda _m, k=key: received.__setitem__(k, received[k] + 1),
                qos)))
    for node in (*nodes.values(), probe):
        executor.add_node(node)
    assert spin_until(executor, lambda: all(s.get_publisher_count() > 0 for _, s in subs),
                      30.0), [k for k, s in subs if s.get_publisher_count() == 0]
    plant = nodes["plant_sim"]
    assert spin_until(executor, lambda: plant.finished, 60.0)
    plant.diagnostics.publish()
    assert spin_until(executor, lambda: all(received[(t, r)] > 0 for t, r in received
                                            if "reference" not in t), 20.0), received


def test_control_loop_writers_keep_a_short_history(context):
    """The loop's writers (/<joint>/joint_state, /<joint>/effort) keep CONTROL_LOOP_DEPTH
    samples, the record topics TELEMETRY_DEPTH (adaptive_joint_ctrl/qos.py says why)."""
    from adaptive_joint_ctrl.interface.topics import CONTROL_LOOP_DEPTH, TELEMETRY_DEPTH

    scenario = load_scenario("sim1_p1", {"timing.duration_s": 0.2})
    nodes = scenario_nodes(scenario, context)
    plant, controller = nodes["plant_sim"], nodes["shoulder_controller"]
    controller.reference.take(_reference(scenario), from_stream=True)
    assert CONTROL_LOOP_DEPTH < TELEMETRY_DEPTH
    for pub in (*plant._joint_pubs, controller._effort_pub):
        assert pub.qos_profile.depth == CONTROL_LOOP_DEPTH, pub.topic_name
    for pub in (plant._states_pub, plant._applied_pub, plant._disturbance_pub,
                plant._clock_pub, controller._state_pub):
        assert pub.qos_profile.depth == TELEMETRY_DEPTH, pub.topic_name


def _reference(scenario):
    from adaptive_joint_ctrl.core.reference import ReferenceSample
    from adaptive_joint_ctrl.interface.conversions import reference_msg

    return reference_msg("shoulder", 0, [0, scenario.timing.control_period_ns],
                         [ReferenceSample(0.0, 0.0, 0.0)] * 2)


def test_record_writers_keep_what_record_depth_asks(context):
    """A realtime bring-up sizes the record writers to the run (bringup.realtime_record_depth);
    the loop's writers keep their short history."""
    from adaptive_joint_ctrl.bringup.supervision import realtime_record_depth
    from adaptive_joint_ctrl.interface.topics import (
        CONTROL_LOOP_DEPTH,
        MAX_RECORD_DEPTH,
        TELEMETRY_DEPTH,
    )

    assert realtime_record_depth(3000) == 3001
    assert realtime_record_depth(10) == TELEMETRY_DEPTH
    assert realtime_record_depth(10**7) == MAX_RECORD_DEPTH
    scenario = load_scenario("sim1_p1", {"timing.duration_s": 0.2})
    nodes = scenario_nodes(scenario, context, {"plant_sim": {"record_depth": 3001},
                                               "shoulder_controller": {"record_depth": 3001}})
    plant, controller = nodes["plant_sim"], nodes["shoulder_controller"]
    for pub in (plant._states_pub, plant._applied_pub, plant._disturbance_pub,
                plant._clock_pub, controller._state_pub):
        assert pub.qos_profile.depth == 3001, pub.topic_name
    assert nodes["elbow_controller"]._state_pub.qos_profile.depth == TELEMETRY_DEPTH
    assert all(pub.qos_profile.depth == CONTROL_LOOP_DEPTH for pub in plant._joint_pubs)
