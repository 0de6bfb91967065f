"""``computed_torque_controller``: centralized computed torque for every joint, one node.

Computed torque needs the whole arm's state, so unlike ``joint_controller`` one node
serves all joints. Per sample on ``/joint_states`` it looks every joint's reference up by
the sample's stamp in the latched horizons from ``/<joint>/reference``, runs one step of
``ComputedTorqueController`` (core/computed_torque.py) and publishes each
``/<joint>/effort`` and ``/<joint>/controller_state`` stamped with the sample's stamp,
exactly as ``joint_controller`` does for its joint. The ``LawOutput`` slots in
``controller_state`` are those documented in ``ComputedTorqueController``.

``model_knowledge`` chooses what the controller is told: ``exact`` uses the payload and
gravity schedule given by ``payload_kg``, ``gravity_scale`` and ``disturbances`` (the
plant's own parameters, so pass the same params file section values); ``nominal`` uses
the model without payload at nominal gravity.

The plant starts stepping only once every ``/<joint>/joint_state`` has a reader, so this
node also subscribes to those; it computes from ``/joint_states`` alone and uses the
per-joint samples only to count them.
"""

from __future__ import annotations

import sys
from typing import Any

import yaml
from rclpy.node import Node
from std_srvs.srv import Trigger

from adaptive_joint_ctrl.core.computed_torque import ComputedTorqueController, JointGains
from adaptive_joint_ctrl.interface import conversions
from adaptive_joint_ctrl.interface.conversions import BadInput, JointState, JointTrajectory
from adaptive_joint_ctrl.interface.parameters import RosParam
from adaptive_joint_ctrl.interface.topics import (
    MAX_RECORD_DEPTH,
    TELEMETRY_DEPTH,
    control_input_qos,
    control_loop_qos,
    reference_qos,
    telemetry_qos,
)
from adaptive_joint_ctrl.runtime.diagnostics import NodeDiagnostics
from adaptive_joint_ctrl.runtime.node_process import spin_node
from adaptive_joint_ctrl.runtime.params import declare
from plant_sim.disturbances import DisturbanceSchedule, disturbance_from_dict
from plant_sim.model import PlantConditions, Puma560Params
from plant_sim.models import (
    DEFAULT_MODEL,
    MODEL_KINDS,
    NO_OFFSET,
    build_arm_model,
    model_joint_names,
)

MISSING_REFERENCE = "missing_reference"
BAD_KEYS = (conversions.NON_FINITE, conversions.WRONG_JOINT, conversions.BAD_ARRAYS,
            conversions.STALE_STAMP, conversions.MISSING_ACCELERATION, MISSING_REFERENCE)
KNOWLEDGE = ("exact", "nominal")


def model_param() -> RosParam:
    """The arm model the controller inverts, read first: the joint names' default is its
    joints."""
    return RosParam("model", DEFAULT_MODEL, "arm model: puma560_2link (thesis eq. 4.1) or "
                    "puma560 (six joints, Pinocchio)", choices=MODEL_KINDS, read_only=True)


def base_params(model: str = DEFAULT_MODEL) -> tuple[RosParam, ...]:
    """Parameters read before the joint count is known, for the arm ``model``."""
    model_defaults = Puma560Params()
    return (
        RosParam("joint_names", list(model_joint_names(model)), "joints, model order "
                 "(default: the model's)", read_only=True),
        *(RosParam(f"model_params.{name}", float(getattr(model_defaults, name)),
                   f"model constant {name} of eq. 4.1 (SI; puma560_2link only)", -1e6, 1e6,
                   read_only=True)
          for name in Puma560Params.__dataclass_fields__),
        RosParam("payload_offset", list(NO_OFFSET), "payload position in frame {6}, m "
                 "(puma560 only)", read_only=True),
        RosParam("friction", False, "the table's joint friction (puma560 only)",
                 read_only=True),
        RosParam("model_knowledge", "exact", "exact: told the payload/gravity schedule; "
                 "nominal: no payload, nominal gravity", choices=KNOWLEDGE, read_only=True),
        RosParam("payload_kg", 0.0, "initial payload the exact model assumes, kg", 0.0, 1e4,
                 read_only=True),
        RosParam("gravity_scale", 1.0, "initial gravity multiplier the exact model assumes",
                 -100.0, 100.0, read_only=True),
        RosParam("disturbances", "[]", "the plant's disturbance schedule (YAML list); the "
                 "exact model follows its payload and gravity events", read_only=True),
        RosParam("control_period", 0.001, "control period, s (unused by the law itself)",
                 1e-6, 10.0, read_only=True),
        RosParam("record_depth", TELEMETRY_DEPTH, "keep-last depth of the "
                 "/<joint>/controller_state writers: how many steps a passive reader may "
                 "fall behind without a loss", 1, MAX_RECORD_DEPTH, read_only=True),
    )


def joint_params(n: int) -> tuple[RosParam, ...]:
    """Per-joint arrays, sized by the joint count."""
    return (
        RosParam("natural_frequency", [30.0] * n, "error dynamics natural frequency per "
                 "joint, rad/s", read_only=True),
        RosParam("damping_ratio", [1.0] * n, "error dynamics damping ratio per joint",
                 read_only=True),
        RosParam("effort_limits", [0.0] * n, "effort clamp per joint, N m; 0 = none",
                 read_only=True),
    )


def _schedule(cfg: dict[str, Any], joint_names: tuple[str, ...]) -> DisturbanceSchedule:
    try:
        entries = yaml.safe_load(cfg["disturbances"]) or []
        events = tuple(disturbance_from_dict(entry) for entry in entries)
        return DisturbanceSchedule(joint_names, events, PlantConditions(
            cfg["payload_kg"], cfg["gravity_scale"]))
    except (yaml.YAMLError, TypeError, KeyError, AttributeError) as error:
        raise ValueError(f"disturbances: {error}") from error


