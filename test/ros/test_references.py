"""References with joint_trajectory_controller's semantics, through an executor: a
trajectory sent by hand with the default QoS (positions only, stamp 0 = now, held after
its end), the generator's stream (latched for a late controller, waited for past its last
point, brought to rest once its publisher is gone), the plant run longer than the
reference, and the stream's bounded size."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from rclpy.node import Node
from rclpy.parameter import Parameter
from test_behaviour import JOINT, PERIOD_NS, REF, ControllerHarness, drive

from adaptive_joint_ctrl.bringup.collector import RunCollector, result_from_record
from adaptive_joint_ctrl.core.law import JointSample
from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.core.simulation import simulate
from adaptive_joint_ctrl.core.trajectory import PRUNE_AT, Trajectory, TrajectoryPoint
from adaptive_joint_ctrl.interface import conversions
from adaptive_joint_ctrl.interface.conversions import JointTrajectory, JointTrajectoryPoint
from adaptive_joint_ctrl.interface.params_files import controller_values
from adaptive_joint_ctrl.interface.topics import PLANT_NODE, REFERENCE_NODE
from adaptive_joint_ctrl.nodes.joint_controller import JointControllerNode
from adaptive_joint_ctrl.nodes.reference_generator import ReferenceGeneratorNode, chunks_kept
from adaptive_joint_ctrl.testing import overrides, run_in_one_executor, scenario_nodes, spin_until


def shoulder_controller(context, **changes):
    values = {**controller_values(load_scenario("sim1_p1"), JOINT), **changes}
    return JointControllerNode("shoulder_controller", context=context,
                               parameter_overrides=overrides(values))


def expected(controller, samples):
    """The efforts of a fresh copy of the controller's law over ``(q, qd, ref)``."""
    law = controller._build_law(controller._law_values)
    return [law.compute(JointSample(q, qd, r.position, r.velocity, r.acceleration),
                        0.001).effort for q, qd, r in samples]


def test_a_positions_only_trajectory_sent_by_hand_is_followed_then_held(context, executor):
    controller = shoulder_controller(context)
    harness = ControllerHarness(context)
    # What `ros2 topic pub` offers: reliable, volatile, keep-last 10.
    sender = Node("sender", context=context)
    command = sender.create_publisher(JointTrajectory, "/shoulder_controller/joint_trajectory",
                                      10)
    for node in (controller, harness, sender):
        executor.add_node(node)
    assert spin_until(executor, lambda: command.get_subscription_count() > 0
                      and harness.state_pub.get_subscription_count() > 0, 20.0)
    harness.state(4, -1.0)  # the controller's current time is now 4 ms
    assert spin_until(executor, lambda: controller._now_ns == 4 * PERIOD_NS, 10.0)
    msg = JointTrajectory(joint_names=[JOINT])  # header.stamp 0: start now
    for offset_ms, position in ((10, -0.9), (20, -0.8)):
        msg.points.append(JointTrajectoryPoint(positions=[position],
                                               time_from_start=conversions.ns_to_duration(
                                                   offset_ms * PERIOD_NS)))
    command.publish(msg)
    assert spin_until(executor, lambda: harness.count_publishers("/shoulder/effort") > 0, 20.0)
    steps = list(range(5, 40))
    positions = [-1.0 + 1e-4 * k for k in steps]
    drive(executor, harness, steps, positions)
    # Started from the measured state at 5 ms, linear through 14 and 24 ms, held after.
    trajectory = Trajectory([TrajectoryPoint(14 * PERIOD_NS, -0.9),
                             TrajectoryPoint(24 * PERIOD_NS, -0.8)]
                            ).starting_from(5 * PERIOD_NS, positions[0], 0.0)
    refs = [trajectory.sample(k * PERIOD_NS) for k in steps]
    assert refs[-1] == (-0.8, 0.0, 0.0) and refs[3].acceleration == 0.0
    assert_allclose([e for _, e in harness.efforts],
                    expected(controller, [(q, 0.0, r) for q, r in zip(positions, refs)]),
                    rtol=1e-12, atol=1e-12)
    counters = controller.diagnostics.counters
    assert counters["trajectories"] == 1
    # The state at 4 ms came before any reference: its only bad input.
    assert [k for k in sorted(counters.bad_keys) if counters[k]] == ["missing_reference"]


