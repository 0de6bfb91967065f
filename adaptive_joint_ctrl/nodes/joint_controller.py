"""``joint_controller``: one joint's control law as a managed (lifecycle) ROS 2 node.

Per state sample on ``<joint>/joint_state`` it looks the reference up by the sample's
stamp (``runtime/reference_input.py``: the generator's stream on ``<joint>/reference`` and
trajectories sent to ``~/joint_trajectory``), runs one step of its ``JointLaw`` (any type
of ``law_types()``, chosen by ``controller_type``) and publishes ``<joint>/effort``
stamped with the sample's stamp, plus ``~/controller_state``.

With ``state_interface: joint_states`` it takes its state from a joint_state_broadcaster's
``joint_states`` instead (every joint, any order, the hardware's stamps), picks its joint
by name and steps by the rule of ``runtime/hardware_stamps.py`` (docs/ros2_control.md).
References beyond the URDF's limits (``limits.*``) are refused.

Lifecycle, ``autostart``, the answers to repeated, stale, early and gapped stamps, and
the refusals (states, references and steps beyond ``bounds.*``: ``refused_steps``, ERROR,
nothing published, the law keeps its state) are every controller's:
``runtime/controller_base.py``, docs/ros_interface.md and docs/reliability.md.
"""

from __future__ import annotations

import sys
from typing import Any

from rcl_interfaces.msg import SetParametersResult

from adaptive_joint_ctrl.core.controllers import build_joint_law
from adaptive_joint_ctrl.core.guard import (
    JointLimits,
    Refusal,
    guarded_compute,
    limits_refusal,
    reference_refusal,
)
from adaptive_joint_ctrl.core.law import (
    InertiaEstimate,
    JointLaw,
    JointSample,
    LawOutput,
    inertia_estimate_from_params,
)
from adaptive_joint_ctrl.core.reference import ReferenceSample
from adaptive_joint_ctrl.interface import cdr, conversions, topics
from adaptive_joint_ctrl.interface.conversions import BadInput, JointState
from adaptive_joint_ctrl.interface.parameters import (
    controller_law_params,
    controller_params,
    joint_refusal,
    refusal,
    specs_by_name,
)
from adaptive_joint_ctrl.interface.topics import Topic
from adaptive_joint_ctrl.runtime import answer_sequencer as seq
from adaptive_joint_ctrl.runtime import hardware_stamps
from adaptive_joint_ctrl.runtime.controller_base import ControllerNode
from adaptive_joint_ctrl.runtime.endpoints import subscription
from adaptive_joint_ctrl.runtime.joint_states_stream import SLOW, STREAM_KEYS, JointStatesStream
from adaptive_joint_ctrl.runtime.node_process import spin_node
from adaptive_joint_ctrl.runtime.params import declare

# Coupled-joint samples kept for the chapter 5 estimate: it needs only the previous one.
COUPLED_HISTORY = 16


