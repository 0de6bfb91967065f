"""A joint controller on a joint_state_broadcaster's ``/joint_states``, through an
executor: it picks its joint by name from every joint in any order, steps jittered
stamps by the rule of runtime/hardware_stamps.py, refuses a broadcaster slower than its
period and references beyond the URDF's limits, and starts from the measured pose
whenever the first state lies off the reference's start, however soon it comes."""

from __future__ import annotations

import random

from numpy.testing import assert_allclose
from rclpy.node import Node
from test_behaviour import JOINT, PERIOD_NS, REF, cycloid_points

from adaptive_joint_ctrl.core.law import JointSample
from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.interface import conversions, topics
from adaptive_joint_ctrl.interface.params_files import controller_values
from adaptive_joint_ctrl.nodes.joint_controller import JointControllerNode
from adaptive_joint_ctrl.runtime.endpoints import publisher, subscription
from adaptive_joint_ctrl.testing import overrides, spin_until

OTHER = "elbow"


class Broadcaster(Node):
    """Plays joint_state_broadcaster (both joints, the other one first) and the
    reference generator; keeps the shoulder's efforts."""

    def __init__(self, context) -> None:
        super().__init__("broadcaster", context=context)
        self.state_pub = publisher(self, topics.JOINT_STATES)
        self.ref_pub = publisher(self, topics.reference(JOINT), depth=10)
        self.efforts: list[tuple[int, float]] = []
        subscription(self, topics.effort(JOINT), self._on_effort, topics.CONTROL_INPUT)

    def _on_effort(self, msg) -> None:
        self.efforts.append(conversions.parse_effort(msg, JOINT))

    def publish_reference(self, n_steps: int) -> None:
        times, samples = cycloid_points(0, n_steps)
        self.ref_pub.publish(conversions.reference_msg(JOINT, times[0], times, samples))

    def state(self, stamp_ns: int, q: float, names=(OTHER, JOINT)) -> None:
        self.state_pub.publish(conversions.joint_state_msg(
            stamp_ns, list(names), [0.3, q][-len(names):], [0.0] * len(names)))


def _setup(context, executor, n_ref_steps: int = 200, **changes):
    values = {**controller_values(load_scenario("sim1_p1"), JOINT),
              "state_interface": "joint_states", **changes}
    controller = JointControllerNode("shoulder_controller", context=context,
                                     parameter_overrides=overrides(values))
    broadcaster = Broadcaster(context)
    executor.add_node(controller)
    executor.add_node(broadcaster)
    broadcaster.publish_reference(n_ref_steps)
    assert spin_until(executor, lambda: broadcaster.state_pub.get_subscription_count() > 0
                      and broadcaster.count_publishers(f"/{JOINT}/effort") > 0, 20.0)
    assert controller.count_subscribers(f"/{JOINT}/joint_state") == 0
    return controller, broadcaster


def _send(executor, broadcaster, stamps, q=-1.0, answered=True):
    for stamp in stamps:
        start = len(broadcaster.efforts)
        broadcaster.state(stamp, q)
        if answered:
            assert spin_until(executor, lambda s=start: len(broadcaster.efforts) > s, 10.0), (
                stamp, broadcaster.efforts)
        else:
            spin_until(executor, lambda: False, 0.05)


def test_jittered_stamps_step_by_the_rule(context, executor):
    controller, broadcaster = _setup(context, executor)
    rng = random.Random(7)
    jittered = [k * PERIOD_NS + rng.randint(-100_000, 100_000) for k in range(1, 20)]
    answered = [0, *jittered]
    _send(executor, broadcaster, answered)
    early = jittered[-1] + 400_000  # before the next instant: skipped
    _send(executor, broadcaster, [early], answered=False)
    late = jittered[-1] + 1_500_000  # no instant missed: stepped over 1.5 ms
    gap = late + 4 * PERIOD_NS  # three instants lost: stepped as one period
    _send(executor, broadcaster, [late, gap])
    counters = controller.diagnostics.counters
    assert counters["states_decimated"] == 1 and counters["late_states"] == 1
    assert counters["stamp_gaps"] == 1 and counters["states_lost"] == 3
    assert counters["period_mismatch"] == 0
    assert counters["resumes"] == 0  # the first state lies on the reference's start
    law = controller._build_law(controller._law_values)
    trajectory = controller.reference.trajectory
    stamps = [*answered, late, gap]
    dts = [0.001] * len(answered) + [0.0015, 0.001]
    expected = [law.compute(JointSample(-1.0, 0.0, *trajectory.sample(t)), dt).effort
                for t, dt in zip(stamps, dts)]
    assert [t for t, _ in broadcaster.efforts] == stamps
    assert_allclose([e for _, e in broadcaster.efforts], expected, rtol=1e-12, atol=1e-12)


