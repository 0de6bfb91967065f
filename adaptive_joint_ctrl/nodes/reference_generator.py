"""``reference_generator``: publishes each joint's reference horizon, latched.

For every joint it samples a source object (``sample(t) -> ReferenceSample``) at the
control instants ``t_k = k * control_period``, ``k = 0 .. N`` with
``N = round(duration / control_period)``, and publishes them as one
``trajectory_msgs/JointTrajectory`` on ``/<joint>/reference`` (transient-local), with
``header.stamp = 0`` and ``time_from_start = t_k`` in integer ns. A controller then finds
the exact point of every state stamp. Changing a parameter republishes the horizon.

Sources (``source`` parameter): ``cycloid`` (eq. 4.3, ``cycloid.*`` parameters) and
``bag`` (issue 4: ``bag.path`` and ``bag.topic``, loaded by
``adaptive_joint_ctrl.bags.bag_reference.load_bag_reference``).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any, Protocol

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node

from adaptive_joint_ctrl.core.reference import CycloidReference, ReferenceSample
from adaptive_joint_ctrl.interface import conversions
from adaptive_joint_ctrl.interface.conversions import JointTrajectory
from adaptive_joint_ctrl.interface.parameters import (
    MAX_REFERENCE_POINTS,
    RosParam,
    reference_points_refusal,
    refusal,
)
from adaptive_joint_ctrl.interface.topics import reference_qos
from adaptive_joint_ctrl.runtime.diagnostics import NodeDiagnostics
from adaptive_joint_ctrl.runtime.node_process import spin_node
from adaptive_joint_ctrl.runtime.params import declare
from plant_sim.model import Puma560TwoLink

SOURCES = ("cycloid", "bag")


class ReferenceSource(Protocol):
    """A joint's reference as a function of time (s)."""

    def sample(self, t: float) -> ReferenceSample:
        """Reference at ``t``."""


def base_params() -> tuple[RosParam, ...]:
    return (
        RosParam("joints", list(Puma560TwoLink().joint_names), "joints to publish",
                 read_only=True),
        RosParam("source", "cycloid", "where the reference comes from", choices=SOURCES,
                 read_only=True),
        RosParam("control_period", 0.001, "spacing of the horizon points, s", 1e-6, 10.0),
        RosParam("duration", 3.0, "horizon length from t = 0, s; at most "
                 f"{MAX_REFERENCE_POINTS} points (duration / control_period)", 0.0, 1e6),
        RosParam("cycloid.period", 1.0, "cycloid motion time p, s", 1e-6, 1e6),
        RosParam("cycloid.t0", 0.0, "cycloid start time, s", -1e6, 1e6),
        RosParam("bag.path", "", "bag to take the reference from (source = bag)",
                 read_only=True),
        RosParam("bag.topic", "/joint_states", "topic of that bag (source = bag)",
                 read_only=True),
    )


def joint_params(joints: Sequence[str]) -> tuple[RosParam, ...]:
    params = []
    for joint in joints:
        params.append(RosParam(f"cycloid.{joint}.start", 0.0, f"{joint} start angle, rad",
                               -100.0, 100.0))
        params.append(RosParam(f"cycloid.{joint}.goal", 0.0, f"{joint} goal angle, rad",
                               -100.0, 100.0))
    return tuple(params)


def horizon(source: ReferenceSource, period_s: float, n_steps: int
            ) -> tuple[list[int], list[ReferenceSample]]:
    """Points at ``t_k = k * period_s`` (float, exactly as the offline runner evaluates
    it) for ``k = 0 .. n_steps``, with their instants in integer ns."""
    period_ns = int(round(period_s * 1e9))
    times = [k * period_ns for k in range(n_steps + 1)]
    samples = [source.sample(k * period_s) for k in range(n_steps + 1)]
    return times, samples


class ReferenceGeneratorNode(Node):
    """Publishes the latched reference horizons; see the module docstring."""

    def __init__(self, node_name: str = "reference_generator", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._params = {p.name: p for p in base_params()}
        values = declare(self, base_params())
        self.joints = tuple(values["joints"])
        self._params.update({p.name: p for p in joint_params(self.joints)})
        values.update(declare(self, joint_params(self.joints)))
        too_long = reference_points_refusal(values["duration"], values["control_period"])
        if too_long:
            raise ValueError(too_long)
        self._values = values
        self.diagnostics = NodeDiagnostics(self, (), ("publications",))
        self._pubs = {j: self.create_publisher(JointTrajectory, f"/{j}/reference",
                                               reference_qos()) for j in self.joints}
        self._sources = self._build_sources(values)
        self.publish_all()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)

    def _on_parameters_set(self, params: list) -> None:
        # Only the reference's own: spin_node declaring realtime_priority after start-up
        # republished the horizons, and a recorder that had just subscribed took both.
        if any(param.name in self._params for param in params):
            self.publish_all()

    def _build_sources(self, values: dict[str, Any]) -> dict[str, ReferenceSource]:
        if values["source"] == "bag":
            return self._bag_sources(values)
        return {j: CycloidReference(values[f"cycloid.{j}.start"], values[f"cycloid.{j}.goal"],
                                    values["cycloid.period"], values["cycloid.t0"])
                for j in self.joints}

    def _bag_sources(self, values: dict[str, Any]) -> dict[str, ReferenceSource]:
        # Issue 4 plugs the bag source in here.
        try:
            from adaptive_joint_ctrl.bags.bag_reference import load_bag_reference
        except ImportError as error:
            raise ValueError("source 'bag' needs adaptive_joint_ctrl.bags.bag_reference, which "
                             "is not installed") from error
        if not values["bag.path"]:
            raise ValueError("source 'bag' needs the bag.path parameter")
        sources = load_bag_reference(values["bag.path"], values["bag.topic"], self.joints)
        return dict(zip(self.joints, sources))

    def _on_set_parameters(self, params: list) -> SetParametersResult:
        values = dict(self._values)
        for param in params:
            spec = self._params.get(param.name)
            if spec is None:
                continue
            reason = refusal(spec, param.value)
            if reason:
                return SetParametersResult(successful=False, reason=f"{param.name}: {reason}")
            values[param.name] = param.value
        too_long = reference_points_refusal(values["duration"], values["control_period"])
        if too_long:
            return SetParametersResult(successful=False, reason=too_long)
        try:
            sources = self._build_sources(values)
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        self._values, self._sources = values, sources
        return SetParametersResult(successful=True)

    def publish_all(self) -> None:
        """Publish every joint's horizon from the current parameters."""
        period = self._values["control_period"]
        n_steps = int(round(self._values["duration"] / period))
        for joint in self.joints:
            times, samples = horizon(self._sources[joint], period, n_steps)
            self._pubs[joint].publish(conversions.reference_msg(joint, 0, times, samples))
        self.diagnostics.count("publications")
        self.get_logger().info(f"published {n_steps + 1} reference points per joint for "
                               f"{list(self.joints)} ({self._values['source']})")


def main(args: list[str] | None = None) -> None:
    sys.exit(spin_node(ReferenceGeneratorNode, args))


if __name__ == "__main__":
    main()
