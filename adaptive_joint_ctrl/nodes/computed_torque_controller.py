"""``computed_torque_controller``: centralized computed torque for every joint, one managed
(lifecycle) node.

Computed torque needs the whole arm's state, so unlike ``joint_controller`` one node
serves all joints. Per state of the arm (every joint's sample on ``<joint>/joint_state``
with one stamp) it looks every joint's reference up by
the sample's stamp in the reference generator's streams on ``<joint>/reference``
(``runtime/reference_input.py``), runs one step of ``ComputedTorqueController``
(core/computed_torque.py) and publishes each ``<joint>/effort`` and
``~/<joint>/controller_state`` stamped with the sample's stamp, as ``joint_controller``
does for its joint. A reference point beyond its joint's URDF limits (the per-joint
arrays ``limits.lower``, ``limits.upper``, ``limits.velocity``, entry ``j`` for
``joint_names[j]``: the joint controllers' ``limits.*``) is refused, as that
controller refuses it. The ``LawOutput`` slots in the controller state are those
documented in ``ComputedTorqueController``.

Its model of the arm is the plant's arm, built from the plant's options (``model``,
``urdf_path``, ``locked_joints``, ``armature``, ``payload_offset``, ``friction``,
``model_params.*``; ``plant_sim.plant_config.arm_from_params``) but always on Pinocchio
(or eq. 4.1 for the two-link arm): the plant's ``engine`` steps the arm, it does not
change the model the controller inverts.

``model_knowledge`` chooses what the controller is told: ``exact`` uses the payload and
gravity schedule given by ``payload_kg``, ``gravity_scale`` and ``disturbances`` (the
plant's own parameters, so pass the same params file section values); ``nominal`` uses
the model without payload at nominal gravity.

By default it reads the per-joint states: a lockstep plant resends those while an answer
is missing. With ``state_interface: joint_states`` it takes the arm's state from a
joint_state_broadcaster's ``joint_states`` instead: one message carries every joint (in
any order, others besides), so each message is one state of the arm, stepped by the rule
of ``runtime/hardware_stamps.py`` as a joint controller on that interface
(docs/ros2_control.md). Lifecycle, ``autostart``, the answers to repeated, stale, early
and gapped stamps, and the refusals are every controller's
(``runtime/controller_base.py``): a state the plant resends because an answer did not
reach it gets the same answer again.
"""

from __future__ import annotations

import sys
from typing import Any

import yaml

from adaptive_joint_ctrl.core.computed_torque import ComputedTorqueController, JointGains
from adaptive_joint_ctrl.core.guard import (
    JointLimits,
    Refusal,
    arm_refusal,
    limits_refusal,
    reference_refusal,
)
from adaptive_joint_ctrl.core.law import LawOutput
from adaptive_joint_ctrl.core.params import check_fields
from adaptive_joint_ctrl.core.reference import ReferenceSample
from adaptive_joint_ctrl.interface import conversions, topics
from adaptive_joint_ctrl.interface.conversions import BadInput, JointState
from adaptive_joint_ctrl.interface.parameters import (
    computed_torque_joint_params,
    computed_torque_node_params,
    plant_arm_params,
)
from adaptive_joint_ctrl.interface.topics import Topic
from adaptive_joint_ctrl.runtime import answer_sequencer as seq
from adaptive_joint_ctrl.runtime import hardware_stamps
from adaptive_joint_ctrl.runtime.controller_base import ControllerNode
from adaptive_joint_ctrl.runtime.endpoints import subscription
from adaptive_joint_ctrl.runtime.joint_states_stream import SLOW, STREAM_KEYS, JointStatesStream
from adaptive_joint_ctrl.runtime.node_process import spin_node
from adaptive_joint_ctrl.runtime.params import declare
from plant_sim.disturbances import DisturbanceSchedule, disturbance_from_dict
from plant_sim.model import PlantConditions
from plant_sim.plant_config import arm_from_params


