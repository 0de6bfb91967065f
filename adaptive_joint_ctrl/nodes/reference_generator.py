"""``reference_generator``: each joint's reference as a rolling horizon on the plant's clock.

For every joint it samples a source object (``sample(t) -> ReferenceSample``) at the
control instants ``t_k = k * control_period`` (evaluated as the offline runner does) and
publishes them on ``<joint>/reference`` as ``trajectory_msgs/JointTrajectory`` chunks of
``horizon_chunk`` each, stamped with their first point's ``t_k``, ``time_from_start`` in
integer ns. It keeps the stream ``horizon`` ahead of its clock, which is the plant's
(``use_sim_time``, required), and the publisher keeps the chunks from just behind the clock
to the end (transient-local), so a controller started late gets the whole horizon. Memory
and the work per step stay bounded however long the run: nothing beyond the horizon is
ever built. The stream offers a liveliness lease of ``runtime.lease_watch.LEASE_S``, so
that its readers see a killed generator gone at once (a reader of the default QoS
matches it all the same).

After ``duration`` the reference holds its last point (zero velocity and acceleration). A
change of a parameter, or the clock going back (a plant reset), starts the stream again
from the clock's time.

Sources (``source`` parameter): ``cycloid`` (eq. 4.3, ``cycloid.*`` parameters) and
``bag`` (``bag.path`` and ``bag.topic``, loaded by
``adaptive_joint_ctrl.bags.bag_reference.load_bag_reference``).
"""

from __future__ import annotations

import math
import sys
from typing import Any, Protocol

from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from adaptive_joint_ctrl.core.reference import CycloidReference, ReferenceSample
from adaptive_joint_ctrl.interface import cdr, topics
from adaptive_joint_ctrl.interface.parameters import (
    reference_joint_params,
    reference_params,
    refusal,
    specs_by_name,
)
from adaptive_joint_ctrl.runtime.diagnostics import NodeDiagnostics
from adaptive_joint_ctrl.runtime.endpoints import message_class, qos_profile
from adaptive_joint_ctrl.runtime.lease_watch import presence_publisher
from adaptive_joint_ctrl.runtime.node_process import spin_node
from adaptive_joint_ctrl.runtime.params import declare
from adaptive_joint_ctrl.runtime.plant_watch import watch_sim_clock

# How often the stream is topped up to the horizon, wall s.
TOP_UP_PERIOD_S = 0.01
# Chunks the publisher keeps behind its clock, besides the horizon's.
CHUNKS_BEHIND = 2
SIM_TIME_REFUSAL = (
    "use_sim_time must be true: the reference follows the plant's clock (its clock topic); "
    "the generated params files set it")


class ReferenceSource(Protocol):
    """A joint's reference as a function of time (s)."""

    def sample(self, t: float) -> ReferenceSample:
        """Reference at ``t``."""


def chunks_kept(values: dict[str, Any]) -> int:
    """Messages the publisher keeps: the horizon's chunks and ``CHUNKS_BEHIND``."""
    return math.ceil(values["horizon"] / values["horizon_chunk"] - 1e-9) + CHUNKS_BEHIND