class ComputedTorqueControllerNode(Node):
    """All joints' computed-torque controller; see the module docstring."""

    def __init__(self, node_name: str = "computed_torque_controller", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        cfg = declare(self, (model_param(),))
        cfg.update(declare(self, base_params(cfg["model"])))
        self.joint_names = tuple(cfg["joint_names"])
        n = len(self.joint_names)
        cfg.update(declare(self, joint_params(n)))
        self.controller = self._build_controller(cfg)
        self._horizons: dict[str, conversions.ReferenceHorizon] = {}
        self._last_stamp_ns: int | None = None
        self.diagnostics = NodeDiagnostics(self, BAD_KEYS, ("steps", "saturated",
                                                            "references", "joint_samples"))
        self._effort_pubs: dict[str, Any] = {}
        self._state_pubs = {j: self.create_publisher(
            JointState, f"/{j}/controller_state", telemetry_qos(cfg["record_depth"]))
            for j in self.joint_names}
        self.create_subscription(JointState, "/joint_states", self._on_states,
                                 control_input_qos())
        for joint in self.joint_names:
            self.create_subscription(JointState, f"/{joint}/joint_state",
                                     lambda _msg: self.diagnostics.count("joint_samples"),
                                     control_input_qos())
            self.create_subscription(JointTrajectory, f"/{joint}/reference",
                                     lambda msg, j=joint: self._on_reference(j, msg),
                                     reference_qos())
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.get_logger().info(
            f"computed torque ({cfg['model_knowledge']} model) for joints "
            f"{list(self.joint_names)}")

    def _build_controller(self, cfg: dict[str, Any]) -> ComputedTorqueController:
        n = len(self.joint_names)
        for name in ("natural_frequency", "damping_ratio", "effort_limits"):
            if len(cfg[name]) != n:
                raise ValueError(f"{name} needs {n} values (one per joint), got "
                                 f"{len(cfg[name])}")
        gains = [JointGains(float(w), float(z), float(limit)) for w, z, limit in zip(
            cfg["natural_frequency"], cfg["damping_ratio"], cfg["effort_limits"])]
        defaults = Puma560Params()
        changed = {k.split(".", 1)[1]: v for k, v in cfg.items()
                   if k.startswith("model_params.")
                   and v != getattr(defaults, k.split(".", 1)[1])}
        model = build_arm_model(cfg["model"], self.joint_names, changed,
                                cfg["payload_offset"], cfg["friction"])
        if cfg["model_knowledge"] == "exact":
            conditions_at = _schedule(cfg, self.joint_names).conditions_at
        else:
            nominal = PlantConditions(payload_kg=0.0, gravity_scale=1.0)

            def conditions_at(_t: float) -> PlantConditions:
                return nominal
        return ComputedTorqueController(model, gains, conditions_at)

    def _on_reference(self, joint: str, msg: JointTrajectory) -> None:
        try:
            horizon = conversions.parse_reference(msg, joint)
        except BadInput as error:
            self.diagnostics.bad_input(error.kind, f"/{joint}/reference rejected: {error}")
            return
        self._horizons[joint] = horizon
        self.diagnostics.count("references")
        if not self._effort_pubs and len(self._horizons) == len(self.joint_names):
            # Offered only once every reference is held: a plant that waits for these
            # publishers knows the controller can answer.
            self._effort_pubs = {j: self.create_publisher(JointState, f"/{j}/effort",
                                                          control_loop_qos())
                                 for j in self.joint_names}

    def _on_states(self, msg: JointState) -> None:
        try:
            state = conversions.parse_joint_states(msg, self.joint_names)
        except BadInput as error:
            self.diagnostics.bad_input(error.kind, f"/joint_states rejected: {error}")
            return
        if self._last_stamp_ns is not None and state.stamp_ns <= self._last_stamp_ns:
            self.diagnostics.bad_input(conversions.STALE_STAMP, f"joint_states stamp "
                                       f"{state.stamp_ns} ns is not after the last answered "
                                       f"{self._last_stamp_ns} ns; ignored")
            return
        refs = [self._horizons[j].lookup(state.stamp_ns) if j in self._horizons else None
                for j in self.joint_names]
        if not self._effort_pubs or any(ref is None for ref in refs):
            self.diagnostics.bad_input(MISSING_REFERENCE, f"no reference for every joint "
                                       f"at {state.stamp_ns} ns; no effort sent")
            return
        t_s = state.stamp_ns / conversions.NS_PER_S
        outputs = self.controller.compute(t_s, state.positions, state.velocities, refs, 0.0)
        self._last_stamp_ns = state.stamp_ns
        for j, joint in enumerate(self.joint_names):
            out = outputs[j]
            self._effort_pubs[joint].publish(
                conversions.effort_msg(state.stamp_ns, joint, out.effort))
            self._state_pubs[joint].publish(conversions.controller_state_msg(
                state.stamp_ns, refs[j].position - state.positions[j],
                refs[j].velocity - state.velocities[j], out))
            if out.saturated:
                self.diagnostics.count("saturated")
        self.diagnostics.count("steps")

    def _on_reset(self, _request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        self.controller.reset()
        self._last_stamp_ns = None
        response.success = True
        response.message = "computed torque: stamps accepted from 0"
        return response


def main(args: list[str] | None = None) -> None:
    sys.exit(spin_node(ComputedTorqueControllerNode, args))


if __name__ == "__main__":
    main()
