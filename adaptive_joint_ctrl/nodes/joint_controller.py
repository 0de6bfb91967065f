"""``joint_controller``: one joint's control law as a ROS 2 node.

Per state sample on ``/<joint>/joint_state`` it looks the reference up by the sample's
stamp in the latched horizon from ``/<joint>/reference``, runs one step of its
``JointLaw`` (any type of ``law_types()``, chosen by ``controller_type``) and publishes
``/<joint>/effort`` stamped with the sample's stamp, plus ``/<joint>/controller_state``.
It holds no clock of its own: the stamps are the time, so lockstep and realtime runs
look the same to it. See docs/ros_interface.md.
"""

from __future__ import annotations

import sys
import time
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from std_srvs.srv import Trigger

from adaptive_joint_ctrl.core.controllers import build_joint_law, law_types
from adaptive_joint_ctrl.core.law import (
    InertiaEstimate,
    JointLaw,
    JointSample,
    inertia_estimate_from_params,
)
from adaptive_joint_ctrl.interface import conversions
from adaptive_joint_ctrl.interface.conversions import BadInput, JointState, JointTrajectory
from adaptive_joint_ctrl.interface.parameters import RosParam, law_params, refusal
from adaptive_joint_ctrl.interface.topics import (
    MAX_RECORD_DEPTH,
    TELEMETRY_DEPTH,
    control_input_qos,
    control_loop_qos,
    reference_qos,
    telemetry_qos,
)
from adaptive_joint_ctrl.runtime.diagnostics import LogHistogram, NodeDiagnostics
from adaptive_joint_ctrl.runtime.node_process import spin_node
from adaptive_joint_ctrl.runtime.params import declare

MISSING_REFERENCE = "missing_reference"
BAD_KEYS = (conversions.NON_FINITE, conversions.WRONG_JOINT, conversions.BAD_ARRAYS,
            conversions.STALE_STAMP, conversions.MISSING_ACCELERATION, MISSING_REFERENCE)
# Coupled-joint samples kept for the chapter 5 estimate: it needs only the previous one.
COUPLED_HISTORY = 16


def node_params() -> tuple[RosParam, ...]:
    """The controller's own parameters (the law's come from its type)."""
    return (
        RosParam("joint", "", "name of the joint this node controls", read_only=True),
        RosParam("controller_type", "thesis_adaptive", "law type, a key of law_types()",
                 choices=tuple(sorted(law_types())), read_only=True),
        RosParam("control_period", 0.001, "dt the law integrates over, s", 1e-6, 10.0),
        RosParam("extra_subscribers", 0, "readers (recorder, collector) of "
                 "/<joint>/controller_state, and of /<joint>/effort besides the plant, that "
                 "must have matched before the first answer", 0, 100, read_only=True),
        RosParam("record_depth", TELEMETRY_DEPTH, "keep-last depth of the "
                 "/<joint>/controller_state writer: how many steps a passive reader may "
                 "fall behind without a loss", 1, MAX_RECORD_DEPTH, read_only=True),
    )


