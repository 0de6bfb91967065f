"""``plant_sim``: the arm (the thesis's two-link PUMA 560, or the six-joint one) as a ROS 2
node.

It owns sim time. Each step it publishes the state at ``t_k = k * control_period``
(integer ns) on ``clock``, ``joint_states`` and ``<joint>/joint_state``, collects one
``<joint>/effort`` per joint answering that stamp, and advances one period with
``PlantStepper`` (limits, disturbances, RK4), then publishes what it applied on
``applied_effort`` and ``disturbance`` (stamped ``t_k``). All names are relative: in a
namespace the arm's clock is ``<ns>/clock`` (interface/topics.py). Being the source of
sim time, it refuses ``use_sim_time``.

When it advances is the timing mode's: ``lockstep`` (``plant_sim.lockstep_loop``) as soon
as every joint has answered, ``realtime`` (``plant_sim.realtime_loop``) on a steady
wall-clock timer. ``~/reset`` is the arm's (``plant_sim.arm_reset``).

``miss_rate``, ``miss_seed`` and ``miss_burst`` inject seeded deadline misses
(``plant_sim.misses``): at a step drawn late the plant applies the previous period's
torque, whatever effort arrived; in realtime they are counted apart (``injected_misses``).
See docs/ros_interface.md.
"""

from __future__ import annotations

import sys
import time
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from std_srvs.srv import Trigger

from adaptive_joint_ctrl.core.sensors import JointSensors, SensorConfig
from adaptive_joint_ctrl.interface import cdr, conversions, topics
from adaptive_joint_ctrl.interface.conversions import BadInput, JointState
from adaptive_joint_ctrl.interface.parameters import (
    plant_arm_params,
    plant_joint_params,
    plant_node_params,
    refusal,
    specs_by_name,
)
from adaptive_joint_ctrl.output.exit_status import ExitStatus
from adaptive_joint_ctrl.runtime.description import publish_robot_description
from adaptive_joint_ctrl.runtime.diagnostics import NodeDiagnostics
from adaptive_joint_ctrl.runtime.endpoints import (
    publisher,
    subscription,
)
from adaptive_joint_ctrl.runtime.lease_watch import presence_publisher
from adaptive_joint_ctrl.runtime.node_process import TEAR_DOWN_LIMIT_S, spin_node
from adaptive_joint_ctrl.runtime.params import declare
from plant_sim.arm_reset import ArmReset
from plant_sim.lockstep_loop import DUPLICATE_EFFORT, LockstepLoop
from plant_sim.loop_endpoints import loop_endpoints, missing_endpoints, on_ros2_control
from plant_sim.lost_controllers import REFERENCES_LOST, LostControllers
from plant_sim.models import has_compiled_step
from plant_sim.plant_config import build_stepper, check_arrays, limits_from_param
from plant_sim.realtime_loop import RealtimeLoop
from plant_sim.run_figures import RunFigures
from plant_sim.stepper import DIVERGENCE_SPEED_RAD_S

PUBLISHER_CONFLICT = "effort_publisher_conflict"
BAD_KEYS = (conversions.NON_FINITE, conversions.WRONG_JOINT, conversions.BAD_ARRAYS,
            conversions.STALE_STAMP, DUPLICATE_EFFORT, PUBLISHER_CONFLICT,
            conversions.MALFORMED)
# A controller missing past effort_timeout, and a joint-step without its controller's
# effort: faults, the status turns ERROR.
ERROR_KEYS = ("effort_timeouts", "safe_actions", REFERENCES_LOST)
OTHER_KEYS = ("steps", "deadline_misses", "late_efforts", "saturated", "resets",
              "external_torques", "state_resends", "repeated_efforts", "injected_misses",
              "deadline_miss_runs")
SIM_TIME_REFUSAL = ("use_sim_time must be false: plant_sim is the source of sim time (it "
                    "publishes the clock) and cannot run on it")


