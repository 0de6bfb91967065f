"""What a controller knows of its plant besides the states: the plant's clock, against
which a state's stamp is checked, and how long ago the last state came.

A controller's time is the stamps of its states, and no message but the plant's own
stream may move it. The plant publishes a step's state just before its clock, so a stamp
leading the plant's clock (the arm's ``clock``) by more than one control period is no
state of this plant: taking it as the current time would make every real state after it
stale. The controller holds such a state until the clock's next message (the clock may
only be behind it in the queue) and then refuses it (``future_stamp``). When the
plant's clock goes back behind the last answered stamp (a reset of the plant), the
controller follows it. And a controller that gets no state for ``state_timeout`` says so
(WARN): the plant finished, paused, or is gone. See docs/reliability.md.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from adaptive_joint_ctrl.interface import cdr, topics
from adaptive_joint_ctrl.runtime.diagnostics import NodeDiagnostics
from adaptive_joint_ctrl.runtime.endpoints import subscription
from adaptive_joint_ctrl.runtime.lease_watch import LeaseWatch

# How long a node on sim time may go without a clock before an unremapped one says so, s.
SIM_CLOCK_WAIT_S = 0.5
# How often a controller checks that states still come, and who publishes them, s.
STATE_CHECK_S = 0.25
STATE_PUBLISHERS = "state_publishers"


def clock_remap_problem(node: Node) -> str:
    """Why ``node`` cannot get its arm's clock, or an empty string.

    rclpy's time source takes sim time from ``/clock``. A node of a namespaced arm must
    be remapped ``-r /clock:=clock`` (``topics.CLOCK_REMAP``), or it listens on
    ``/clock`` while its plant publishes on ``/<arm>/clock`` and gets no time at all.
    """
    arm_clock = node.resolve_topic_name(topics.CLOCK.name)
    listened = node.resolve_topic_name(topics.SIM_TIME_TOPIC)
    if listened == arm_clock:
        return ""
    return (f"no clock on {arm_clock}: this node takes its sim time from {listened}; start "
            f"it with -r {topics.CLOCK_REMAP[0]}:={topics.CLOCK_REMAP[1]}")


def watch_sim_clock(node: Node) -> None:
    """For a node on sim time: if no clock came within ``SIM_CLOCK_WAIT_S`` and the node
    is not remapped to its arm's clock (``clock_remap_problem``), say so (ERROR)."""
    if not node.get_parameter("use_sim_time").value or not clock_remap_problem(node):
        return
    timer = None

    def check() -> None:
        node.destroy_timer(timer)
        if node.get_clock().now().nanoseconds == 0:
            node.get_logger().error(clock_remap_problem(node))

    timer = node.create_timer(SIM_CLOCK_WAIT_S, check,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))


class PlantClock:
    """The plant's newest clock, taken serialized and decoded only when a stamp needs it.

    Parameters
    ----------
    node : Node
        The controller; the subscription to the arm's ``clock`` is created here.
    lead_ns : int
        How far a state's stamp may be ahead of the clock, ns: one control period.
    on_tick : callable, optional
        Called after each clock message.
    """

    def __init__(self, node: Node, lead_ns: int,
                 on_tick: Callable[[], None] | None = None) -> None:
        self.lead_ns = lead_ns
        self._data: bytes | None = None
        self._ns: int | None = None
        self._on_tick = on_tick
        self.subscription = subscription(node, topics.CLOCK, self._take, topics.CLOCK_INPUT,
                                         raw=True)

    @property
    def heard(self) -> bool:
        """Whether a clock message came."""
        return self._data is not None or self._ns is not None

    def _take(self, data: bytes) -> None:
        self._data = data
        if self._on_tick is not None:
            self._on_tick()

    def now_ns(self) -> int | None:
        """The plant's newest clock, ns; None before its first message."""
        if self._data is not None:
            self._ns = cdr.clock_ns(self._data)
            self._data = None
        return self._ns

    def too_far_ahead(self, stamp_ns: int) -> str:
        """Why ``stamp_ns`` cannot be a state of this plant now, or an empty string
        (also before the clock's first message: nothing to check against then)."""
        known = self._ns
        if known is not None and stamp_ns <= known + self.lead_ns:
            return ""  # the common case, without decoding the newest clock
        clock = self.now_ns()
        if clock is None or stamp_ns <= clock + self.lead_ns:
            return ""
        return (f"stamped {stamp_ns / 1e9:.9f} s, ahead of the plant's clock "
                f"({clock / 1e9:.9f} s) by more than one control period; refused")

    def went_back(self, last_answered_ns: int) -> str:
        """Why a stamp before ``last_answered_ns`` is no stale state but the plant's
        time after a reset (its clock went back behind it), or an empty string."""
        clock = self.now_ns()
        if clock is None or clock + self.lead_ns >= last_answered_ns:
            return ""
        return (f"the plant's clock went back to {clock / 1e9:.6f} s, before the last "
                f"answered state at {last_answered_ns / 1e9:.6f} s: answering from its time "
                "on (the law keeps its state; ~/reset zeroes it)")


class StateWatch:
    """Reports, as a WARN, an active controller that got no state for ``timeout_s``, and
    as an ERROR a state topic with more than one publisher.

    rclpy's message info names no publisher, so a second participant that publishes on
    a state topic is found from the graph (as the plant finds a second controller):
    ``state_publishers`` counts each time one appears. ``seen()`` is called for every
    state; ``stop()`` destroys the timer.
    """

    def __init__(self, node: Node, diagnostics: NodeDiagnostics, state_sub,
                 timeout_s: float, active, also: Sequence[Any] = ()) -> None:
        self._node = node
        self._diagnostics = diagnostics
        self._sub = state_sub
        self._subs = (state_sub, *also)
        self._conflicted: set[str] = set()
        self._timeout_s = timeout_s
        self._active = active
        self._at: float | None = None
        # The plant's clock offers a liveliness lease: a killed plant is told from a
        # finished or paused one before the graph forgets it.
        self._lease = LeaseWatch(node, topics.PLANT_PRESENCE)
        self._timer = node.create_timer(STATE_CHECK_S, self._check,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def seen(self) -> None:
        self._at = time.monotonic()

    def _check(self) -> None:
        self._check_publishers()
        if not self._active() or self._at is None:
            return
        silent = time.monotonic() - self._at
        if silent < self._timeout_s:
            self._diagnostics.set_warning("")
            return
        if not self._sub.get_publisher_count():
            gone = "it has no publisher: the plant is gone"
        elif self._lease.lost:
            gone = f"{self._lease.gone} is gone (its liveliness lease lapsed)"
        else:
            gone = "the plant finished, paused or is stopped"
        message = (f"no state on {self._sub.topic_name} for {silent:.1f} s (state_timeout): "
                   f"{gone}")
        if not self._diagnostics.warning:
            # Once per silence: it may last (a finished plant publishes nothing more).
            self._diagnostics.count("state_timeouts")
            self._node.get_logger().warning(message)
        self._diagnostics.set_warning(message)

    def _check_publishers(self) -> None:
        for sub in self._subs:
            count = sub.get_publisher_count()
            if count <= 1:
                self._conflicted.discard(sub.topic_name)
            elif sub.topic_name not in self._conflicted:
                self._conflicted.add(sub.topic_name)
                self._diagnostics.fault(STATE_PUBLISHERS, (
                    f"{sub.topic_name} has {count} publishers: only the plant may publish "
                    "there, and another one can steer this controller"))

    def stop(self) -> None:
        self._node.destroy_timer(self._timer)