class JointControllerNode(Node):
    """One joint's controller; see the module docstring and docs/ros_interface.md."""

    def __init__(self, node_name: str = "joint_controller", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        own = declare(self, node_params())
        self.joint = own["joint"]
        if not self.joint:
            raise ValueError("parameter 'joint' is required (the joint this node controls)")
        self.controller_type = own["controller_type"]
        self._dt = own["control_period"]
        self._extra_subscribers = own["extra_subscribers"]
        self._law_params = {p.name: p for p in law_params(self.controller_type)}
        self._law_params["inertia_estimate.coupled_joint"] = RosParam(
            "inertia_estimate.coupled_joint", "", "coupled joint (fixed at start-up)",
            read_only=True)
        self._law_values = declare(self, self._law_params.values())
        self._law = self._build_law(self._law_values)
        self._estimate = self._build_estimate(self._law_values)
        self._horizon: conversions.ReferenceHorizon | None = None
        self._last_stamp_ns: int | None = None
        self._previous_stamp_ns: int | None = None
        self._pending: conversions.JointSampleMsg | None = None
        # A sample that came before every reader of the answers matched (they would lose
        # the answer), and the timer that answers it once they have.
        self._held_for_readers: conversions.JointSampleMsg | None = None
        self._readers_timer = self.create_timer(0.01, self._check_readers)
        self._coupled_positions: dict[int, float] = {}
        # Wall time of the step, and this thread's CPU time in it: their p99s differ by
        # the preemptions of a loaded machine (docs/performance.md).
        self._compute_ns = LogHistogram()
        self._compute_cpu_ns = LogHistogram()
        self.diagnostics = NodeDiagnostics(self, BAD_KEYS, ("steps", "saturated",
                                                            "references", "resets",
                                                            "repeated_answers"),
                                           refresh=self._report_timing)
        self._effort_pub = None
        self._effort_buffer = conversions.EffortBuffer(self.joint)
        self._state_buffer = conversions.ControllerStateBuffer()
        self._state_pub = self.create_publisher(
            JointState, f"/{self.joint}/controller_state", telemetry_qos(own["record_depth"]))
        self.create_subscription(JointState, f"/{self.joint}/joint_state", self._on_state,
                                 control_input_qos())
        self.create_subscription(JointTrajectory, f"/{self.joint}/reference",
                                 self._on_reference, reference_qos())
        self._subscribe_coupled()
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.get_logger().info(
            f"controlling joint {self.joint!r} with {self.controller_type} "
            f"dt = {self._dt} s; {self._coupling_text()}")

    # --- configuration -------------------------------------------------------------

    def _build_law(self, values: dict[str, Any]) -> JointLaw:
        law_values = {k: v for k, v in values.items() if not k.startswith("inertia_estimate.")}
        return build_joint_law(self.controller_type, law_values)

    @staticmethod
    def _build_estimate(values: dict[str, Any]) -> InertiaEstimate | None:
        return inertia_estimate_from_params(
            {k: v for k, v in values.items() if k.startswith("inertia_estimate.")})

    @property
    def coupled_joint(self) -> str | None:
        return None if self._estimate is None else self._estimate.coupled_joint

    def _coupling_text(self) -> str:
        if self._estimate is None:
            return "no inertia estimate: decentralized, own joint only"
        if self.coupled_joint is None:
            return f"constant inertia estimate {self._estimate()} kg m^2: decentralized"
        return (f"inertia estimate coupled to joint {self.coupled_joint!r}: subscribes to "
                f"/{self.coupled_joint}/joint_state and uses its previous-sample position")

    def _subscribe_coupled(self) -> None:
        coupled = self.coupled_joint
        if coupled is None:
            return
        if coupled == self.joint:
            raise ValueError("inertia_estimate.coupled_joint must name another joint")
        self.create_subscription(JointState, f"/{coupled}/joint_state", self._on_coupled,
                                 control_input_qos())

    def _on_set_parameters(self, params: list) -> SetParametersResult:
        values = dict(self._law_values)
        period = self._dt
        for param in params:
            spec = self._law_params.get(param.name)
            if param.name == "control_period":
                spec = node_params()[2]
            if spec is None:
                continue  # read-only and unknown names are refused by rclpy itself
            reason = refusal(spec, param.value)
            if reason:
                return SetParametersResult(successful=False, reason=f"{param.name}: {reason}")
            if param.name == "control_period":
                period = param.value
            else:
                values[param.name] = param.value
        try:
            law = self._build_law(values)
            estimate = self._build_estimate(values)
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        self._apply(values, law, estimate, period)
        return SetParametersResult(successful=True)

    def _apply(self, values: dict[str, Any], law: JointLaw, estimate: InertiaEstimate | None,
               period: float) -> None:
        """New parameters from the next step on, keeping the adaptation state."""
        if values != self._law_values:
            if hasattr(self._law, "config") and type(getattr(law, "config", None)) is type(
                    self._law.config):
                self._law.config = law.config
            else:
                self.get_logger().warning(f"{self.controller_type} has no replaceable "
                                          "config: the new parameters restart its state")
                self._law = law
        self._law_values = values
        self._estimate = estimate
        self._dt = period

    # --- inputs ----------------------------------------------------------------------

    def _on_reference(self, msg: JointTrajectory) -> None:
        try:
            horizon = conversions.parse_reference(msg, self.joint)
        except BadInput as error:
            self.diagnostics.bad_input(error.kind, f"reference rejected: {error}")
            return
        self._horizon = horizon
        self.diagnostics.count("references")
        if self._effort_pub is None:
            # Offered only once a reference is held: a plant that waits for this
            # publisher to match knows the controller can answer.
            self._effort_pub = self.create_publisher(JointState, f"/{self.joint}/effort",
                                                     control_loop_qos())

    def _on_coupled(self, msg: JointState) -> None:
        try:
            sample = conversions.parse_single_joint_state(msg, self.coupled_joint or "")
        except BadInput as error:
            self.diagnostics.bad_input(error.kind, f"coupled joint_state rejected: {error}")
            return
        self._coupled_positions[sample.stamp_ns] = sample.position
        if len(self._coupled_positions) > COUPLED_HISTORY:
            del self._coupled_positions[min(self._coupled_positions)]
        if self._pending is not None:
            pending, self._pending = self._pending, None
            self._step(pending)

    def _on_state(self, msg: JointState) -> None:
        try:
            sample = conversions.parse_single_joint_state(msg, self.joint)
        except BadInput as error:
            self.diagnostics.bad_input(error.kind, f"joint_state rejected: {error}")
            return
        if sample.stamp_ns == self._last_stamp_ns:
            self._repeat_answer()
            return
        if self._last_stamp_ns is not None and sample.stamp_ns <= self._last_stamp_ns:
            self.diagnostics.bad_input(
                conversions.STALE_STAMP, f"joint_state stamp {sample.stamp_ns} ns is not "
                f"after the last answered {self._last_stamp_ns} ns; ignored")
            return
        self._step(sample)

    def _repeat_answer(self) -> None:
        """The plant republished the state just answered (it did not get the answer):
        the same effort again, without a second step of the law."""
        self._effort_pub.publish(self._effort_buffer.message)
        self._state_pub.publish(self._state_buffer.message)
        self.diagnostics.count("repeated_answers")

    def _readers_missing(self) -> list[str]:
        """Readers of this node's answers not matched yet (the effort publisher exists)."""
        extra = self._extra_subscribers
        return [f"{wanted} readers of {pub.topic_name}" for pub, wanted in (
            (self._effort_pub, 1 + extra), (self._state_pub, extra))
            if pub.get_subscription_count() < wanted]

    def _check_readers(self) -> None:
        if self._effort_pub is None:
            return
        missing = self._readers_missing()
        if missing:
            if self._held_for_readers is not None:
                self.diagnostics.warn_limited("readers", f"holding the answer to the state at "
                                              f"{self._held_for_readers.stamp_ns} ns: waiting "
                                              f"for {missing}")
            return
        self.destroy_timer(self._readers_timer)
        self._readers_timer = None
        held, self._held_for_readers = self._held_for_readers, None
        if held is not None:
            self._step(held)

    # --- the step --------------------------------------------------------------------

    def _inertia(self, stamp_ns: int) -> float | None:
        """Eq. 5.1 estimate, None while the coupled sample it needs has not arrived."""
        if self._estimate is None:
            return 1.0
        if self.coupled_joint is None:
            return self._estimate()
        # As DecentralizedController: the previous step's coupled position, or the
        # current one at the first step.
        wanted = self._previous_stamp_ns if self._previous_stamp_ns is not None else stamp_ns
        position = self._coupled_positions.get(wanted)
        return None if position is None else self._estimate(position)

    def _step(self, sample: conversions.JointSampleMsg) -> None:
        # The CPU clock outside the wall window: reading it is a system call (no vDSO).
        cpu_started = time.thread_time_ns()
        started = time.perf_counter_ns()
        # No Python frame from here to the law where it can be helped: each costs several
        # us when the caches are cold, as they are in a loaded node (docs/performance.md).
        # So an exact point straight from the dict, 1.0 without calling _inertia, and the
        # JointSample by tuple.__new__ (the namedtuple's own __new__ is a Python function).
        ref = None if self._horizon is None else (
            self._horizon.points.get(sample.stamp_ns) or self._horizon.lookup(sample.stamp_ns))
        if ref is None or self._effort_pub is None:
            self.diagnostics.bad_input(
                MISSING_REFERENCE, f"no reference at {sample.stamp_ns} ns; no effort sent")
            return
        if self._readers_timer is not None:
            self._held_for_readers = sample
            return
        inertia = 1.0 if self._estimate is None else self._inertia(sample.stamp_ns)
        if inertia is None:
            self._pending = sample
            return
        out = self._law.compute(tuple.__new__(JointSample, (
            sample.position, sample.velocity, ref.position, ref.velocity, ref.acceleration,
            inertia)), self._dt)
        elapsed_ns = time.perf_counter_ns() - started
        cpu_ns = time.thread_time_ns() - cpu_started
        self._compute_ns.add(elapsed_ns)
        self._compute_cpu_ns.add(cpu_ns)
        self._last_stamp_ns = sample.stamp_ns
        self._previous_stamp_ns = sample.stamp_ns
        self._effort_pub.publish(self._effort_buffer.effort(sample.stamp_ns, out.effort))
        self._state_pub.publish(self._state_buffer.state(
            sample.stamp_ns, ref.position - sample.position, ref.velocity - sample.velocity,
            out))
        self.diagnostics.count("steps")
        if out.saturated:
            self.diagnostics.count("saturated")

    def _report_timing(self) -> None:
        if self._compute_ns.count:
            self.diagnostics.set_values({
                "compute_us_p50": f"{self._compute_ns.quantile(0.5) / 1e3:.2f}",
                "compute_us_p99": f"{self._compute_ns.quantile(0.99) / 1e3:.2f}",
                "compute_us_max": f"{self._compute_ns.max / 1e3:.2f}",
                "compute_cpu_us_p50": f"{self._compute_cpu_ns.quantile(0.5) / 1e3:.2f}",
                "compute_cpu_us_p99": f"{self._compute_cpu_ns.quantile(0.99) / 1e3:.2f}"})

    def _on_reset(self, _request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        self._law.reset()
        self._last_stamp_ns = None
        self._previous_stamp_ns = None
        self._pending = None
        self.diagnostics.count("resets")
        response.success = True
        response.message = f"{self.joint}: adaptation zeroed, stamps accepted from 0"
        self.get_logger().info(response.message)
        return response


def main(args: list[str] | None = None) -> None:
    sys.exit(spin_node(JointControllerNode, args))


if __name__ == "__main__":
    main()