class PlantSimNode(Node):
    """The plant simulator; see the module docstring and docs/ros_interface.md."""

    def __init__(self, node_name: str = "plant_sim", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        cfg = declare(self, plant_arm_params())
        if self.get_parameter("use_sim_time").value:
            raise ValueError(SIM_TIME_REFUSAL)
        base = plant_node_params(cfg)
        self._params = specs_by_name(base)
        cfg.update(declare(self, [spec for spec in base if spec.name not in cfg]))
        self.joint_names = tuple(cfg["joint_names"])
        n = len(self.joint_names)
        self._params.update(specs_by_name(plant_joint_params(n)))
        cfg.update(declare(self, plant_joint_params(n)))
        self._cfg = cfg
        check_arrays(cfg, n)
        self.period_ns = int(round(cfg["control_period"] * 1e9))
        self.n_steps = int(round(cfg["duration"] / cfg["control_period"]))
        self.stepper = build_stepper(cfg, self.joint_names)
        # What the controllers measure (core.sensors); joint_states keeps the true state.
        self.sensors = JointSensors(SensorConfig(
            cfg["position_resolution"], cfg["velocity_sensor"], cfg["position_noise_std"],
            cfg["sensor_seed"]), len(self.joint_names), cfg["control_period"])
        self.realtime = cfg["timing_mode"] == "realtime"
        self.diagnostics = NodeDiagnostics(self, BAD_KEYS, OTHER_KEYS,
                                           refresh=self._report_latency,
                                           error_keys=ERROR_KEYS)
        self.diagnostics.set_value("plant_step", self.plant_step)
        self.steady_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self.figures = RunFigures()
        # The efforts' latency, added to on the hot path: held here.
        self._latency_ns = self.figures.latency_ns
        self._external_runtime = [0.0] * n
        self._create_interfaces()
        self.lost_controllers = LostControllers(self, self.joint_names, self._effort_subs,
                                                self.diagnostics, lambda: self.stepper.time_s)
        self._reset_step()
        self.started = False
        self.finished = False
        self.end_message = ""  # what finish said, for a loss seen after the end
        # (exit status, why) of the last run that did not complete as its scenario says:
        # the process exits with it (runtime.node_process.run_status).
        self.run_failure: tuple[ExitStatus, str] | None = None
        self._start_requested = cfg["autostart"]
        self._ready_timer = self.create_timer(0.01, self._check_ready,
                                              clock=self.steady_clock)
        self.loop = RealtimeLoop(self) if self.realtime else LockstepLoop(self)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self.get_logger().info(
            f"{cfg['timing_mode']} {cfg['engine']} plant, joints {list(self.joint_names)}, period "
            f"{cfg['control_period']} s, {self.n_steps or 'unbounded'} steps, "
            f"{self.plant_step} RK4; waiting for "
            f"controllers" + ("" if cfg["autostart"] else " and ~/start"))

    # --- set-up --------------------------------------------------------------------

    @property
    def plant_step(self) -> str:
        """The RK4 implementation in use: ``compiled`` or ``python``."""
        wanted = self.stepper.implementation
        compiled = has_compiled_step(self._cfg["model"])
        return "compiled" if wanted != "python" and compiled else "python"

    def _create_interfaces(self) -> None:
        # The clock too keeps record_depth: a recorder records it like the record topics.
        depth = self._cfg["record_depth"]
        self._clock_pub = publisher(self, topics.CLOCK, depth)
        # A controller tells a killed plant from a paused one by its lease.
        self._presence_pub = presence_publisher(self, topics.PLANT_PRESENCE)
        self._states_pub = publisher(self, topics.JOINT_STATES, depth)
        self._description_pub = publish_robot_description(self, self.stepper.model)
        self.ros2_control = on_ros2_control(self._cfg["interface"])
        self._joint_pubs, self._effort_subs = loop_endpoints(self, self._on_serialized_effort)
        self._applied_pub = publisher(self, topics.APPLIED_EFFORT, depth)
        self._disturbance_pub = publisher(self, topics.DISTURBANCE, depth)
        self.joint_index = {j: i for i, j in enumerate(self.joint_names)}
        self._effort_readers = {j: cdr.JointSampleReader(j, ("effort",)) for j in self.joint_names}
        self._joint_buffers = [cdr.JointStateBuffer((j,)) for j in self.joint_names
                               if not self.ros2_control]
        self._states_buffer = cdr.JointStateBuffer(self.joint_names)
        self._applied_buffer = cdr.JointStateBuffer(self.joint_names, ("effort",))
        self._disturbance_buffer = cdr.JointStateBuffer(self.joint_names, ("effort",))
        self._clock_buffer = cdr.ClockBuffer()
        subscription(self, topics.EXTERNAL_TORQUE, self._on_external)
        self.arm_reset = ArmReset(self)
        self.create_service(Trigger, "~/start", self._on_start)

    def _reset_step(self) -> None:
        """The step's state both timing modes share: awaited stamp, efforts, conflicts."""
        self.efforts: dict[str, float] = {}
        self.conflicted: set[str] = set()
        self.awaiting_ns: int | None = None
        self.published_at = 0.0
        self._last_applied = [0.0] * len(self.joint_names)

    # --- start and readiness ---------------------------------------------------------

    def graph_missing(self) -> list[str]:
        """What the first step still waits for: every joint's controller offers an effort
        and reads its state, and the run's record topics (``/joint_states``,
        ``/applied_effort``, ``/disturbance``) have ``extra_subscribers`` readers (a
        recorder, the bring-up's collector)."""
        return missing_endpoints(self, self.get_parameter("extra_subscribers").value,
                                 self._effort_subs, self._joint_pubs, (
                                     self._states_pub, self._applied_pub,
                                     self._disturbance_pub))

    @property
    def resetting(self) -> bool:
        """Whether the arm's reset is under way: the plant does not step meanwhile."""
        return self.arm_reset.under_way

    def _check_ready(self) -> None:
        if self.started or not self._start_requested or self.resetting:
            return
        missing = self.graph_missing()
        if missing:
            self.diagnostics.warn_limited("waiting", f"waiting for {missing}")
            return
        self.started = True
        self.lost_controllers.note_sources()
        self.figures.restart()
        self.destroy_timer(self._ready_timer)
        self.get_logger().info("graph ready: stepping")
        self._publish_state()
        self.loop.start()

    def _on_start(self, _request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        if self.finished:
            response.success = False
            response.message = (f"finished at step {self.stepper.step_index} "
                                f"(t = {self.stepper.time_s} s); ~/reset runs it again")
            return response
        self._start_requested = True
        response.success = True
        response.message = "running" if self.started else "starting once the graph is ready"
        return response

    # --- inputs ----------------------------------------------------------------------

    def _on_serialized_effort(self, joint: str, data: bytes) -> None:
        try:
            stamp_ns, effort = self._effort_readers[joint].effort(data)
        except BadInput as error:
            self.diagnostics.bad_input(error.kind, f"{joint}/effort rejected: {error}")
            return
        self.take_effort(joint, stamp_ns, effort)

    def _on_effort(self, joint: str, msg: JointState) -> None:
        try:
            stamp_ns, effort = conversions.parse_effort(msg, joint)
        except BadInput as error:
            self.diagnostics.bad_input(error.kind, f"{joint}/effort rejected: {error}")
            return
        self.take_effort(joint, stamp_ns, effort)

    def take_effort(self, joint: str, stamp_ns: int, effort: float) -> None:
        """``joint``'s effort (N m) answering the state stamped ``stamp_ns``."""
        j = self.joint_index[joint]
        if self._effort_subs[j].get_publisher_count() > 1:
            self.conflicted.add(joint)
            self.diagnostics.bad_input(PUBLISHER_CONFLICT, f"{joint}/effort has "
                                       f"{self._effort_subs[j].get_publisher_count()} "
                                       f"publishers: {joint} gets the safe action")
            self.loop.conflict()
            return
        if stamp_ns != self.awaiting_ns:
            self.loop.wrong_stamp(joint, stamp_ns, effort)
            return
        if joint in self.efforts:
            if self.loop.is_repeat(joint, stamp_ns, effort):
                self.diagnostics.count("repeated_efforts")
                return
            self.conflicted.add(joint)
            self.diagnostics.bad_input(DUPLICATE_EFFORT, f"two efforts for {joint} at "
                                       f"{stamp_ns} ns: {joint} gets the safe action")
            return
        self.efforts[joint] = effort
        self._latency_ns.add(1e9 * (time.monotonic() - self.published_at))
        self.loop.took_effort(j, stamp_ns, effort)

    def stale_effort(self, joint: str, stamp_ns: int) -> None:
        """Refuse an effort for ``joint`` stamped for no step the plant can take."""
        self.diagnostics.bad_input(conversions.STALE_STAMP, f"effort for {joint} stamped "
                                   f"{stamp_ns} ns while at {self.awaiting_ns} ns; ignored")

    def _on_external(self, msg: JointState) -> None:
        try:
            _, torques = conversions.parse_joint_efforts(msg, self.joint_names)
        except BadInput as error:
            self.diagnostics.bad_input(error.kind, f"external_torque rejected: {error}")
            return
        for name, value in torques.items():
            self._external_runtime[self.joint_index[name]] = value
        self.diagnostics.count("external_torques")
        self.get_logger().info(f"external torque now {self._external_runtime} N m")

    def _on_set_parameters(self, params: list) -> SetParametersResult:
        for param in params:
            if param.name == "use_sim_time" and param.value:
                return SetParametersResult(successful=False, reason=SIM_TIME_REFUSAL)
            spec = self._params.get(param.name)
            if spec is None:
                continue
            reason = refusal(spec, param.value)
            if not reason and param.name == "effort_limits":
                values = list(param.value)
                if len(values) != len(self.joint_names) or min(values) < 0.0:
                    reason = f"needs {len(self.joint_names)} values >= 0"
                else:
                    self.stepper.effort_limits = limits_from_param(values)
            if reason:
                return SetParametersResult(successful=False, reason=f"{param.name}: {reason}")
        return SetParametersResult(successful=True)

    def _on_parameters_set(self, params: list) -> None:
        for param in params:
            if param.name == "ack_every_steps" and not self.realtime:
                # Read on every step: kept by the loop, not looked up per step.
                self.loop.ack_every_steps = param.value

    # --- the step --------------------------------------------------------------------

    def safe_torque(self, j: int) -> float:
        """Joint ``j``'s ``safe_action`` torque, N m."""
        action = self.get_parameter("safe_action").value
        if action == "zero":
            return 0.0
        if action == "damping":
            return -self.get_parameter("damping_gain").value * self.stepper.velocities()[j]
        return self._last_applied[j]

    def advance(self, efforts: list[float]) -> None:
        """Take the awaited step with ``efforts`` (N m, one per joint), publish what it
        applied, then the next state or the run's end."""
        stamp_ns = self.stepper.step_index * self.period_ns
        loop = self.loop
        loop.advancing(stamp_ns)
        # The run-time torque goes in after the actuator's limit, like the schedule's.
        extra = self._external_runtime if any(self._external_runtime) else ()
        applied, external, saturated = self.stepper.advance(efforts, extra)
        if self.stepper.last_step_late:
            self.diagnostics.count("injected_misses")
        self._last_applied = list(applied)
        self.efforts = {}
        self.conflicted = set()
        diverged = self._diverged()
        finished = diverged or (self.n_steps and self.stepper.step_index >= self.n_steps)
        if not finished:
            self._publish_state()  # first: it is the loop's critical path
        self.diagnostics.count("steps")
        if saturated:
            self.diagnostics.count("saturated", saturated)
        total_external = tuple(e + x for e, x in zip(external, self._external_runtime))
        loop.record(self._applied_pub, self._applied_buffer, stamp_ns, efforts=applied)
        loop.record(self._disturbance_pub, self._disturbance_buffer, stamp_ns,
                    efforts=total_external)
        if finished:
            loop.flush_records()
        if diverged:
            self.finish(f"diverged at {self.stepper.time_s} s", topics.PLANT_DIVERGED)
        elif finished:
            self.finish(f"finished {self.n_steps} steps", topics.PLANT_FINISHED)

    def _diverged(self) -> bool:
        for velocity in self.stepper.velocities():
            if not -DIVERGENCE_SPEED_RAD_S < velocity < DIVERGENCE_SPEED_RAD_S:  # NaN too
                return True
        return False

    def _publish_state(self) -> None:
        k = self.stepper.step_index
        stamp_ns = k * self.period_ns
        self.loop.before_publish(k)
        q, qd = self.stepper.positions(), self.stepper.velocities()
        q_seen, qd_seen = self.sensors.measure(q, qd)
        self.awaiting_ns = stamp_ns
        self.published_at = time.monotonic()
        # The controllers' inputs first: they are the loop's critical path.
        for j, (buffer, pub) in enumerate(zip(self._joint_buffers, self._joint_pubs)):
            pub.publish(buffer.fill(stamp_ns, (q_seen[j],), (qd_seen[j],),
                                    (self._last_applied[j],)))
        if self.ros2_control:  # as a broadcaster: what the sensors measured, at once
            self._states_pub.publish(self._states_buffer.fill(stamp_ns, q_seen, qd_seen,
                                                              self._last_applied))
        self._clock_pub.publish(self._clock_buffer.clock(stamp_ns))
        self.loop.flush_records()  # the previous step's (realtime), after the loop's inputs
        if not self.ros2_control:
            # advance replaces _last_applied with a new list each step: held as it is.
            self.loop.record(self._states_pub, self._states_buffer, stamp_ns, q, qd,
                             self._last_applied)

    def republish_state(self) -> None:
        """The awaited step's joint states again, all joints (a coupled controller also
        needs the other joints' samples), and its clock (best effort): a reference
        generator that has not had it yet streams nothing past its horizon, and a paused
        plant publishes no other."""
        for buffer, pub in zip(self._joint_buffers, self._joint_pubs):
            pub.publish(buffer.message)
        if self.ros2_control:
            self._states_pub.publish(self._states_buffer.message)
        self._clock_pub.publish(self._clock_buffer.clock(self.awaiting_ns))

    def finish(self, message: str, state: str) -> None:
        """End the run in ``state`` (``topics.PLANT_END_STATES``), said in /diagnostics:
        ERROR unless every step had its controllers' efforts."""
        self.finished = True
        self.end_message = message
        self.awaiting_ns = None
        safe = self.diagnostics.counters["safe_actions"]
        if state == topics.PLANT_FINISHED and safe:
            state = topics.PLANT_FINISHED_WITH_SAFE_ACTIONS
            message += f" with {safe} safe actions"
        references = self.diagnostics.counters[REFERENCES_LOST]
        if references:
            gone = self.lost_controllers.gone_references()
            message += f"; {gone or 'the reference generator was gone for a while'}"
        good = state == topics.PLANT_FINISHED and not references
        if not good:
            self.diagnostics.set_error(message)
        # The process's exit status (README, "Exit statuses"): a run that lost a
        # controller failed; a divergence is the scenario's to judge.
        if state == topics.PLANT_CONTROLLER_LOST or references or self.diagnostics.counters[
                "effort_timeouts"]:
            self.run_failure = (ExitStatus.NODE_FAILED, f"the run ended: {message}")
        # The run's figures end at its last step, not after the wait for the readers.
        steps = self.stepper.step_index
        wall, cpu_us = self.figures.elapsed(steps)
        figures = self.figures.end_values(steps)
        # Readers (a recorder) hold every sample before the end is announced.
        self._states_pub.wait_for_all_acked(
            Duration(seconds=self.get_parameter("ack_timeout").value))
        self.diagnostics.set_values({"state": state, "final_step": steps,
                                     "paused_s": f"{self.loop.paused_s:.3f}", **figures})
        self.diagnostics.publish()  # refreshes the latency figures first
        timing = ""
        if self.stepper.misses is not None:
            timing = f"; injected misses {self.stepper.late_steps}"
        timing += self.loop.closing_figures()
        closing = (f"{message} ({steps / wall:.0f} steps per wall second; "
                   f"{cpu_us:.0f} us of process CPU per step){timing}")
        # Two calls: rclpy refuses one call site that logs at two severities.
        if good:
            self.get_logger().info(closing)
        else:
            self.get_logger().error(closing)

    def destroy_node(self) -> None:
        """Stopped before the end of its run (a signal to the process): its readers hold
        every record message before it goes, and the log says where it stopped."""
        if self.started and not self.finished:
            self.loop.flush_records()
            # Within the process's tear-down limit: a reader that never acknowledges
            # must not hold the plant past it.
            wait_s = min(self.get_parameter("ack_timeout").value, TEAR_DOWN_LIMIT_S / 2)
            self._states_pub.wait_for_all_acked(Duration(seconds=wait_s))
            self.get_logger().info(
                f"stopped at step {self.stepper.step_index} (t = {self.stepper.time_s:.3f} "
                f"s) before the end of the run: joint_states carried steps 0 to "
                f"{self.stepper.step_index}")
        super().destroy_node()

    def _report_latency(self) -> None:
        counters = self.diagnostics.counters
        self.diagnostics.set_values(self.figures.latency_values(counters["steps"],
                                                                counters["deadline_misses"]))

    def restart_run(self) -> list[str]:
        """The plant back to ``t = 0`` with fresh statistics, for ``~/reset``
        (``plant_sim.arm_reset``); returns the controllers to reset with it."""
        self.loop.flush_records()
        self.stepper.reset()
        self.sensors.reset()
        self._reset_step()
        self.loop.reset()
        self._external_runtime = [0.0] * len(self.joint_names)
        self.finished = False
        self.diagnostics.set_error("")
        # The statistics of the new run start now: counters, latency, steps per second.
        self.diagnostics.counters.reset(keep=("resets",))
        self.diagnostics.count("resets")
        self.figures.restart()
        controllers = sorted({name for names in self.lost_controllers.effort_publishers()
                              .values() for name in names})
        self.lost_controllers.clear()
        self.diagnostics.set_value("state", "resetting")
        return controllers

    def resume_after_reset(self, nodes: list[str], failed: list[str]) -> None:
        """The controllers ``nodes`` answered their ``~/reset`` (``failed``: those that
        did not): the new run starts, or ends at once without them."""
        self.figures.restart()
        if failed:
            self.finish(f"the arm's reset failed: {', '.join(failed)} not reset within "
                        f"controller_loss_timeout; the run ends at t = 0 (~/reset tries "
                        "again)", topics.PLANT_CONTROLLER_LOST)
            return
        self.diagnostics.set_value("state", "running" if self.started else "waiting")
        if nodes:
            self.get_logger().info(f"{nodes} reset with the plant")
        if self.started:
            self._publish_state()
            self.loop.start()


def help_parameters() -> dict[str, tuple]:
    """The plant's parameters for ``--help`` (the per-joint ones for the default joints)."""
    base = plant_node_params()
    joints = next(p.default for p in base if p.name == "joint_names")
    return {"plant_sim": (*base, *plant_joint_params(len(joints)))}


def main(args: list[str] | None = None) -> None:
    sys.exit(spin_node(PlantSimNode, args, help_parameters))


if __name__ == "__main__":
    main()