def test_a_message_without_the_joint_is_refused_and_a_bogus_lead_too(context, executor):
    controller, broadcaster = _setup(context, executor)
    broadcaster.state(0, -1.0, names=(OTHER,))
    counters = controller.diagnostics.counters
    assert spin_until(executor, lambda: counters["wrong_joint"] == 1, 10.0)
    _send(executor, broadcaster, [0, PERIOD_NS])
    _send(executor, broadcaster, [3_500_000_000], answered=False)  # held: leads by 3.5 s
    _send(executor, broadcaster, [2 * PERIOD_NS])  # does not follow it: it is refused
    assert counters["future_stamp"] == 1
    assert [t for t, _ in broadcaster.efforts] == [0, PERIOD_NS, 2 * PERIOD_NS]


def test_a_broadcaster_slower_than_the_period_is_refused(context, executor):
    controller, broadcaster = _setup(context, executor)
    _send(executor, broadcaster, [0])  # the first state is answered
    slow = [k * 10 * PERIOD_NS for k in range(1, 8)]
    _send(executor, broadcaster, slow, answered=False)
    counters = controller.diagnostics.counters
    assert spin_until(executor, lambda: counters["slow_stream"] >= 1, 10.0)
    assert [t for t, _ in broadcaster.efforts] == [0]
    assert controller.diagnostics.status_fields()[0] == conversions.DIAG_ERROR


def test_references_beyond_the_urdf_limits_are_refused(context, executor):
    # The sim1_p1 cycloid reaches 2 rad/s at 0.5 s: beyond a 1.5 rad/s limit.
    controller, broadcaster = _setup(context, executor, 0, **{"limits.velocity": 1.5})
    broadcaster.publish_reference(1000)
    counters = controller.diagnostics.counters
    assert spin_until(executor, lambda: counters["implausible"] >= 1, 10.0)
    assert controller.reference.trajectory.last_ns == 0  # the refused one was not taken
    broadcaster.publish_reference(300)  # below 1.5 rad/s up to 0.3 s: taken
    assert spin_until(executor, lambda: controller.reference.trajectory.last_ns
                      == 300 * PERIOD_NS, 10.0)
    assert counters["implausible"] == 1


def test_on_activation_the_reference_starts_from_the_measured_pose(context, executor):
    """A hardware clock's first state (here 100 ms) restarts the reference from the
    measured pose, as joint_trajectory_controller's activation."""
    controller, broadcaster = _setup(context, executor, 1000)
    _send(executor, broadcaster, [100 * PERIOD_NS], q=-0.5)
    trajectory = controller.reference.trajectory
    assert trajectory.sample(100 * PERIOD_NS).position == -0.5
    assert trajectory.sample(600 * PERIOD_NS).position == cycloid_points(600, 600)[1][0].position


def test_a_jittered_stream_off_the_start_restarts_the_reference_however_soon(context,
                                                                           executor):
    """The hardware's first state comes 3 ms after activation, 0.2 rad off the
    reference: the reference restarts from the measured pose and rejoins the trajectory
    the blend later, as joint_trajectory_controller's activation."""
    from adaptive_joint_ctrl.runtime.controller_base import RESUME_BLEND_S
    controller, broadcaster = _setup(context, executor, 1000)
    rng = random.Random(3)
    stamps = [k * PERIOD_NS + rng.randint(-100_000, 100_000) for k in range(3, 23)]
    first = stamps[0]
    q = REF.sample(first / 1e9).position + 0.2
    _send(executor, broadcaster, stamps, q=q)
    counters = controller.diagnostics.counters
    assert counters["resumes"] == 1 and counters["steps"] == len(stamps)
    trajectory = controller.reference.trajectory
    assert trajectory.sample(first)[:2] == (q, 0.0)
    rejoin = first + int(RESUME_BLEND_S * 1e9)
    assert_allclose(tuple(trajectory.sample(rejoin)), tuple(REF.sample(rejoin / 1e9)),
                    rtol=0, atol=1e-9)
    assert [t for t, _ in broadcaster.efforts] == stamps
