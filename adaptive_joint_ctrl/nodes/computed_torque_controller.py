"""``computed_torque_controller``: centralized computed torque for every joint, one managed
(lifecycle) node.

Computed torque needs the whole arm's state, so unlike ``joint_controller`` one node
serves all joints. Per sample on ``joint_states`` it looks every joint's reference up by
the sample's stamp in the reference generator's streams on ``<joint>/reference``
(``runtime/reference_input.py``), runs one step of ``ComputedTorqueController``
(core/computed_torque.py) and publishes each ``<joint>/effort`` and
``~/<joint>/controller_state`` stamped with the sample's stamp, as ``joint_controller``
does for its joint. The ``LawOutput`` slots in the controller state are those documented in
``ComputedTorqueController``.

``model_knowledge`` chooses what the controller is told: ``exact`` uses the payload and
gravity schedule given by ``payload_kg``, ``gravity_scale`` and ``disturbances`` (the
plant's own parameters, so pass the same params file section values); ``nominal`` uses
the model without payload at nominal gravity.

The plant starts stepping only once every ``<joint>/joint_state`` has a reader, so this
node also subscribes to those; it computes from ``joint_states`` alone and uses the
per-joint samples only to count them. Lifecycle and ``autostart`` as ``joint_controller``,
and so are the refusals: states and references beyond ``bounds.*``, efforts that would be
non-finite or beyond them (``refused_steps``, ERROR, nothing published), states stamped
ahead of the plant's clock (``future_stamp``), no state for ``state_timeout`` (WARN).
"""

from __future__ import annotations

import sys
from typing import Any

import yaml
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from std_srvs.srv import Trigger

from adaptive_joint_ctrl.core.computed_torque import ComputedTorqueController, JointGains
from adaptive_joint_ctrl.core.guard import arm_refusal, bounds_from_params, reference_refusal
from adaptive_joint_ctrl.interface import conversions, topics
from adaptive_joint_ctrl.interface.conversions import BadInput, JointState
from adaptive_joint_ctrl.interface.parameters import (
    computed_torque_joint_params,
    computed_torque_params,
    model_param,
)
from adaptive_joint_ctrl.runtime import reference_input
from adaptive_joint_ctrl.runtime.diagnostics import NodeDiagnostics
from adaptive_joint_ctrl.runtime.endpoints import publisher, subscription
from adaptive_joint_ctrl.runtime.lifecycle import autostart
from adaptive_joint_ctrl.runtime.node_process import spin_node
from adaptive_joint_ctrl.runtime.params import declare
from adaptive_joint_ctrl.runtime.plant_watch import PlantClock, StateWatch
from adaptive_joint_ctrl.runtime.reference_input import MISSING_REFERENCE, ReferenceInput
from plant_sim.disturbances import DisturbanceSchedule, disturbance_from_dict
from plant_sim.model import PlantConditions, Puma560Params
from plant_sim.models import build_arm_model

PERIOD_MISMATCH = "period_mismatch"
REFUSED_STEPS = "refused_steps"
BAD_KEYS = (conversions.NON_FINITE, conversions.WRONG_JOINT, conversions.BAD_ARRAYS,
            conversions.STALE_STAMP, MISSING_REFERENCE, PERIOD_MISMATCH,
            conversions.FUTURE_STAMP)
ERROR_KEYS = (conversions.IMPLAUSIBLE, REFUSED_STEPS)
OTHER_KEYS = ("steps", "saturated", "references", "joint_samples", "reference_waits",
              "stamp_gaps", "resets", "state_timeouts")
WAIT_CHECK_S = 0.02
SUCCESS = TransitionCallbackReturn.SUCCESS


def _schedule(cfg: dict[str, Any], joint_names: tuple[str, ...]) -> DisturbanceSchedule:
    try:
        entries = yaml.safe_load(cfg["disturbances"]) or []
        events = tuple(disturbance_from_dict(entry) for entry in entries)
        return DisturbanceSchedule(joint_names, events, PlantConditions(
            cfg["payload_kg"], cfg["gravity_scale"]))
    except (yaml.YAMLError, TypeError, KeyError, AttributeError) as error:
        raise ValueError(f"disturbances: {error}") from error


