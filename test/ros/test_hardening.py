"""Single messages and requests that used to break a run: a plausible state stamped
ahead of the plant, refused states that still moved the controller's time, an unbounded
trajectory, a lifecycle request the state does not allow, and lost states that nobody
counted (docs/reliability.md)."""

from __future__ import annotations

import pytest
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rclpy.node import Node
from test_behaviour import JOINT, PERIOD_NS, ControllerHarness, drive
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from adaptive_joint_ctrl.bringup.collector import RunCollector, result_from_record
from adaptive_joint_ctrl.bringup.services import call_service
from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.core.simulation import simulate
from adaptive_joint_ctrl.interface import cdr, conversions, topics
from adaptive_joint_ctrl.interface.params_files import controller_values
from adaptive_joint_ctrl.interface.topics import PLANT_NODE, controller_node_name
from adaptive_joint_ctrl.nodes.computed_torque_controller import ComputedTorqueControllerNode
from adaptive_joint_ctrl.nodes.joint_controller import JointControllerNode
from adaptive_joint_ctrl.runtime.endpoints import publisher
from adaptive_joint_ctrl.testing import overrides, scenario_nodes, spin_until

# A run that stalls ends after this instead of the test's own timeout.
PLANT_CHANGES = {"extra_subscribers": 1, "effort_timeout": 1.0,
                 "controller_loss_timeout": 3.0}


def shoulder_controller(context, **changes) -> JointControllerNode:
    values = {**controller_values(load_scenario("sim1_p1"), JOINT), **changes}
    return JointControllerNode(controller_node_name(JOINT), context=context,
                               parameter_overrides=overrides(values))


def lockstep_with_rogue_states(context, executor, rogue_states):
    """A lockstep run of sim1_p1 (1.2 s) in one executor; once the plant is past step
    500, a second publisher on the shoulder's state topic sends ``rogue_states``, pairs
    of (steps ahead of the plant's step at the time, position). Returns the nodes, the
    collector and both results."""
    scenario = load_scenario("sim1_p1", {"timing.duration_s": 1.2})
    collector = RunCollector(scenario.joint_names, scenario.timing.control_period_ns,
                             context=context)
    nodes = scenario_nodes(scenario, context, {PLANT_NODE: PLANT_CHANGES}, extra_readers=1)
    rogue = Node("rogue_states", context=context)
    pub = publisher(rogue, topics.joint_state(JOINT))
    for node in (collector, *nodes.values(), rogue):
        executor.add_node(node)
    plant, shoulder = nodes[PLANT_NODE], nodes[controller_node_name(JOINT)]
    assert spin_until(executor, lambda: plant.stepper.step_index >= 500
                      and pub.get_subscription_count() > 0, 60.0)
    for sent, (ahead, position) in enumerate(rogue_states, start=1):
        stamp_ns = (plant.stepper.step_index + ahead) * PERIOD_NS
        pub.publish(conversions.joint_state_msg(stamp_ns, [JOINT], [position], [0.0]))
        # Taken (held or refused) before the next, which could push it out of the queue.
        assert spin_until(executor, lambda sent=sent: taken(shoulder) >= sent, 10.0)
    executor.spin_until_future_complete(collector.done, timeout_sec=60.0)
    assert collector.done.done(), "the run did not finish in time"
    return nodes, collector, result_from_record(collector.record, scenario), simulate(
        scenario)


def taken(controller) -> int:
    """The rogue states a controller has refused or holds."""
    counters = controller.diagnostics.counters
    return (counters["future_stamp"] + counters["refused_steps"]
            + (getattr(controller, "_early", None) is not None))


def test_a_plausible_state_stamped_30_ms_ahead_takes_nothing_over(context, executor):
    """Defect: inside max_stamp_lead (0.1 s) it became the controller's time, every real
    state after it was stale, and the lockstep run stalled until controller_loss_timeout.
    Now a state leading the plant's clock by more than one period is refused, and the
    second publisher on the state topic is reported (ERROR)."""
    nodes, collector, online, offline = lockstep_with_rogue_states(
        context, executor, [(30, -1.0)])
    shoulder = nodes[controller_node_name(JOINT)]
    assert collector.record.plant_state == "finished", collector.record.plant_state
    assert shoulder.diagnostics.counters["future_stamp"] == 1
    assert shoulder.diagnostics.counters["stale_stamp"] == 0
    assert (online.effort == offline.effort).all() and (online.theta == offline.theta).all()
    assert spin_until(executor, lambda: shoulder.diagnostics.counters[
        "state_publishers"] >= 1, 10.0)
    level, message, _ = shoulder.diagnostics.status_fields()
    assert level == conversions.DIAG_ERROR and "state_publishers" in message