def test_a_late_controller_gets_the_latched_stream(context, executor):
    generator = ReferenceGeneratorNode(context=context, parameter_overrides=overrides(
        {"use_sim_time": True}))
    executor.add_node(generator)
    for _ in range(5):
        executor.spin_once(timeout_sec=0.05)
    controller = shoulder_controller(context)
    executor.add_node(controller)
    assert spin_until(executor, lambda: controller.reference.trajectory is not None
                      and controller.reference.trajectory.last_ns >= 10**9, 20.0)
    assert controller.reference.from_stream
    assert controller.reference.trajectory.sample(500 * PERIOD_NS) == generator._sample(
        JOINT, 500)


def minimum_jerk_stop(last, stop_s: float, t: float) -> tuple[float, float, float]:
    """The quartic from ``last`` (position, velocity, acceleration) to rest ``stop_s``
    later with its end free: the minimum-jerk stop, at ``t`` s after the last point."""
    q, v, a = last
    c3, c4 = -2.0 * a / (3.0 * stop_s) - v / stop_s ** 2, (v + a * stop_s / 2) / (2 * stop_s ** 3)
    return (q + v * t + a * t ** 2 / 2 + c3 * t ** 3 + c4 * t ** 4,
            v + a * t + 3 * c3 * t ** 2 + 4 * c4 * t ** 3, a + 6 * c3 * t + 12 * c4 * t ** 2)


def test_past_the_stream_a_state_waits_and_comes_to_rest_once_the_stream_is_gone(
        context, executor):
    """Past the stream's last point a state waits while the stream has a publisher; once
    it has none the reference comes to rest from that point over STOP_S, continuous in
    position, velocity and acceleration (held at once, the thesis law diverged within a
    few periods)."""
    from adaptive_joint_ctrl.runtime.reference_input import STOP_S

    controller = shoulder_controller(context)
    harness = ControllerHarness(context)
    for node in (controller, harness):
        executor.add_node(node)
    harness.publish_reference(19)
    assert spin_until(executor, lambda: harness.count_publishers("/shoulder/effort") > 0, 20.0)
    drive(executor, harness, range(20), [-1.0] * 20)
    harness.state(20, -1.0)
    assert spin_until(executor, lambda: controller.diagnostics.counters[
        "reference_waits"] == 1, 10.0)
    assert len(harness.efforts) == 20  # nothing answered past the stream
    harness.publish_reference(39, first_k=20)
    assert spin_until(executor, lambda: len(harness.efforts) == 21, 10.0)
    drive(executor, harness, range(21, 40), [-1.0] * 19)
    harness.destroy_publisher(harness.ref_pub)
    harness.state(40, -1.0)
    assert spin_until(executor, lambda: len(harness.efforts) == 41, 10.0)
    trajectory = controller.reference.trajectory
    assert_allclose(trajectory.sample(40 * PERIOD_NS),
                    minimum_jerk_stop(REF.sample(0.039), STOP_S, 0.001), rtol=0, atol=1e-12)
    rest_ns = 39 * PERIOD_NS + int(STOP_S * 1e9)
    assert trajectory.last_ns == rest_ns
    assert_allclose(trajectory.sample(rest_ns + PERIOD_NS),
                    (minimum_jerk_stop(REF.sample(0.039), STOP_S, STOP_S)[0], 0.0, 0.0),
                    rtol=0, atol=1e-12)
    refs = [REF.sample(k * 1e-3) for k in range(40)] + [trajectory.sample(40 * PERIOD_NS)]
    assert_allclose([e for _, e in harness.efforts],
                    expected(controller, [(-1.0, 0.0, r) for r in refs]), rtol=1e-12,
                    atol=1e-12)


