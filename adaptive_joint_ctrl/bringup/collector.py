"""The bring-up's collector: a node that takes every per-step topic of one arm's run into
a ``RunRecord``, and the time series rebuilt from it. It sits in the arm's namespace, so
the arm's relative names are its own; of the global ``/diagnostics`` it takes only the
statuses of its arm's nodes.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.task import Future
from std_srvs.srv import Trigger

from adaptive_joint_ctrl.bags.run_reader import step_times_s
from adaptive_joint_ctrl.core.reference import ReferenceSample
from adaptive_joint_ctrl.core.scenario import Scenario
from adaptive_joint_ctrl.core.simulation import SimulationResult
from adaptive_joint_ctrl.interface import conversions, topics
from adaptive_joint_ctrl.interface.conversions import BadInput, JointState
from adaptive_joint_ctrl.runtime.endpoints import publisher, subscription

GAIN_FIELDS = ("r", "k_i", "k_p", "k_d", "k_f")


# How long the run's status may wait for its readers' acknowledgement, s.
RUN_STATUS_ACK_S = 2.0


@dataclass
class RunRecord:
    """Everything one run put on the topics, keyed by stamp (ns)."""

    joint_names: tuple[str, ...]
    states: dict[int, conversions.ArmStateMsg] = field(default_factory=dict)
    applied: dict[int, dict[str, float]] = field(default_factory=dict)
    disturbance: dict[int, dict[str, float]] = field(default_factory=dict)
    efforts: dict[str, dict[int, float]] = field(default_factory=dict)
    controller: dict[str, dict[int, dict[str, float]]] = field(default_factory=dict)
    # Every point of every chunk of the reference streams, by joint and time.
    references: dict[str, dict[int, ReferenceSample]] = field(default_factory=dict)
    plant_state: str = ""
    plant_final_step: int = -1
    plant_diagnostics: dict[str, str] = field(default_factory=dict)
    node_diagnostics: dict[str, dict[str, str]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for joint in self.joint_names:
            self.efforts.setdefault(joint, {})
            self.controller.setdefault(joint, {})

    def complete(self, period_ns: int) -> bool:
        """The plant reported the end and every step's messages are here: the plant's
        own, and a controller state for every joint and step but those the plant went
        through without an answer (its ``safe_actions`` in lockstep, ``deadline_misses``
        in realtime: a state lost while discovery completed is never answered)."""
        # Counting first: this runs per message while a collector takes its backlog.
        if self.plant_state and min(len(self.states), len(self.applied),
                                    len(self.disturbance)) < self.plant_final_step:
            return False
        return not self.missing(period_ns)

    def size(self) -> int:
        """Messages held: it grows while a collector takes what it was sent."""
        return (len(self.states) + len(self.applied) + len(self.disturbance)
                + sum(map(len, self.efforts.values())) + sum(map(len, self.controller.values())))

    def missing(self, period_ns: int) -> str:
        """What ``complete`` still waits for, in words; empty once complete."""
        if self.plant_state not in topics.PLANT_END_STATES:
            return "the plant's report of the end of the run"
        stamps = [k * period_ns for k in range(self.plant_final_step)]
        gaps = {topic: [s for s in stamps if s not in record] for topic, record in (
            ("/joint_states", self.states), ("/applied_effort", self.applied),
            ("/disturbance", self.disturbance))}
        unanswered = {j: [s for s in stamps if s not in self.controller[j]]
                      for j in self.joint_names}
        bridged = sum(int(self.plant_diagnostics.get(key, "0"))
                      for key in ("safe_actions", "deadline_misses"))
        if sum(map(len, unanswered.values())) > bridged:
            gaps.update({topics.controller_state_name(j): v for j, v in unanswered.items()})
        return "; ".join(f"{len(v)} of {len(stamps)} steps on {topic} (first at "
                         f"{v[0] / 1e9:.3f} s)" for topic, v in gaps.items() if v)


def result_from_record(record: RunRecord, scenario: Scenario) -> SimulationResult:
    """Rebuild the time series from the messages: one row per step the plant applied.

    The effort, r and gains of a step that the plant bridged with its safe action (no
    controller answer) are NaN; the applied effort is what the plant applied. A step
    whose ``/<joint>/effort`` the collector lost takes its effort from the ``effort``
    entry of ``/<joint>/controller_state`` (the same value), as ``run_reader.read_run`` does:
    ``RunRecord.complete`` waits for every controller state, not for every effort, which
    a lossy link can still be resending when the plant reports the end.
    """
    names = record.joint_names
    stamps = sorted(record.applied)
    n_rows, n = len(stamps), len(names)
    columns = {c: np.full((n_rows, n), np.nan) for c in (
        "theta_r", "theta", "thetadot_r", "thetadot", "effort", "applied_effort",
        "external_torque", *GAIN_FIELDS)}
    for row, stamp in enumerate(stamps):
        state = record.states[stamp]
        for j, joint in enumerate(names):
            ref = record.references.get(joint, {}).get(stamp)
            if ref is not None:
                columns["theta_r"][row, j] = ref.position
                columns["thetadot_r"][row, j] = ref.velocity
            columns["theta"][row, j] = state.positions[j]
            columns["thetadot"][row, j] = state.velocities[j]
            values = record.controller[joint].get(stamp, {})
            columns["effort"][row, j] = record.efforts[joint].get(
                stamp, values.get("effort", np.nan))
            columns["applied_effort"][row, j] = record.applied[stamp][joint]
            columns["external_torque"][row, j] = record.disturbance[stamp][joint]
            for name in GAIN_FIELDS:
                columns[name][row, j] = values.get(name, np.nan)
    period_s = scenario.timing.control_period_s
    diverged = record.plant_final_step * period_s if record.plant_state == "diverged" else None
    return SimulationResult(
        scenario=scenario.name, joint_names=names,
        t=step_times_s(stamps),
        event_times=scenario.schedule().event_times(), diverged_at_s=diverged,
        engine=getattr(scenario.model, "engine", "pinocchio"), **columns)


class RunCollector(Node):
    """Subscribes to every topic of a run and fills a ``RunRecord``.

    ``done`` completes when the plant has reported the end of the run and every step's
    messages have arrived.

    ``n_steps`` (the run's steps, if known) sizes the per-step subscriptions' history: a
    collector that falls behind then loses nothing, however far. It keeps every sample
    in its record anyway. That matters in realtime under ``SCHED_FIFO``, where the loop's
    processes always run first: there the collector fell more than the telemetry depth
    (1 s) behind and lost hundreds of steps of every topic in 4 runs of 5.

    The per-step topics (``/joint_states``, ``/applied_effort``, ``/disturbance``,
    ``/<joint>/effort``, ``/<joint>/controller_state``: seven messages a step with two
    joints) are taken serialized while the run goes on, and decoded once the plant has
    reported its end: turning one into a Python message and parsing it cost ~40 us of
    CPU, which the loop's processes need on a 2-core machine (docs/performance.md).
    """

    def __init__(self, joint_names: Sequence[str], period_ns: int,
                 plant_node: str = topics.PLANT_NODE, n_steps: int = 0,
                 controller_states: dict[str, str] | None = None, namespace: str = "",
                 **kwargs: Any) -> None:
        self.ns = topics.normalize_namespace(namespace)
        super().__init__(topics.COLLECTOR_NODE, namespace=self.ns or "/", **kwargs)
        self.record = RunRecord(tuple(joint_names))
        self.period_ns = period_ns
        self.done = Future()
        self._plant_name = plant_node
        self.bad_messages = 0
        # Nodes whose /diagnostics came after the plant's end: their counters cover the run.
        self.reported_since_end: set[str] = set()
        # (handler, serialized JointState) in arrival order, until decoded.
        self.undecoded: list[tuple[Callable[[JointState], None], bytes]] = []
        depth = max(topics.TELEMETRY_DEPTH, n_steps + 1)
        states = controller_states or {
            j: topics.controller_state_name(j).lstrip("/") for j in joint_names}
        self.subs = [
            self._per_step(topics.JOINT_STATES, self._on_states, depth),
            self._per_step(topics.APPLIED_EFFORT,
                           lambda m: self._on_efforts(m, self.record.applied), depth),
            self._per_step(topics.DISTURBANCE,
                           lambda m: self._on_efforts(m, self.record.disturbance), depth),
            subscription(self, topics.DIAGNOSTICS, self._on_diagnostics),
        ]
        self._status_pub = publisher(self, topics.DIAGNOSTICS)
        for joint in joint_names:
            self.subs += [
                self._per_step(topics.effort(joint), lambda m, j=joint: self._on_effort(j, m),
                               depth),
                self._per_step(topics.CONTROLLER_STATE,
                               lambda m, j=joint: self._on_controller(j, m), depth,
                               name=states[joint]),
                subscription(self, topics.reference(joint),
                             lambda m, j=joint: self._on_reference(j, m)),
            ]
        self.start_client = self.create_client(Trigger, f"{plant_node}/start")

    def _per_step(self, topic: topics.Topic, handler: Callable[[JointState], None],
                  depth: int, name: str | None = None) -> Any:
        return subscription(self, topic, lambda data: self._take(handler, data),
                            depth=depth, name=name, raw=True)

    def unmatched(self) -> list[str]:
        """Topics of the run (all but ``/diagnostics``) without a matched publisher."""
        return [sub.topic_name for sub in self.subs
                if sub.topic_name != topics.DIAGNOSTICS.name and sub.get_publisher_count() == 0]

    def all_matched(self) -> bool:
        return not self.unmatched()

    def _take(self, handler: Callable[[JointState], None], data: bytes) -> None:
        self.undecoded.append((handler, data))
        if self.record.plant_state:
            self._check_done()

    def decode(self) -> None:
        """Decode and record the serialized messages taken so far."""
        taken, self.undecoded = self.undecoded, []
        for handler, data in taken:
            try:
                message = deserialize_message(data, JointState)
            except Exception:  # noqa: BLE001 - whatever rclpy raises on bad bytes
                self.bad_messages += 1
                continue
            handler(message)

    def _check_done(self) -> None:
        if self.done.done() or not self.record.plant_state:
            return
        self.decode()
        if self.record.complete(self.period_ns):
            self.done.set_result(True)

    def _on_states(self, msg: JointState) -> None:
        try:
            state = conversions.parse_joint_states(msg, self.record.joint_names)
        except BadInput:
            self.bad_messages += 1
            return
        self.record.states[state.stamp_ns] = state

    def _on_efforts(self, msg: JointState, target: dict) -> None:
        try:
            stamp, values = conversions.parse_joint_efforts(msg, self.record.joint_names)
        except BadInput:
            self.bad_messages += 1
            return
        target[stamp] = values

    def _on_effort(self, joint: str, msg: JointState) -> None:
        try:
            stamp, value = conversions.parse_effort(msg, joint)
        except BadInput:
            self.bad_messages += 1
            return
        self.record.efforts[joint][stamp] = value

    def _on_controller(self, joint: str, msg: JointState) -> None:
        try:
            stamp, values = conversions.parse_controller_state(msg)
        except BadInput:
            self.bad_messages += 1
            return
        self.record.controller[joint][stamp] = values

    def _on_reference(self, joint: str, msg: conversions.JointTrajectory) -> None:
        try:
            trajectory = conversions.parse_trajectory(msg, joint)
        except BadInput:
            self.bad_messages += 1
            return
        self.record.references.setdefault(joint, {}).update(trajectory.points)

    def _own_node(self, status_name: str) -> str | None:
        """The node name of a status of this arm's nodes, else None (another arm's)."""
        prefix = f"{self.ns}/"
        if not status_name.startswith(prefix):
            return None
        node = status_name[len(prefix):]
        return None if "/" in node else node

    def publish_run_status(self, ok: bool, message: str, values: Mapping[str, str]) -> None:
        """The run's verdict on ``/diagnostics`` under the collector's full name (OK, or
        ERROR for a run that went wrong), once, acknowledged by the readers within
        ``RUN_STATUS_ACK_S``: a diagnostic aggregator sees the run's end as well as each
        node's."""
        level = conversions.DIAG_OK if ok else conversions.DIAG_ERROR
        self._status_pub.publish(conversions.diagnostic_array_msg(
            self.get_clock().now().nanoseconds, topics.node_full_name(topics.COLLECTOR_NODE,
                                                                      self.ns),
            level, message, values))
        self._status_pub.wait_for_all_acked(Duration(seconds=RUN_STATUS_ACK_S))

    def _on_diagnostics(self, msg: conversions.DiagnosticArray) -> None:
        for name, (_level, _message, values) in conversions.parse_diagnostics(msg).items():
            node = self._own_node(name)
            if node is None:
                continue
            self.record.node_diagnostics[node] = values
            if self.record.plant_state:
                self.reported_since_end.add(node)
            if node == self._plant_name:
                self.record.plant_diagnostics = values
                if values.get("state") in topics.PLANT_END_STATES:
                    self.record.plant_state = values["state"]
                    self.record.plant_final_step = int(values["final_step"])
        self._check_done()