class JointControllerNode(ControllerNode):
    """One joint's controller; see the module docstring and docs/ros_interface.md."""

    def __init__(self, node_name: str = "joint_controller", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        own = declare(self, controller_params())
        self.joint = own["joint"]
        refused = joint_refusal(self.joint, own["joint_names"])
        if refused:
            raise ValueError(refused)
        self.controller_type = own["controller_type"]
        self._law_params = specs_by_name(controller_law_params(self.controller_type))
        self._law_values = declare(self, self._law_params.values())
        self._law = self._build_law(self._law_values)
        self._estimate = self._build_estimate(self._law_values)
        if self.coupled_joint == self.joint:
            raise ValueError("inertia_estimate.coupled_joint must name another joint")
        self._limits = JointLimits(own["limits.lower"], own["limits.upper"],
                                   own["limits.velocity"])
        self._hardware = own["state_interface"] == "joint_states"
        period_ns = int(round(own["control_period"] * 1e9))
        self._states_stream = JointStatesStream(self, period_ns, own["stamp_jitter"])
        self._setup(own, (self.joint,), keys=("trajectories", *STREAM_KEYS),
                    error_keys=(SLOW,), reference_check=self._reference_check)
        if self._hardware:
            self.sequencer = hardware_stamps.HardwareSequencer(period_ns, own["stamp_jitter"])
        self._state_reader = cdr.JointSampleReader(self.joint)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.get_logger().info(
            f"joint {self.joint!r}, {self.controller_type}, dt = {self._dt} s; "
            f"{self._coupling_text()}")
        self._start(own["autostart"])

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
                f"{self.coupled_joint}/joint_state and uses its previous-sample position")

    def _on_set_parameters(self, params: list) -> SetParametersResult:
        values = dict(self._law_values)
        for param in params:
            spec = self._law_params.get(param.name)
            if spec is None:
                continue  # read-only and unknown names are refused by rclpy itself
            reason = refusal(spec, param.value)
            if reason:
                return SetParametersResult(successful=False, reason=f"{param.name}: {reason}")
            values[param.name] = param.value
        try:
            law = self._build_law(values)
            estimate = self._build_estimate(values)
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        self._apply(values, law, estimate)
        return SetParametersResult(successful=True)

    def _apply(self, values: dict[str, Any], law: JointLaw,
               estimate: InertiaEstimate | None) -> None:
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

    # --- inputs ----------------------------------------------------------------------

    @property
    def reference(self):
        """The joint's reference input (None before ``configure``)."""
        return self._inputs.get(self.joint)

    @property
    def _effort_pub(self) -> Any:
        return self._effort_pubs.get(self.joint)

    @property
    def _state_pub(self) -> Any:
        return self._state_pubs.get(self.joint)

    def _state_topic(self, joint: str) -> Topic:
        return topics.CONTROLLER_STATE

    def _reference_check(self, ref: ReferenceSample) -> Refusal | None:
        return reference_refusal(ref, self._bounds) or limits_refusal(ref, self._limits)

    def _subscribe(self) -> tuple[Any, list[Any]]:
        # Taken serialized: the per-step state is read without building its message.
        if self._hardware:
            state_sub = subscription(self, topics.JOINT_STATES, self._on_joint_states,
                                     topics.CONTROL_INPUT)
        else:
            state_sub = subscription(self, topics.joint_state(self.joint),
                                     self._on_serialized_state, topics.CONTROL_INPUT,
                                     raw=True)
        others = []
        if self.coupled_joint is not None and not self._hardware:
            others.append(subscription(self, topics.joint_state(self.coupled_joint),
                                       self._on_coupled, topics.CONTROL_INPUT))
        return state_sub, others

    def _state_inputs(self, others: list[Any]) -> list[Any]:
        return others

    def _forget_inputs(self) -> None:
        self._coupled_positions: dict[int, float] = {}
        self._states_stream.reset()

    def _on_coupled(self, msg: JointState) -> None:
        try:
            sample = conversions.parse_single_joint_state(msg, self.coupled_joint or "")
        except BadInput as error:
            self.diagnostics.bad_input(error.kind, f"coupled joint_state rejected: {error}")
            return
        self._keep_coupled(sample.stamp_ns, sample.position)
        self._retry_pending()

    def _keep_coupled(self, stamp_ns: int, position: float) -> None:
        self._coupled_positions[stamp_ns] = position
        if len(self._coupled_positions) > COUPLED_HISTORY:
            del self._coupled_positions[min(self._coupled_positions)]

    def _on_serialized_state(self, data: bytes) -> None:
        try:
            sample = self._state_reader.sample(data)
        except BadInput as error:
            self.diagnostics.bad_input(error.kind, f"joint_state rejected: {error}")
            return
        self._on_sample(sample)

    def _on_joint_states(self, msg: JointState) -> None:
        """A joint_state_broadcaster's sample (every joint, any order: taken as a
        message): this joint's entry, its lead checked against the stream's own stamps."""
        try:
            sample = conversions.parse_joint_of_states(msg, self.joint)
            if self.coupled_joint is not None:
                coupled = conversions.parse_joint_of_states(msg, self.coupled_joint)
                self._keep_coupled(coupled.stamp_ns, coupled.position)
        except BadInput as error:
            self.diagnostics.bad_input(error.kind, f"joint_states rejected: {error}")
            return
        self._states_stream.take(sample)

    def _measured(self, sample: conversions.JointSampleMsg
                  ) -> tuple[tuple[float], tuple[float]]:
        return (sample.position,), (sample.velocity,)

    # --- the step --------------------------------------------------------------------

    def _inertia(self, stamp_ns: int, verdict: str) -> float | None:
        """Eq. 5.1 estimate, None while the coupled sample it needs has not arrived."""
        if self._estimate is None:
            return 1.0
        if self.coupled_joint is None:
            return self._estimate()
        # As DecentralizedController: the previous step's coupled position, or the
        # current one at the first step (and after a gap).
        consecutive = self.sequencer.consecutive(verdict)
        position = self._coupled_positions.get(
            self.sequencer.last_ns if consecutive else stamp_ns)
        return None if position is None else self._estimate(position)

    def _compute(self, sample: conversions.JointSampleMsg, verdict: str,
                 refs: list[ReferenceSample]) -> list[LawOutput] | Refusal | None:
        inertia = self._inertia(sample.stamp_ns, verdict)
        if inertia is None:
            return None
        ref = refs[0]
        dt = self._dt
        if verdict == seq.LATE:
            dt = self.sequencer.step_dt(sample.stamp_ns, verdict, self._dt)
            self.diagnostics.count("late_states")
        out = guarded_compute(self._law, JointSample(
            sample.position, sample.velocity, ref.position, ref.velocity, ref.acceleration,
            inertia), dt, self._bounds, adapt=self.adapting)
        return out if isinstance(out, Refusal) else [out]

    def _reset_law(self) -> str:
        self._law.reset()
        return f"{self.joint}: adaptation zeroed"


def help_parameters() -> dict[str, tuple]:
    """A joint controller's parameters for ``--help``, its default law's included."""
    own = controller_params()
    law = next(p.default for p in own if p.name == "controller_type")
    return {"joint_controller": (*own, *controller_law_params(law))}


def main(args: list[str] | None = None) -> None:
    sys.exit(spin_node(JointControllerNode, args, help_parameters))


if __name__ == "__main__":
    main()