def test_refused_states_change_nothing(context, executor):
    """Defect: twelve 1e300 states stamped 50 ms ahead were refused, yet each moved the
    controller's time first: the reference points before it were dropped and the
    reference restarted from the measured state, and the run left the offline run. Now
    a refused state (ahead of the clock, or beyond the bounds one period ahead) changes
    neither the law, nor the time, nor the reference."""
    rogue = [(50, 1e300)] * 12 + [(1, 1e300)]
    nodes, collector, online, offline = lockstep_with_rogue_states(context, executor, rogue)
    shoulder = nodes[controller_node_name(JOINT)]
    assert collector.record.plant_state == "finished", collector.record.plant_state
    assert (online.effort == offline.effort).all() and (online.theta == offline.theta).all()
    assert online.theta_r.tolist() == offline.theta_r.tolist()
    counters = shoulder.diagnostics.counters
    assert counters["future_stamp"] + counters["refused_steps"] == 13


@pytest.mark.parametrize("kind", ["joint_controller", "computed_torque"])
def test_a_transition_the_state_does_not_allow_is_refused_and_the_node_lives_on(
        kind, context, executor):
    """Defect: `configure` while active ended the process (RCLError ... Transition is
    not registered, rclpy#1209). Now it is answered success=False, and the node stays
    active."""
    if kind == "joint_controller":
        node = shoulder_controller(context, autostart=True)
    else:
        node = ComputedTorqueControllerNode(context=context,
                                            parameter_overrides=overrides({"autostart": True}))
    client = Node("lifecycle_client", context=context)
    change = client.create_client(ChangeState, f"/{node.get_name()}/change_state")
    for each in (node, client):
        executor.add_node(each)
    for transition in (Transition(id=Transition.TRANSITION_CONFIGURE),
                       Transition(id=Transition.TRANSITION_CLEANUP),
                       Transition(id=250), Transition(label="configure")):
        request = ChangeState.Request(transition=transition)
        answer = call_service(executor, change, request)
        assert answer is not None and not answer.success
    assert node._active
    assert node.diagnostics.counters["refused_transitions"] == 4
    request = ChangeState.Request(transition=Transition(id=Transition.TRANSITION_DEACTIVATE))
    assert call_service(executor, change, request).success
    assert not node._active


def _trajectory(n_points: int) -> JointTrajectory:
    msg = JointTrajectory(joint_names=[JOINT])
    msg.points = [JointTrajectoryPoint(
        positions=[-1.0], time_from_start=conversions.ns_to_duration((k + 1) * PERIOD_NS))
        for k in range(n_points)]
    return msg


def test_a_trajectory_beyond_the_point_limit_is_refused_whole(context, executor):
    """Defect: a 100,000-point trajectory on ~/joint_trajectory was taken whole (the
    controller blocked for seconds and grew by 100 MB; realtime, the arm diverged). Now
    one of more than MAX_TRAJECTORY_POINTS is refused before it is decoded, and the
    controller goes on with its reference."""
    from adaptive_joint_ctrl.runtime.reference_input import MAX_TRAJECTORY_POINTS

    controller = shoulder_controller(context, autostart=True)
    harness = ControllerHarness(context)
    sender = Node("sender", context=context)
    command = sender.create_publisher(JointTrajectory, "/shoulder_controller/joint_trajectory",
                                      10)
    for node in (controller, harness, sender):
        executor.add_node(node)
    harness.publish_reference()
    assert spin_until(executor, lambda: command.get_subscription_count() > 0
                      and harness.count_publishers(f"/{JOINT}/effort") > 0, 20.0)
    drive(executor, harness, range(3), [-1.0] * 3)
    before = controller.reference.trajectory.trajectory_points
    counters = controller.diagnostics.counters
    for n_points, refused in ((100_000, 1), (MAX_TRAJECTORY_POINTS + 1, 2)):
        command.publish(_trajectory(n_points))
        assert spin_until(executor, lambda refused=refused: counters["oversized"] == refused,
                          20.0)
    assert controller.reference.trajectory.trajectory_points == before
    assert counters["trajectories"] == 0
    drive(executor, harness, range(3, 6), [-1.0] * 3)
    assert [k for k, _ in harness.efforts] == [k * PERIOD_NS for k in range(6)]
    command.publish(_trajectory(MAX_TRAJECTORY_POINTS))  # at the limit: taken
    assert spin_until(executor, lambda: counters["trajectories"] == 1, 20.0)