class ComputedTorqueControllerNode(LifecycleNode):
    """All joints' computed-torque controller; see the module docstring."""

    def __init__(self, node_name: str = topics.COMPUTED_TORQUE_NODE, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        cfg = declare(self, (model_param(),))
        cfg.update(declare(self, computed_torque_params(cfg["model"])))
        self.joint_names = tuple(cfg["joint_names"])
        n = len(self.joint_names)
        cfg.update(declare(self, computed_torque_joint_params(n)))
        self._cfg = cfg
        self._period_ns = int(round(cfg["control_period"] * 1e9))
        self._bounds = bounds_from_params(cfg)
        self.controller = self._build_controller(cfg)
        self.diagnostics = NodeDiagnostics(self, BAD_KEYS, OTHER_KEYS, error_keys=ERROR_KEYS)
        self.diagnostics.set_value("lifecycle", "unconfigured")
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._active = False
        self._inputs: dict[str, ReferenceInput] = {}
        self._effort_pubs: dict[str, Any] = {}
        self._state_pubs: dict[str, Any] = {}
        self._input_subs: list[Any] = []
        self._wait_timer = None
        self._watch: StateWatch | None = None
        self._now_ns = 0
        self._last_stamp_ns: int | None = None
        self._pending: conversions.JointSampleMsg | None = None
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.get_logger().info(
            f"computed torque ({cfg['model_knowledge']} model) for joints "
            f"{list(self.joint_names)}")
        if cfg["autostart"]:
            autostart(self)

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

    # --- lifecycle -------------------------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        depth = self._cfg["record_depth"]
        self._state_pubs = {j: publisher(self, topics.computed_torque_state(j), depth)
                            for j in self.joint_names}
        self._effort_buffers = {j: conversions.EffortBuffer(j) for j in self.joint_names}
        self._state_buffers = {j: conversions.ControllerStateBuffer() for j in self.joint_names}
        states = subscription(self, topics.JOINT_STATES, self._on_states, topics.CONTROL_INPUT)
        lead_ns = int(round(self._cfg["max_stamp_lead"] * 1e9)) + self._period_ns
        self._plant_clock = PlantClock(self, lead_ns)
        self._input_subs = [states, self._plant_clock.subscription]
        self._watch = StateWatch(self, self.diagnostics, states, self._cfg["state_timeout"],
                                 lambda: self._active)
        for joint in self.joint_names:
            self._input_subs.append(subscription(
                self, topics.joint_state(joint),
                lambda _msg: self.diagnostics.count("joint_samples"), topics.CONTROL_INPUT))
            self._inputs[joint] = ReferenceInput(
                self, joint, self.diagnostics, lambda: self._now_ns, self._on_reference,
                command_topic=None, check=lambda ref: reference_refusal(ref, self._bounds))
        self.diagnostics.set_value("lifecycle", "inactive")
        return SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = True
        self._offer_efforts()
        self.diagnostics.set_value("lifecycle", "active")
        return SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = False
        self._pending = None
        self.diagnostics.set_value("lifecycle", "inactive")
        return SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._destroy_interfaces()
        self.diagnostics.set_value("lifecycle", "unconfigured")
        return SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._destroy_interfaces()
        return SUCCESS

    def _destroy_interfaces(self) -> None:
        subs = [*self._input_subs,
                *(s for i in self._inputs.values() for s in i.subscriptions)]
        for sub in subs:
            self.destroy_subscription(sub)
        for pub in (*self._state_pubs.values(), *self._effort_pubs.values()):
            self.destroy_publisher(pub)
        if self._wait_timer is not None:
            self.destroy_timer(self._wait_timer)
        if self._watch is not None:
            self._watch.stop()
        self._wait_timer = self._watch = None
        self._active = False
        self._inputs, self._effort_pubs, self._state_pubs, self._input_subs = {}, {}, {}, []

    def _offer_efforts(self) -> None:
        # Offered only once active with every reference: a plant that waits for these
        # publishers knows the controller can answer.
        held = self._inputs and all(i.trajectory for i in self._inputs.values())
        if self._active and held and not self._effort_pubs:
            self._effort_pubs = {j: publisher(self, topics.effort(j)) for j in self.joint_names}

    # --- inputs and the step ---------------------------------------------------------

    def _on_reference(self) -> None:
        self._offer_efforts()
        if self._pending is not None:
            pending, self._pending = self._pending, None
            self._step(pending)

    def _on_states(self, msg: JointState) -> None:
        try:
            state = conversions.parse_joint_states(msg, self.joint_names)
        except BadInput as error:
            self.diagnostics.bad_input(error.kind, f"joint_states rejected: {error}")
            return
        if state.stamp_ns > self._now_ns:
            ahead = self._plant_clock.too_far_ahead(state.stamp_ns)
            if ahead:
                self.diagnostics.bad_input(conversions.FUTURE_STAMP, f"joint_states {ahead}")
                return
            self._now_ns = state.stamp_ns
        self._watch.seen()
        if not self._active:
            return
        if self._last_stamp_ns is not None and state.stamp_ns <= self._last_stamp_ns:
            self.diagnostics.bad_input(conversions.STALE_STAMP, f"joint_states stamp "
                                       f"{state.stamp_ns} ns is not after the last answered "
                                       f"{self._last_stamp_ns} ns; ignored")
            return
        self._step(state)

    def _step(self, state: conversions.ArmStateMsg) -> None:
        refs = []
        for j, joint in enumerate(self.joint_names):
            ref = self._inputs[joint].lookup(state.stamp_ns, state.positions[j],
                                             state.velocities[j])
            if ref is reference_input.WAIT:
                self._wait(state)
                return
            refs.append(ref)
        if not self._effort_pubs or any(ref is reference_input.MISSING for ref in refs):
            self.diagnostics.bad_input(MISSING_REFERENCE, f"no reference for every joint "
                                       f"at {state.stamp_ns} ns; no effort sent")
            return
        refusal = arm_refusal(state.positions, state.velocities, refs, None, self._bounds,
                              self.joint_names)
        t_s = state.stamp_ns / conversions.NS_PER_S
        if refusal is None:
            outputs = self.controller.compute(t_s, state.positions, state.velocities, refs,
                                              0.0)
            refusal = arm_refusal(state.positions, state.velocities, refs, outputs,
                                  self._bounds, self.joint_names)
        if refusal is not None:
            self.diagnostics.fault(REFUSED_STEPS, (
                f"joint_states at {t_s:.6f} s refused: {refusal.reason}; no effort sent"))
            self.diagnostics.count(refusal.kind)
            return
        self._check_period(state.stamp_ns)
        self._last_stamp_ns = state.stamp_ns
        for j, joint in enumerate(self.joint_names):
            out = outputs[j]
            self._effort_pubs[joint].publish(
                self._effort_buffers[joint].effort(state.stamp_ns, out.effort))
            self._state_pubs[joint].publish(self._state_buffers[joint].state(
                state.stamp_ns, refs[j].position - state.positions[j],
                refs[j].velocity - state.velocities[j], out))
            if out.saturated:
                self.diagnostics.count("saturated")
        self.diagnostics.count("steps")

    def _check_period(self, stamp_ns: int) -> None:
        if self._last_stamp_ns is None:
            return
        delta = stamp_ns - self._last_stamp_ns
        if delta == self._period_ns:
            return
        if delta % self._period_ns:
            self.diagnostics.bad_input(PERIOD_MISMATCH, (
                f"joint_states at {stamp_ns} ns is {delta} ns after the last answered, not a "
                f"multiple of control_period ({self._period_ns} ns)"))
        else:
            self.diagnostics.count("stamp_gaps")
            self.diagnostics.warn_limited("gap", (
                f"{delta // self._period_ns - 1} steps missing before {stamp_ns} ns"))

    def _wait(self, state: conversions.ArmStateMsg) -> None:
        if self._pending is not state:
            self.diagnostics.count("reference_waits")
            self.diagnostics.warn_limited("reference_wait", (
                f"joint_states at {state.stamp_ns} ns is past a reference stream's last "
                "point: waiting for its next chunk"))
        self._pending = state
        if self._wait_timer is None:
            self._wait_timer = self.create_timer(WAIT_CHECK_S, self._check_wait,
                                                 clock=self._steady)

    def _check_wait(self) -> None:
        streams = all(i.stream_alive() for i in self._inputs.values())
        if self._pending is None or not streams:
            self.destroy_timer(self._wait_timer)
            self._wait_timer = None
            self._on_reference()

    def _on_reset(self, _request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        self.controller.reset()
        self._last_stamp_ns = None
        self._now_ns = 0
        self._pending = None
        self.diagnostics.counters.reset(keep=("resets",))
        self.diagnostics.count("resets")
        response.success = True
        response.message = "computed torque: statistics restarted, stamps accepted from 0"
        return response


def main(args: list[str] | None = None) -> None:
    sys.exit(spin_node(ComputedTorqueControllerNode, args))


if __name__ == "__main__":
    main()
