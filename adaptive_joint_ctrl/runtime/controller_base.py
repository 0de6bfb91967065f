"""What every controller node shares: a managed (lifecycle) node that answers each state
of its plant with one effort per joint, stamped with the state's stamp.

As ros2_control's controllers: ``unconfigured`` (parameters declared) -> ``inactive``
(subscribed, no effort) -> ``active`` (answering); ``autostart`` configures and activates
it at start-up; a ``change_state`` request its state does not allow is answered
success=False (``runtime/lifecycle.py``). Its time is the stamps of its states: it holds
no clock of its own, so lockstep and realtime runs look the same to it.

Per state sample: the stamp is checked against the plant's clock (``runtime/plant_watch``:
a state leading it by more than one control period waits for the next clock, then is
refused), the state against the plausibility bounds (``core/guard.py``), then the answer
sequencer (``runtime/answer_sequencer.py``) says answer, repeat, resync, report a gap, or
refuse a stale stamp; a sample past its reference window waits for the next. The law's
step goes through the guard; only an answered step moves the law, the sequence, and the
reference's restart from the measured state. A refused sample changes none of them.

Subclasses give the joints, the state subscription, the references' points and the step
(``_compute``); see ``nodes/joint_controller.py`` and ``nodes/computed_torque_controller``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from std_srvs.srv import Trigger

from adaptive_joint_ctrl.core.guard import (
    Refusal,
    RejoinWindow,
    bounds_from_params,
    reference_refusal,
    state_refusal,
)
from adaptive_joint_ctrl.core.law import LawOutput
from adaptive_joint_ctrl.core.reference import ReferenceSample
from adaptive_joint_ctrl.interface import cdr, conversions, topics
from adaptive_joint_ctrl.interface.topics import Topic
from adaptive_joint_ctrl.runtime import answer_sequencer as seq
from adaptive_joint_ctrl.runtime import hardware_stamps, reference_input
from adaptive_joint_ctrl.runtime.answer_sequencer import AnswerSequencer
from adaptive_joint_ctrl.runtime.diagnostics import NodeDiagnostics, StepTimer
from adaptive_joint_ctrl.runtime.endpoints import publisher
from adaptive_joint_ctrl.runtime.lifecycle import autostart, guard_change_state
from adaptive_joint_ctrl.runtime.lost_states import LostStatesReport
from adaptive_joint_ctrl.runtime.plant_watch import STATE_PUBLISHERS, PlantClock, StateWatch
from adaptive_joint_ctrl.runtime.reference_input import (
    MISSING_REFERENCE,
    OVERSIZED,
    ReferenceInput,
)

PERIOD_MISMATCH = seq.MISMATCH
REFUSED_STEPS = "refused_steps"
BAD_KEYS = (conversions.NON_FINITE, conversions.WRONG_JOINT, conversions.BAD_ARRAYS,
            conversions.STALE_STAMP, MISSING_REFERENCE, PERIOD_MISMATCH,
            conversions.FUTURE_STAMP, conversions.MALFORMED, OVERSIZED)
# A sample the guard refused (its value, or its step's result, beyond the bounds).
ERROR_KEYS = (conversions.IMPLAUSIBLE, REFUSED_STEPS, STATE_PUBLISHERS)
OTHER_KEYS = ("steps", "saturated", "references", "resets", "repeated_answers",
              "reference_waits", "stamp_gaps", "states_lost", "resyncs", "state_timeouts",
              "refused_transitions", "resumes", "rate_bounded")
# While a state waits for the next window of the reference stream: how often to check
# that the stream still has a publisher (else it comes to rest from its last point), s.
WAIT_CHECK_S = 0.02
# After a pause (no answered state for more than RESUME_AFTER_S: a stall, a partition,
# a reactivation; or a first answer stamped later, or on joint_states one off the
# references' start), the references restart from the measured state and rejoin the
# trajectory RESUME_BLEND_S later, as JTC starts from the current state on activation,
# through a RejoinWindow (core/guard.py). Shorter gaps keep the reference as it is.
RESUME_AFTER_S = 0.05
RESUME_BLEND_S = 0.5
# How often the readers of the answers are checked before the first answer, s.
READERS_CHECK_S = 0.01
SUCCESS = TransitionCallbackReturn.SUCCESS


class ControllerNode(LifecycleNode):
    """The lifecycle, inputs, answers and diagnostics of a controller node.

    A subclass declares its parameters, then calls ``_setup`` with the shared ones
    (``control_period``, ``bounds.*``, ``state_timeout``, ``record_depth``, optionally
    ``extra_subscribers``) and ends its ``__init__`` with ``_start(autostart)``.
    """

    #: The private topic of trajectories sent by hand, or None.
    command_topic: str | None = topics.JOINT_TRAJECTORY.name
    #: Whether the states are a hardware ``joint_states`` (``runtime/hardware_stamps``).
    _hardware = False

    def _setup(self, values: dict[str, Any], joints: Sequence[str], keys: tuple[str, ...] = (),
               error_keys: tuple[str, ...] = (), reference_check: Any = None) -> None:
        self.joints = tuple(joints)
        self._dt = values["control_period"]
        self._period_ns = int(round(self._dt * 1e9))
        self._bounds = bounds_from_params(values)
        self._state_timeout_s = values["state_timeout"]
        self._record_depth = values["record_depth"]
        self._extra_subscribers = values.get("extra_subscribers", 0)
        self.sequencer = AnswerSequencer(self._period_ns)
        self.rejoin = RejoinWindow()
        self.adapting, self._restart_ns = True, 0  # no rejoin window: the law adapts
        self._reference_check = reference_check or (lambda r: reference_refusal(r, self._bounds))
        self.diagnostics = NodeDiagnostics(self, BAD_KEYS, OTHER_KEYS + keys,
                                           refresh=self._report_timing,
                                           error_keys=ERROR_KEYS + error_keys)
        self._lost_states = LostStatesReport(self.diagnostics)
        self.diagnostics.set_value("lifecycle", "unconfigured")
        self._step_timer = StepTimer()
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._clear_interfaces()
        self._clear_stamps()
        self.create_service(Trigger, "~/reset", self._on_reset)
        guard_change_state(self)

    def _start(self, start: bool) -> None:
        if start:
            autostart(self)
        else:
            self.get_logger().info("unconfigured: waiting for `ros2 lifecycle set` "
                                   "(or autostart:=true)")

    # --- what a subclass gives -------------------------------------------------------

    def _state_topic(self, joint: str) -> Topic:
        """The topic of ``joint``'s controller state."""
        raise NotImplementedError

    def _subscribe(self) -> tuple[Any, list[Any]]:
        """The state subscription and any other inputs' subscriptions."""
        raise NotImplementedError

    def _measured(self, sample: Any) -> tuple[Sequence[float], Sequence[float]]:
        """A sample's positions and velocities, one per joint (rad, rad/s)."""
        raise NotImplementedError

    def _compute(self, sample: Any, verdict: str, refs: Sequence[ReferenceSample]
                 ) -> Sequence[LawOutput] | Refusal | None:
        """The step's outputs, one per joint, a ``Refusal`` (nothing taken), or None when
        an input it needs has not come yet (the sample waits)."""
        raise NotImplementedError

    def _reset_law(self) -> str:
        """Zero the law's state; what the reset did, in one line."""
        raise NotImplementedError

    def _reference_check_of(self, joint: str) -> Any:
        """The check of ``joint``'s new reference points (``_setup``'s for every joint)."""
        return self._reference_check

    def _forget_inputs(self) -> None:
        """Drop what the inputs besides the state hold (a coupled joint's samples)."""

    def _state_inputs(self, others: list[Any]) -> list[Any]:
        """Of ``others``, the subscriptions to the plant's states besides the first."""
        return []

    # --- lifecycle -------------------------------------------------------------------

    @property
    def _active(self) -> bool:
        return self._is_active

    def _clear_interfaces(self) -> None:
        self._is_active = False
        self._inputs: dict[str, ReferenceInput] = {}
        self._effort_pubs: dict[str, Any] = {}
        self._state_pubs: dict[str, Any] = {}
        self._readers_timer = None
        self._wait_timer = None
        self._watch: StateWatch | None = None
        self._plant_clock: PlantClock | None = None
        self._input_subs: list[Any] = []

    def _clear_stamps(self) -> None:
        self._now_ns = 0
        self.sequencer.reset()
        self.rejoin.stop()
        self._sent = (0.0,) * len(self.joints)  # the last answer's efforts
        # A sample that came before every reader of the answers matched (they would lose
        # the answer), with its verdict.
        self._held: tuple[Any, str] | None = None
        # A state leading the plant's clock, held until the clock's next message.
        self._early: Any = None
        self._forget_inputs()

    @property
    def _last_stamp_ns(self) -> int | None:
        return self.sequencer.last_ns

    @property
    def _held_for_readers(self) -> Any:
        return None if self._held is None else self._held[0]

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._state_pubs = {j: publisher(self, self._state_topic(j), self._record_depth)
                            for j in self.joints}
        self._effort_buffers = {j: cdr.EffortBuffer(j) for j in self.joints}
        self._state_buffers = {j: cdr.ControllerStateBuffer() for j in self.joints}
        self._plant_clock = PlantClock(self, self._period_ns, self._on_clock)
        state_sub, others = self._subscribe()
        self._input_subs = [state_sub, self._plant_clock.subscription, *others]
        self._inputs = {j: ReferenceInput(
            self, j, self.diagnostics, lambda: self._now_ns, self._on_reference,
            command_topic=self.command_topic,
            check=self._reference_check_of(j)) for j in self.joints}
        self._readers_timer = self.create_timer(READERS_CHECK_S, self._check_readers,
                                                clock=self._steady)
        self._watch = StateWatch(self, self.diagnostics, state_sub, self._state_timeout_s,
                                 lambda: self._is_active, also=self._state_inputs(others))
        self._transition("inactive")
        return SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._is_active = True
        self._offer_efforts()
        self._transition("active")
        return SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._is_active = False
        self.sequencer.pending = self._held = None
        self._transition("inactive")
        return SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._destroy_interfaces()
        self._transition("unconfigured")
        return SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._destroy_interfaces()
        self._transition("finalized")
        return SUCCESS

    def _transition(self, label: str) -> None:
        self.diagnostics.set_value("lifecycle", label)
        note = {"inactive": ": subscribed, no effort", "active": ": answering states"}
        self.get_logger().info(f"{label}{note.get(label, '')}")

    def _destroy_interfaces(self) -> None:
        for sub in (*self._input_subs,
                    *(s for i in self._inputs.values() for s in i.subscriptions)):
            self.destroy_subscription(sub)
        for pub in (*self._effort_pubs.values(), *self._state_pubs.values()):
            self.destroy_publisher(pub)
        if self._watch is not None:
            self._watch.stop()
        for timer in (self._readers_timer, self._wait_timer):
            if timer is not None:
                self.destroy_timer(timer)
        self._clear_interfaces()
        self._clear_stamps()

    def _offer_efforts(self) -> None:
        # Offered only once active with every reference: a plant that waits for these
        # publishers to match knows the controller can answer.
        ready = self._inputs and all(i.trajectory for i in self._inputs.values())
        if self._is_active and ready and not self._effort_pubs:
            self._effort_pubs = {j: publisher(self, topics.effort(j)) for j in self.joints}

    # --- inputs ----------------------------------------------------------------------

    def _on_reference(self) -> None:
        self._offer_efforts()
        self._retry_pending()

    def _retry_pending(self) -> None:
        pending = self.sequencer.take_pending()
        if pending is not None:
            self._step(*pending)

    def _on_clock(self) -> None:
        """The plant's clock moved: a state that led it is taken or refused now."""
        if self._early is not None:
            sample, self._early = self._early, None
            self._on_sample(sample, deferred=True)

    def _on_sample(self, sample: Any, deferred: bool = False) -> None:
        """A parsed state sample of the plant."""
        stamp_ns = sample.stamp_ns
        if stamp_ns > self._now_ns:
            ahead = self._plant_clock.too_far_ahead(stamp_ns)
            if ahead:
                self._lead(sample, ahead, deferred)
                return
        self._watch.seen()
        positions, velocities = self._measured(sample)
        refusal = state_refusal(positions, velocities, self._bounds, self.joints)
        if not self._is_active:
            if refusal is None:
                self._now_ns = max(self._now_ns, stamp_ns)
            return
        if refusal is not None:
            self._refuse(stamp_ns, refusal)
            return
        verdict = self.sequencer.classify(stamp_ns, self._clock_went_back)
        if verdict == seq.REPEAT:
            self._repeat_answer()
            return
        if verdict == seq.STALE:
            self.diagnostics.bad_input(conversions.STALE_STAMP, (
                f"state stamp {stamp_ns} ns is not after the last answered "
                f"{self.sequencer.last_ns} ns; ignored"))
            return
        if stamp_ns > self._now_ns or verdict == seq.RESYNC:
            self._now_ns = stamp_ns
        self._step(sample, verdict)

    def _lead(self, sample: Any, ahead: str, deferred: bool) -> None:
        """A state stamped ahead of the plant's clock: it waits for the clock's next
        message once (the clock may only be behind in the queue), then is refused."""
        if deferred:
            self.diagnostics.bad_input(conversions.FUTURE_STAMP, f"state {ahead}")
            return
        held, self._early = self._early, sample
        if held is not None:  # one is held at a time: the older one is decided now
            self._on_sample(held, deferred=True)

    def _clock_went_back(self) -> bool:
        back = self._plant_clock.went_back(self.sequencer.last_ns)
        if back:
            self.diagnostics.warn_limited("resync", back)
        return bool(back)

    def _repeat_answer(self) -> None:
        """The plant resent the state just answered (it did not get the answer): the same
        answer again, without a second step of the law."""
        for joint in self.joints:
            self._effort_pubs[joint].publish(self._effort_buffers[joint].message)
            self._state_pubs[joint].publish(self._state_buffers[joint].message)
        self.diagnostics.count("repeated_answers")

    def _readers_missing(self) -> list[str]:
        """Readers of this node's answers not matched yet (the effort publishers exist)."""
        extra = self._extra_subscribers
        pubs = [(pub, 1 + extra) for pub in self._effort_pubs.values()]
        pubs += [(pub, extra) for pub in self._state_pubs.values()]
        return [f"{wanted} readers of {pub.topic_name}" for pub, wanted in pubs
                if pub.get_subscription_count() < wanted]

    def _check_readers(self) -> None:
        if not self._effort_pubs:
            return
        missing = self._readers_missing()
        if missing:
            if self._held is not None:
                self.diagnostics.warn_limited("readers", (
                    f"holding the answer to the state at {self._held[0].stamp_ns} ns: "
                    f"waiting for {missing}"))
            return
        self.destroy_timer(self._readers_timer)
        self._readers_timer = None
        held, self._held = self._held, None
        if held is not None:
            self._step(*held)

    def _wait_for_stream(self, sample: Any, verdict: str) -> None:
        if self.sequencer.wait(sample, verdict):
            self.diagnostics.count("reference_waits")
            self.diagnostics.warn_limited("reference_wait", (
                f"state at {sample.stamp_ns} ns is past a reference stream's last point: "
                "waiting for its next window"))
        if self._wait_timer is None:
            self._wait_timer = self.create_timer(WAIT_CHECK_S, self._check_wait,
                                                 clock=self._steady)

    def _check_wait(self) -> None:
        """A state waits for the streams' next window; once a stream has no publisher
        its trajectory comes to rest from its last point instead."""
        alive = all(i.stream_alive() for i in self._inputs.values())
        if self.sequencer.pending is None or not alive:
            self.destroy_timer(self._wait_timer)
            self._wait_timer = None
            self._retry_pending()

    def _references(self, sample: Any, verdict: str, positions: Sequence[float],
                    velocities: Sequence[float]) -> list[ReferenceSample] | str:
        """Every joint's reference at the sample's stamp, or ``WAIT`` or ``MISSING``.

        The first answer on ``joint_states`` restarts the references when the state lies
        off their start (``hardware_stamps.off_the_start``); on the per-joint topics, when
        it comes after ``RESUME_AFTER_S``."""
        first = self.sequencer.last_ns is None
        late_start = first and not self._hardware and sample.stamp_ns > RESUME_AFTER_S * 1e9
        paused = verdict == seq.GAP and (self.sequencer.missing_steps(sample.stamp_ns)
                                         * self._period_ns > RESUME_AFTER_S * 1e9)
        blend_ns = int(round(RESUME_BLEND_S * 1e9))
        restart_ns = self._restart_ns = blend_ns if late_start or paused else 0
        refs = self._lookup(sample.stamp_ns, positions, velocities, restart_ns)
        if (first and self._hardware and not restart_ns and isinstance(refs, list)
                and hardware_stamps.off_the_start(refs, positions, velocities)):
            self._restart_ns = blend_ns
            refs = self._lookup(sample.stamp_ns, positions, velocities, blend_ns)
        return refs

    def _lookup(self, stamp_ns: int, positions: Sequence[float],
                velocities: Sequence[float], restart_ns: int) -> list[ReferenceSample] | str:
        refs = []
        for joint, q, qd in zip(self.joints, positions, velocities):
            ref = self._inputs[joint].lookup(stamp_ns, q, qd, restart_ns)
            if ref is reference_input.WAIT or ref is reference_input.MISSING:
                return ref
            refs.append(ref)
        return refs

    def _step(self, sample: Any, verdict: str) -> None:
        mark = self._step_timer.start()
        positions, velocities = self._measured(sample)
        refs = self._references(sample, verdict, positions, velocities)
        if refs is reference_input.WAIT:
            self._wait_for_stream(sample, verdict)
            return
        if refs is reference_input.MISSING or not self._effort_pubs:
            self.diagnostics.bad_input(MISSING_REFERENCE, (
                f"no reference for every joint at {sample.stamp_ns} ns; no effort sent"))
            return
        if self._readers_timer is not None:
            self._held = (sample, verdict)
            return
        rejoining = self.rejoin.covers(sample.stamp_ns, self._restart_ns,
                                       sample.stamp_ns - self._period_ns, self._sent)
        self.adapting = not rejoining
        outputs = self._compute(sample, verdict, refs)
        if outputs is None:
            self.sequencer.wait(sample, verdict)
            return
        if isinstance(outputs, Refusal):
            self._refuse(sample.stamp_ns, outputs)
            return
        if rejoining:
            outputs, bounded = self.rejoin.bound(sample.stamp_ns, outputs)
            self.diagnostics.count("resumes", int(self._restart_ns > 0))
            self.diagnostics.count("rate_bounded", bounded)
        self._step_timer.stop(mark)
        if verdict != seq.ANSWER:
            self._report(sample.stamp_ns, verdict)
        self.sequencer.answered(sample.stamp_ns)
        for each in self._inputs.values():
            each.commit()
        self._publish(sample.stamp_ns, positions, velocities, refs, outputs)

    def _report(self, stamp_ns: int, verdict: str) -> None:
        """Say what an answered sample's verdict (other than ``ANSWER``) means."""
        if verdict == seq.GAP:
            self.diagnostics.count("stamp_gaps")
            self.diagnostics.count("states_lost", self.sequencer.missing_steps(stamp_ns))
            self.diagnostics.warn_limited("gap", (
                f"{self.sequencer.missing_steps(stamp_ns)} steps missing before the state at "
                f"{stamp_ns} ns (lost samples, a pause or a reactivation): stepped as one "
                "period"))
        elif verdict == seq.MISMATCH:
            self.diagnostics.bad_input(PERIOD_MISMATCH, (
                f"state at {stamp_ns} ns is {stamp_ns - self.sequencer.last_ns} ns after the "
                f"last answered, not a multiple of control_period ({self._period_ns} ns): "
                "the plant runs another period"))
        elif verdict == seq.RESYNC:
            self.diagnostics.count("resyncs")

    def _publish(self, stamp_ns: int, positions: Sequence[float], velocities: Sequence[float],
                 refs: Sequence[ReferenceSample], outputs: Sequence[LawOutput]) -> None:
        self._sent = tuple(out.effort for out in outputs)
        for j, joint in enumerate(self.joints):
            out = outputs[j]
            self._effort_pubs[joint].publish(
                self._effort_buffers[joint].effort(stamp_ns, out.effort))
            self._state_pubs[joint].publish(self._state_buffers[joint].state(
                stamp_ns, refs[j].position - positions[j], refs[j].velocity - velocities[j],
                out))
            if out.saturated:
                self.diagnostics.count("saturated")
        self.diagnostics.count("steps")

    def _refuse(self, stamp_ns: int, refusal: Refusal) -> None:
        """A sample or step the guard refused: counted, logged as an error, nothing
        published; the stamp stays unanswered (the next one is a gap)."""
        self.diagnostics.fault(REFUSED_STEPS, (
            f"state at {stamp_ns / 1e9:.6f} s refused: {refusal.reason}; no effort sent, "
            "the law keeps its state"))
        self.diagnostics.count(refusal.kind)

    def _report_timing(self) -> None:
        self._lost_states.report()
        self.diagnostics.set_values(self._step_timer.values())

    def _on_reset(self, _request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        what = self._reset_law()
        self._clear_stamps()
        self._step_timer.reset()
        self.diagnostics.counters.reset(keep=("resets",))
        self.diagnostics.count("resets")
        response.success = True
        response.message = f"{what}, statistics restarted, stamps accepted from 0"
        self.get_logger().info(response.message)
        return response