def test_lost_states_are_counted_and_past_the_limit_the_status_is_error(context, executor):
    """Defect: a flood of garbage on the state topic crowded 1,029 of 5,000 realtime
    states out of the controller's queue, and it said only WARN with per-kind counts. Now
    the instants without a state are counted (``states_lost``), and past
    ``LOST_STATES_LIMIT`` of them the status is ERROR."""
    from adaptive_joint_ctrl.runtime.lost_states import LOST_STATES_LIMIT

    controller = shoulder_controller(context, autostart=True)
    harness = ControllerHarness(context)
    for node in (controller, harness):
        executor.add_node(node)
    harness.publish_reference()
    assert spin_until(executor, lambda: harness.count_publishers(f"/{JOINT}/effort") > 0,
                      20.0)
    drive(executor, harness, range(100), [-1.0] * 100)
    drive(executor, harness, [101], [-1.0])  # one lost of 102: within the limit
    controller.diagnostics.publish()
    counters = controller.diagnostics.counters
    assert counters["states_lost"] == 1 and 1 / 102 < LOST_STATES_LIMIT
    assert controller.diagnostics.status_fields()[0] != conversions.DIAG_ERROR
    drive(executor, harness, [120], [-1.0])  # 18 more
    controller.diagnostics.publish()
    assert counters["states_lost"] == 19
    level, message, values = controller.diagnostics.status_fields()
    assert level == conversions.DIAG_ERROR and "19 of 121 states lost" in message
    assert values["states_lost_fraction"] == f"{19 / 121:.4f}"


def test_after_a_pause_the_reference_restarts_from_the_measured_state(context, executor):
    """Defect: after a 2 s stall the controller came back to a 1.5 rad error and commanded
    3.4e6 and 8.7e8 N m. Now, past RESUME_AFTER_S without an answer, the reference
    restarts from the measured state and rejoins the trajectory RESUME_BLEND_S later, as
    JTC starts from the current state; a lost sample or two keep the reference."""
    from adaptive_joint_ctrl.core.law import JointSample
    from adaptive_joint_ctrl.core.reference import CycloidReference
    from adaptive_joint_ctrl.runtime.controller_base import RESUME_BLEND_S

    ref = CycloidReference(-1.0, 0.0, 1.0)  # the harness's reference
    controller = shoulder_controller(context, autostart=True)
    harness = ControllerHarness(context)
    for node in (controller, harness):
        executor.add_node(node)
    harness.publish_reference(n_steps=3000)
    assert spin_until(executor, lambda: harness.count_publishers(f"/{JOINT}/effort") > 0,
                      20.0)
    steps = list(range(50))
    drive(executor, harness, steps, [ref.sample(k * 1e-3).position for k in steps])
    drive(executor, harness, [52], [ref.sample(0.052).position])  # two lost: kept
    assert controller.reference.trajectory.sample(60 * PERIOD_NS) == ref.sample(0.060)
    # The stall: two seconds without a state, the arm where it was at 52 ms.
    resumed_k, q = 2052, ref.sample(0.052).position
    drive(executor, harness, [resumed_k], [q])
    trajectory = controller.reference.trajectory
    at = trajectory.sample(resumed_k * PERIOD_NS)
    assert (at.position, at.velocity) == (q, 0.0)
    rejoin_ns = resumed_k * PERIOD_NS + int(RESUME_BLEND_S * 1e9)
    assert trajectory.sample(rejoin_ns) == ref.sample(rejoin_ns / 1e9)
    # The effort, against the same law without the restart (the reference 1 rad away).
    law = controller._build_law(controller._law_values)
    for k in [*steps, 52]:
        law.compute(JointSample(ref.sample(k * 1e-3).position, 0.0,
                                *ref.sample(k * 1e-3)), 1e-3)
    unbounded = law.compute(JointSample(q, 0.0, *ref.sample(resumed_k * 1e-3)), 1e-3).effort
    resumed = harness.efforts[-1][1]
    assert abs(resumed) < abs(unbounded) / 10, (resumed, unbounded)


