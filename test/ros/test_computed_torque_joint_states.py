"""computed_torque_controller on a joint_state_broadcaster's ``joint_states``, through an
executor: one message is the whole arm's state (its joints picked by name, in any order,
others besides), jittered stamps step by the rule of runtime/hardware_stamps.py, a message
without every joint is refused, and a first state off the references' start restarts
them from the measured pose."""

from __future__ import annotations

import random

from numpy.testing import assert_allclose
from rclpy.node import Node

from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.interface import conversions, topics
from adaptive_joint_ctrl.nodes.computed_torque_controller import ComputedTorqueControllerNode
from adaptive_joint_ctrl.runtime.endpoints import publisher, subscription
from adaptive_joint_ctrl.testing import overrides, spin_until

PERIOD_NS = 1_000_000
SCENARIO = load_scenario("sim1_p1")
JOINTS = SCENARIO.joint_names  # shoulder, elbow
# What a broadcaster of a bigger robot adds: a joint the controller does not serve.
OTHER = "gripper"


class Broadcaster(Node):
    """Plays joint_state_broadcaster and the reference generator; keeps the efforts."""

    def __init__(self, context) -> None:
        super().__init__("broadcaster", context=context)
        self.state_pub = publisher(self, topics.JOINT_STATES)
        self.ref_pubs = {j: publisher(self, topics.reference(j), depth=10) for j in JOINTS}
        self.efforts: dict[str, list[tuple[int, float]]] = {j: [] for j in JOINTS}
        for joint in JOINTS:
            subscription(self, topics.effort(joint),
                         lambda msg, j=joint: self.efforts[j].append(
                             conversions.parse_effort(msg, j)), topics.CONTROL_INPUT)

    def publish_references(self, n_steps: int) -> None:
        times = [k * PERIOD_NS for k in range(n_steps + 1)]
        for joint, ref in zip(JOINTS, SCENARIO.references):
            samples = [ref.sample(t / 1e9) for t in times]
            self.ref_pubs[joint].publish(conversions.reference_msg(joint, 0, times, samples))

    def state(self, stamp_ns: int, q, qd=(0.0, 0.0), names=(OTHER, "elbow", "shoulder")):
        by_name = {OTHER: (0.01, 0.0), **{j: (p, v) for j, p, v in zip(JOINTS, q, qd)}}
        self.state_pub.publish(conversions.joint_state_msg(
            stamp_ns, list(names), [by_name[n][0] for n in names],
            [by_name[n][1] for n in names]))


def _setup(context, executor):
    controller = ComputedTorqueControllerNode(context=context, parameter_overrides=overrides(
        {"autostart": True, "state_interface": "joint_states"}))
    broadcaster = Broadcaster(context)
    executor.add_node(controller)
    executor.add_node(broadcaster)
    broadcaster.publish_references(1000)
    assert spin_until(executor, lambda: broadcaster.state_pub.get_subscription_count() > 0
                      and all(broadcaster.count_publishers(f"/{j}/effort") > 0
                              for j in JOINTS), 20.0)
    assert controller.count_subscribers(f"/{JOINTS[0]}/joint_state") == 0
    return controller, broadcaster


def _send(executor, broadcaster, stamps, q, answered=True):
    for stamp in stamps:
        start = len(broadcaster.efforts[JOINTS[-1]])
        broadcaster.state(stamp, q)
        if answered:
            assert spin_until(executor, lambda s=start: all(
                len(e) > s for e in broadcaster.efforts.values()), 10.0), stamp
        else:
            spin_until(executor, lambda: False, 0.05)


def test_every_joint_from_one_message_on_jittered_stamps(context, executor):
    controller, broadcaster = _setup(context, executor)
    start = SCENARIO.initial_state()[:2]
    rng = random.Random(5)
    stamps = [0, *(k * PERIOD_NS + rng.randint(-100_000, 100_000) for k in range(1, 15))]
    _send(executor, broadcaster, stamps, start)
    late = stamps[-1] + 1_500_000
    _send(executor, broadcaster, [stamps[-1] + 300_000], start, answered=False)  # early
    _send(executor, broadcaster, [late], start)
    broadcaster.state(late + PERIOD_NS, start, names=(OTHER, "elbow"))  # no shoulder
    counters = controller.diagnostics.counters
    assert spin_until(executor, lambda: counters["wrong_joint"] == 1, 10.0)
    assert counters["states_decimated"] == 1 and counters["late_states"] == 1
    assert counters["resumes"] == 0 and counters["steps"] == len(stamps) + 1
    law = controller._build_controller(controller._cfg)
    answered = [*stamps, late]
    expected = []
    for t in answered:
        refs = [controller._inputs[j].trajectory.sample(t) for j in JOINTS]
        expected.append([out.effort for out in law.compute(t / 1e9, start, (0.0, 0.0),
                                                           refs, 0.0)])
    for j, joint in enumerate(JOINTS):
        assert [t for t, _ in broadcaster.efforts[joint]] == answered
        assert_allclose([e for _, e in broadcaster.efforts[joint]],
                        [row[j] for row in expected], rtol=1e-12, atol=1e-12)


def test_a_first_state_off_the_start_restarts_the_references(context, executor):
    controller, broadcaster = _setup(context, executor)
    first = 3 * PERIOD_NS + 40_000
    q = tuple(ref.sample(first / 1e9).position + 0.2 for ref in SCENARIO.references)
    _send(executor, broadcaster, [first, first + PERIOD_NS], q)
    assert controller.diagnostics.counters["resumes"] == 1
    for joint, position in zip(JOINTS, q):
        assert controller._inputs[joint].trajectory.sample(first)[:2] == (position, 0.0)