class ReferenceGeneratorNode(Node):
    """Publishes the rolling horizons; see the module docstring."""

    def __init__(self, node_name: str = topics.REFERENCE_NODE, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._params = specs_by_name(reference_params())
        values = declare(self, reference_params())
        self.joints = tuple(values["joints"])
        self._params.update(specs_by_name(reference_joint_params(self.joints)))
        values.update(declare(self, reference_joint_params(self.joints)))
        if not self.get_parameter("use_sim_time").value:
            raise ValueError(SIM_TIME_REFUSAL)
        if chunks_kept(values) > topics.STREAM_DEPTH:
            raise ValueError(f"horizon / horizon_chunk makes {chunks_kept(values)} chunks; a "
                             f"reader keeps {topics.STREAM_DEPTH}: make the chunks longer")
        self._values = values
        self._period_ns = int(round(values["control_period"] * 1e9))
        self._chunk_steps = max(1, round(values["horizon_chunk"] / values["control_period"]))
        self._horizon_steps = max(1, round(values["horizon"] / values["control_period"]))
        self.diagnostics = NodeDiagnostics(self, (), ("publications", "restarts"))
        depth = chunks_kept(values)
        self._pubs = {j: self.create_publisher(
            message_class(topic.type_name), topic.name, qos_profile(topic.qos, depth))
            for j, topic in ((j, topics.reference(j)) for j in self.joints)}
        # A controller, and the plant, see a killed generator gone within a second by its
        # lease (runtime/lease_watch.py), not once the graph forgets it.
        self._presence_pub = presence_publisher(self, topics.REFERENCE_PRESENCE)
        self._chunks = {j: cdr.ReferenceChunkBuffer(j, self._chunk_steps)
                        for j in self.joints}
        self._sources = self._build_sources(values)
        # Each joint's chunks start a fraction of a chunk after the one before: their
        # publications, and the controllers' reads, fall on different steps, and no
        # realtime tick takes every joint's chunk at once.
        self._offsets = {joint: i * self._chunk_steps // len(self.joints)
                         for i, joint in enumerate(self.joints)}
        self._next_k = dict.fromkeys(self.joints, 0)
        self._clock_ns = self._now_ns()
        self._top_up()
        self.get_logger().info(
            f"streaming {list(self.joints)} ({values['source']}) {values['horizon']} s ahead "
            f"of the plant's clock in chunks of {self._chunk_steps} points")
        self.create_timer(TOP_UP_PERIOD_S, self._on_timer,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        watch_sim_clock(self)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _on_timer(self) -> None:
        now = self._now_ns()
        if now < self._clock_ns:
            self._restart(now, "the clock went back")
        self._clock_ns = now
        self._top_up()

    def _restart(self, now_ns: int, why: str) -> None:
        """The stream again from the clock's step: a controller's next chunk replaces what
        it holds from there on."""
        self._next_k = dict.fromkeys(self.joints, now_ns // self._period_ns)
        self.diagnostics.count("restarts")
        self.get_logger().info(f"{why}: the horizon again from {now_ns / 1e9:.6f} s")

    def _top_up(self) -> None:
        """Publish chunks until the stream reaches ``horizon`` past the clock."""
        last_k = self._clock_ns // self._period_ns + self._horizon_steps
        for joint in self.joints:
            first = self._next_k[joint]
            while first <= last_k:
                # The chunk ends where the joint's grid (its offset plus whole chunks) next
                # comes, so that a restart anywhere keeps the joints apart.
                end = first + self._chunk_steps - (first - self._offsets[joint]) % \
                    self._chunk_steps
                self._publish_chunk(joint, first, end - 1)
                first = end
            self._next_k[joint] = first

    def _publish_chunk(self, joint: str, first_k: int, last_k: int) -> None:
        steps = range(first_k, last_k + 1)
        times = [k * self._period_ns for k in steps]
        samples = [self._sample(joint, k) for k in steps]
        self._pubs[joint].publish(self._chunks[joint].fill(times[0], times, samples))
        self.diagnostics.count("publications")

    def _sample(self, joint: str, k: int) -> ReferenceSample:
        """The source at ``t_k`` (the float product the offline runner evaluates), held
        at its value at ``duration`` after it."""
        period = self._values["control_period"]
        end_k = round(self._values["duration"] / period)
        source = self._sources[joint]
        if end_k and k > end_k:
            return ReferenceSample(source.sample(end_k * period).position, 0.0, 0.0)
        return source.sample(k * period)

    def _on_parameters_set(self, params: list) -> None:
        # Only the reference's own: spin_node declaring realtime_priority after start-up
        # would otherwise restart the stream.
        if any(param.name in self._params for param in params):
            self._restart(self._now_ns(), "new parameters")
            self._top_up()

    def _build_sources(self, values: dict[str, Any]) -> dict[str, ReferenceSource]:
        if values["source"] == "bag":
            return self._bag_sources(values)
        return {j: CycloidReference(values[f"cycloid.{j}.start"], values[f"cycloid.{j}.goal"],
                                    values["cycloid.period"], values["cycloid.t0"])
                for j in self.joints}

    def _bag_sources(self, values: dict[str, Any]) -> dict[str, ReferenceSource]:
        from adaptive_joint_ctrl.bags.bag_reference import load_bag_reference

        if not values["bag.path"]:
            raise ValueError("source 'bag' needs the bag.path parameter")
        sources = load_bag_reference(values["bag.path"], values["bag.topic"], self.joints)
        return dict(zip(self.joints, sources))

    def _on_set_parameters(self, params: list) -> SetParametersResult:
        values = dict(self._values)
        for param in params:
            if param.name == "use_sim_time" and not param.value:
                return SetParametersResult(successful=False, reason=SIM_TIME_REFUSAL)
            spec = self._params.get(param.name)
            if spec is None:
                continue
            reason = refusal(spec, param.value)
            if reason:
                return SetParametersResult(successful=False, reason=f"{param.name}: {reason}")
            values[param.name] = param.value
        try:
            sources = self._build_sources(values)
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        self._values, self._sources = values, sources
        return SetParametersResult(successful=True)


def help_parameters() -> dict[str, tuple]:
    """The generator's parameters for ``--help``: the per-joint ones for its default
    joints."""
    base = reference_params()
    joints = next(p.default for p in base if p.name == "joints")
    return {topics.REFERENCE_NODE: (*base, *reference_joint_params(joints))}


def main(args: list[str] | None = None) -> None:
    sys.exit(spin_node(ReferenceGeneratorNode, args, help_parameters))


if __name__ == "__main__":
    main()