def test_a_resume_bounds_the_effort_s_rate_and_freezes_adaptation(context, executor):
    """Defect: after a 2 s stop the first effort was bumpless, but within a few periods
    the thesis law's accelerator terms, fed the rejoin blend's acceleration and an error,
    commanded efforts that flipped sign and grew each period. Now through the rejoin
    window each effort is at most RESUME_EFFORT_RATE_N_M_S times the time since the
    previous answer from it (from the effort sent before the pause), and the law's
    integrals stay as they were; after the window the law adapts again."""
    from adaptive_joint_ctrl.core.guard import RESUME_EFFORT_RATE_N_M_S
    from adaptive_joint_ctrl.core.reference import CycloidReference
    from adaptive_joint_ctrl.runtime.controller_base import RESUME_BLEND_S

    ref = CycloidReference(-1.0, 0.0, 1.0)  # the harness's reference
    controller = shoulder_controller(context, autostart=True)
    harness = ControllerHarness(context)
    for node in (controller, harness):
        executor.add_node(node)
    harness.publish_reference(n_steps=3000)
    assert spin_until(executor, lambda: harness.count_publishers(f"/{JOINT}/effort") > 0,
                      20.0)
    steps = list(range(50))
    drive(executor, harness, steps, [ref.sample(k * 1e-3).position for k in steps])
    before = controller._law.integrals
    held = harness.efforts[-1][1]
    # After a 1 s stall the arm lags the restarted reference by 0.05 rad more each period,
    # and a lost state on the way: the law alone would command thousands of N m at once.
    resumed_k, q = 1050, ref.sample(0.049).position
    window = [resumed_k, *range(resumed_k + 1, resumed_k + 10), resumed_k + 12]
    drive(executor, harness, window, [q - 0.05 * i for i in range(len(window))])
    # The held effort counts as the answer one period before the resumed state.
    stamps_efforts = [((resumed_k - 1) * PERIOD_NS, held), *harness.efforts[-len(window):]]
    for (t0, u0), (t1, u1) in zip(stamps_efforts, stamps_efforts[1:]):
        assert abs(u1 - u0) <= RESUME_EFFORT_RATE_N_M_S * (t1 - t0) * 1e-9 * (1 + 1e-12), (
            t1, u0, u1)
    assert controller.diagnostics.counters["rate_bounded"] > 0
    assert controller.diagnostics.counters["resumes"] == 1
    assert controller._law.integrals == before  # adaptation frozen in the window
    # On the restarted reference to the window's end and past it: the law adapts again.
    trajectory = controller.reference.trajectory
    rest = range(window[-1] + 1, resumed_k + int(RESUME_BLEND_S * 1e3))
    off = 1e-3  # an error, so that the law's integrands are not zero
    drive(executor, harness, rest,
          [trajectory.sample(k * PERIOD_NS).position - off for k in rest])
    assert controller._law.integrals == before
    last = rest[-1] + 1
    drive(executor, harness, [last], [trajectory.sample(last * PERIOD_NS).position - off])
    assert controller._law.integrals != before


def test_garbage_on_the_state_topic_is_refused_before_decoding_and_changes_nothing(
        context, executor, monkeypatch):
    """Defect: a flood of garbage on a controller's state topic cost it realtime states;
    each garbage message went through the decoders. Now a message larger than a one-joint
    state, or without a CDR encapsulation, is refused on its length or first bytes before
    any decoder; each is counted by kind, and the law's efforts are those of the states
    alone."""
    from rclpy.serialization import serialize_message
    from test_behaviour import expected_efforts

    from adaptive_joint_ctrl.core.law import AdaptiveLawConfig, GainShaping

    controller = shoulder_controller(context, autostart=True)
    harness = ControllerHarness(context)
    rogue = Node("garbage", context=context)
    pub = publisher(rogue, topics.joint_state(JOINT))
    for node in (controller, harness, rogue):
        executor.add_node(node)
    harness.publish_reference()
    assert spin_until(executor, lambda: harness.count_publishers(f"/{JOINT}/effort") > 0
                      and pub.get_subscription_count() > 0, 20.0)
    big = conversions.JointState()
    big.name, big.position, big.velocity = [JOINT], [0.0] * 1000, [0.0]
    garbage = {conversions.OVERSIZED: serialize_message(big),
               conversions.MALFORMED: b"\x07\x01\x00\x00" + b"\xff" * 60}
    # Neither kind reaches rclpy's decoder (the harness's states, of another shape, do).
    decoded = []
    real = cdr.deserialize_message
    monkeypatch.setattr(cdr, "deserialize_message",
                        lambda data, msg_type: decoded.append(data) or real(data, msg_type))
    positions = [-1.0 + 0.002 * k for k in range(20)]
    for k in range(20):
        for data in garbage.values():
            pub.publish(data)
        drive(executor, harness, [k], [positions[k]])
    counters = controller.diagnostics.counters
    assert spin_until(executor, lambda: all(counters[kind] == 20 for kind in garbage), 10.0)
    assert not set(decoded) & set(garbage.values())
    law = AdaptiveLawConfig(k0=0.02, f3=GainShaping("constant", 0.02))
    assert [u for _, u in harness.efforts] == expected_efforts([(law, range(20))], positions)