def _schedule(cfg: dict[str, Any], joint_names: tuple[str, ...]) -> DisturbanceSchedule:
    try:
        entries = yaml.safe_load(cfg["disturbances"]) or []
        events = tuple(disturbance_from_dict(entry) for entry in entries)
        return DisturbanceSchedule(joint_names, events, PlantConditions(
            cfg["payload_kg"], cfg["gravity_scale"]))
    except (yaml.YAMLError, TypeError, KeyError, AttributeError) as error:
        raise ValueError(f"disturbances: {error}") from error


# The per-joint arrays of each joint's URDF limits (``core.guard.JointLimits``).
LIMIT_KEYS = ("limits.lower", "limits.upper", "limits.velocity")
# Stamps whose joint samples are being gathered at once (a newer one drops the oldest).
ASSEMBLED_STAMPS = 4


class ComputedTorqueControllerNode(ControllerNode):
    """All joints' computed-torque controller; see the module docstring."""

    command_topic = None

    def __init__(self, node_name: str = topics.COMPUTED_TORQUE_NODE, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        cfg = declare(self, plant_arm_params())
        cfg.update(declare(self, [spec for spec in computed_torque_node_params(cfg)
                                  if spec.name not in cfg]))
        self.joint_names = tuple(cfg["joint_names"])
        cfg.update(declare(self, computed_torque_joint_params(len(self.joint_names))))
        self._cfg = cfg
        self.controller = self._build_controller(cfg)
        self._limits = self._joint_limits(cfg)
        self._hardware = cfg["state_interface"] == "joint_states"
        period_ns = int(round(cfg["control_period"] * 1e9))
        self._states_stream = JointStatesStream(self, period_ns, cfg["stamp_jitter"])
        self._setup(cfg, self.joint_names, keys=("joint_samples", *STREAM_KEYS),
                    error_keys=(SLOW,))
        if self._hardware:
            self.sequencer = hardware_stamps.HardwareSequencer(period_ns, cfg["stamp_jitter"])
        self.get_logger().info(
            f"computed torque ({cfg['model_knowledge']} model) for joints "
            f"{list(self.joint_names)}")
        self._start(cfg["autostart"])

    def _build_controller(self, cfg: dict[str, Any]) -> ComputedTorqueController:
        n = len(self.joint_names)
        for name in ("natural_frequency", "damping_ratio", "effort_limits", *LIMIT_KEYS):
            if len(cfg[name]) != n:
                raise ValueError(f"{name} needs {n} values (one per joint), got "
                                 f"{len(cfg[name])}")
        gains = [JointGains(float(w), float(z), float(limit)) for w, z, limit in zip(
            cfg["natural_frequency"], cfg["damping_ratio"], cfg["effort_limits"])]
        model = arm_from_params(cfg, self.joint_names)
        if cfg["model_knowledge"] == "exact":
            conditions_at = _schedule(cfg, self.joint_names).conditions_at
        else:
            nominal = PlantConditions(payload_kg=0.0, gravity_scale=1.0)

            def conditions_at(_t: float) -> PlantConditions:
                return nominal
        return ComputedTorqueController(model, gains, conditions_at)

    def _joint_limits(self, cfg: dict[str, Any]) -> dict[str, JointLimits]:
        """Each joint's URDF limits, from its entries of the ``limits.*`` arrays."""
        limits = {}
        for j, joint in enumerate(self.joint_names):
            try:
                limits[joint] = JointLimits(*(float(cfg[key][j]) for key in LIMIT_KEYS))
                check_fields(limits[joint])
            except ValueError as error:
                raise ValueError(f"limits of joint {joint!r}: {error}") from error
        return limits

    def _reference_check_of(self, joint: str) -> Any:
        limits = self._limits[joint]
        return lambda ref: reference_refusal(ref, self._bounds) or limits_refusal(ref, limits)

    # --- inputs and the step ---------------------------------------------------------

    def _state_topic(self, joint: str) -> Topic:
        return topics.computed_torque_state(joint)

    def _subscribe(self) -> tuple[Any, list[Any]]:
        if self._hardware:
            return subscription(self, topics.JOINT_STATES, self._on_joint_states,
                                topics.CONTROL_INPUT), []
        # The per-joint states, which a lockstep plant resends while an answer is missing
        # (the plant also starts stepping only once each of them has a reader).
        subs = [subscription(self, topics.joint_state(joint),
                             lambda msg, joint=joint: self._on_joint_state(joint, msg),
                             topics.CONTROL_INPUT) for joint in self.joint_names]
        return subs[0], subs[1:]

    def _state_inputs(self, others: list[Any]) -> list[Any]:
        return others

    def _forget_inputs(self) -> None:
        self._arriving: dict[int, dict[str, conversions.JointSampleMsg]] = {}
        self._states_stream.reset()

    def _on_joint_states(self, msg: JointState) -> None:
        """A joint_state_broadcaster's sample: every joint's entry, by name."""
        try:
            samples = [conversions.parse_joint_of_states(msg, j) for j in self.joint_names]
        except BadInput as error:
            self.diagnostics.bad_input(error.kind, f"joint_states rejected: {error}")
            return
        self._states_stream.take(conversions.ArmStateMsg(
            samples[0].stamp_ns, tuple(s.position for s in samples),
            tuple(s.velocity for s in samples), ()))

    def _on_joint_state(self, joint: str, msg: JointState) -> None:
        """One joint's sample; the arm's state is complete once every joint's sample of
        its stamp has come."""
        try:
            sample = conversions.parse_single_joint_state(msg, joint)
        except BadInput as error:
            self.diagnostics.bad_input(error.kind, f"{joint}/joint_state rejected: {error}")
            return
        self.diagnostics.count("joint_samples")
        samples = self._arriving.setdefault(sample.stamp_ns, {})
        samples[joint] = sample
        if len(samples) < len(self.joint_names):
            if len(self._arriving) > ASSEMBLED_STAMPS:
                del self._arriving[min(self._arriving)]
            return
        del self._arriving[sample.stamp_ns]
        ordered = [samples[j] for j in self.joint_names]
        self._on_sample(conversions.ArmStateMsg(
            sample.stamp_ns, tuple(s.position for s in ordered),
            tuple(s.velocity for s in ordered), ()))

    def _measured(self, sample: conversions.ArmStateMsg
                  ) -> tuple[tuple[float, ...], tuple[float, ...]]:
        return sample.positions, sample.velocities

    def _compute(self, state: conversions.ArmStateMsg, verdict: str,
                 refs: list[ReferenceSample]) -> list[LawOutput] | Refusal:
        q, qd = state.positions, state.velocities
        if verdict == seq.LATE:  # the law has no state to step over the measured dt
            self.diagnostics.count("late_states")
        refusal = arm_refusal(q, qd, refs, None, self._bounds, self.joint_names)
        if refusal is not None:
            return refusal
        outputs = self.controller.compute(state.stamp_ns / conversions.NS_PER_S, q, qd,
                                          refs, 0.0)
        return arm_refusal(q, qd, refs, outputs, self._bounds, self.joint_names) or outputs

    def _reset_law(self) -> str:
        self.controller.reset()
        return "computed torque: state zeroed"


def help_parameters() -> dict[str, tuple]:
    """The computed-torque controller's parameters for ``--help``, the per-joint ones
    for the default model's joints."""
    base = computed_torque_node_params()
    joints = next(p.default for p in base if p.name == "joint_names")
    return {"computed_torque_controller": (*base,
                                           *computed_torque_joint_params(len(joints)))}


def main(args: list[str] | None = None) -> None:
    sys.exit(spin_node(ComputedTorqueControllerNode, args, help_parameters))


if __name__ == "__main__":
    main()