def test_the_plant_runs_on_twice_as_long_as_the_reference(context, executor):
    """The reference ends at 1 s and holds its last point; the plant runs 2 s. The run is
    the offline one of 2 s, with no wait, timeout or safe action on the way."""
    scenario = load_scenario("sim1_p1", {"timing.duration_s": 2.0})
    nodes, _, online = run_in_one_executor(scenario, context, executor,
                                           {REFERENCE_NODE: {"duration": 1.0}})
    offline = simulate(scenario)
    assert_allclose(online.theta, offline.theta, rtol=0, atol=0)
    assert_allclose(online.effort, offline.effort, rtol=0, atol=0)
    assert np.abs(online.error[-1]).max() < 1e-5
    plant = nodes[PLANT_NODE].diagnostics.counters
    assert plant["effort_timeouts"] == plant["safe_actions"] == plant["state_resends"] == 0
    for joint in scenario.joint_names:
        counters = nodes[f"{joint}_controller"].diagnostics.counters
        assert counters["reference_waits"] == 0 and not counters.any_bad()
        # Chunks ahead of the clock and the points just behind it, never the whole run.
        assert len(nodes[f"{joint}_controller"].reference.trajectory) <= PRUNE_AT + 1100


def test_a_generator_without_the_clock_gets_it_from_the_paused_plant(context, executor):
    """The generator streams one horizon (1 s) past the clock it knows. Once it missed the
    plant's clock until the run reached its horizon (its reader matched late), and the
    plant, paused at 1.02 s for the controllers that waited for their next window, sent
    no clock again: the run stalled until controller_loss_timeout. The plant's resends
    now carry the clock, and the run goes on to the offline result."""
    scenario = load_scenario("sim1_p1", {"timing.duration_s": 1.5})
    collector = RunCollector(scenario.joint_names, scenario.timing.control_period_ns,
                             context=context)
    nodes = scenario_nodes(scenario, context, extra_readers=1)
    generator, plant = nodes[REFERENCE_NODE], nodes[PLANT_NODE]
    # The generator's reader of the clock goes until the plant has paused.
    time_source = generator._time_source
    generator.destroy_subscription(time_source._clock_sub)
    time_source._clock_sub = None
    for node in (collector, *nodes.values()):
        executor.add_node(node)
    assert spin_until(executor, lambda: plant.diagnostics.counters["effort_timeouts"] > 0,
                      60.0), "the plant did not pause at the end of the horizon"
    # The first step past a joint's last chunk of the first horizon (the elbow's chunks
    # start half a chunk later than the shoulder's).
    assert plant.stepper.step_index == 1010
    time_source._subscribe_to_clock_topic()
    executor.spin_until_future_complete(collector.done, timeout_sec=60.0)
    assert collector.done.done(), "the run stalled"
    online, offline = result_from_record(collector.record, scenario), simulate(scenario)
    assert_allclose(online.theta, offline.theta, rtol=0, atol=0)
    assert_allclose(online.effort, offline.effort, rtol=0, atol=0)


@pytest.mark.parametrize("duration", [3.0, 1e5])
def test_the_stream_is_bounded_however_long_the_run(context, duration):
    generator = ReferenceGeneratorNode(context=context, parameter_overrides=[
        Parameter("use_sim_time", value=True), Parameter("duration", value=duration)])
    # Up to the horizon (1 s) in chunks of 20 points, whatever the duration: 51 chunks a
    # joint, the elbow's starting half a chunk after the shoulder's (its first 10 points).
    assert generator.diagnostics.counters["publications"] == 51 * len(generator.joints)
    assert generator._next_k == {"shoulder": 1020, "elbow": 1010}
    depths = {pub.qos_profile.depth for pub in generator._pubs.values()}
    assert depths == {chunks_kept(generator._values)} == {52}
    generator.destroy_node()
