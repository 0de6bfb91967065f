"""The stamps of a hardware ``/joint_states`` as a controller takes them.

No rclpy here. A joint_state_broadcaster stamps its states with the hardware's time, at
its own rate and with jitter: its stamps are not exact multiples of the control period.
On that interface a controller steps by one rule (docs/ros2_control.md). With ``P`` the
control period, ``tol`` the jitter tolerance (a fraction of ``P``) and ``delta`` the time
from the last answered stamp to a sample's:

- ``delta < (1 - tol) P``: before the next control instant (a broadcaster faster than the
  controller): skipped, counted (``states_decimated``);
- ``|delta - P| <= tol P``: the next instant, stepped over the nominal ``P``: the jitter
  is the hardware's stamping, not the arm's motion;
- ``(1 + tol) P < delta < (2 - tol) P``: late, with no instant missed: stepped over the
  measured ``delta`` (``late_states``);
- ``delta >= (2 - tol) P``: a gap, reported (``stamp_gaps``, ``states_lost``) and stepped
  as one period, the law's gap rule (docs/ros_interface.md, Time);
- ``delta == 0``: a repeat; ``delta < 0``: stale (or a reset of the plant), as on the
  per-joint topics.

On activation, the first answered state restarts the references from the measured state
(as joint_trajectory_controller's activation starts from the current one) whenever it lies
off their start: further than ``START_TOLERANCE_RAD`` or ``START_TOLERANCE_RAD_S`` from the
reference at its stamp, on any joint (``off_the_start``), however soon after activation it
comes. The references then rejoin the trajectory over the base's blend
(``runtime/controller_base.py``). On this package's own plant the first state is the
reference's start, so nothing restarts and a lockstep run stays the offline one.

The stream is the only clock there is on hardware: a stamp leading the stream's newest
one by more than ``LEAD_LIMIT_S`` waits for the next sample and is taken (the hardware
paused) only when that one follows it; otherwise it is refused (``StreamLead``). A
broadcaster slower than the control period is found from its first ``PROBE_INTERVALS``
intervals (``SlowStreamProbe``); until they decide, only the first state is answered.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from adaptive_joint_ctrl.core.reference import ReferenceSample
from adaptive_joint_ctrl.interface.parameters import DEFAULT_JITTER, MAX_JITTER
from adaptive_joint_ctrl.runtime import answer_sequencer as seq
from adaptive_joint_ctrl.runtime.answer_sequencer import AnswerSequencer

# A stamp further ahead of the stream's newest than this is checked against the next one.
LEAD_LIMIT_S = 0.05
# Intervals a broadcaster's period is judged from at start-up.
PROBE_INTERVALS = 4
EARLY = "early"
# How far the first state may lie from the references' start without restarting them:
# above an encoder's resolution and a velocity estimate's noise at rest, well below an
# offset whose one-period correction would kick the arm.
START_TOLERANCE_RAD = 1e-3
START_TOLERANCE_RAD_S = 1e-2


def off_the_start(refs: Sequence[ReferenceSample], positions: Sequence[float],
                  velocities: Sequence[float]) -> bool:
    """Whether a measured state (rad, rad/s per joint) lies beyond the start tolerance
    of the references at its stamp on any joint."""
    return any(abs(ref.position - q) > START_TOLERANCE_RAD
               or abs(ref.velocity - qd) > START_TOLERANCE_RAD_S
               for ref, q, qd in zip(refs, positions, velocities))


class HardwareSequencer(AnswerSequencer):
    """``AnswerSequencer`` for jittered stamps (the rule of the module docstring).

    Parameters
    ----------
    period_ns : int
        The control period, ns.
    jitter : float
        The tolerance on a stamp's interval, a fraction of the period, in (0, 0.45].
    """

    def __init__(self, period_ns: int, jitter: float = DEFAULT_JITTER) -> None:
        if not 0.0 < jitter <= MAX_JITTER:
            raise ValueError(f"stamp_jitter must be in (0, {MAX_JITTER}], got {jitter}")
        super().__init__(period_ns)
        self.jitter = jitter
        self._early_ns = int(round((1.0 - jitter) * period_ns))
        self._late_ns = int(round((1.0 + jitter) * period_ns))
        self._gap_ns = int(round((2.0 - jitter) * period_ns))

    def classify(self, stamp_ns: int, clock_went_back: Callable[[], bool]) -> str:
        last = self.last_ns
        if last is None:
            return seq.ANSWER
        delta = stamp_ns - last
        if delta == 0:
            return seq.REPEAT
        if delta < 0:
            return seq.RESYNC if clock_went_back() else seq.STALE
        if delta < self._early_ns:
            return EARLY
        if delta <= self._late_ns:
            return seq.ANSWER
        return seq.LATE if delta < self._gap_ns else seq.GAP

    def is_early(self, stamp_ns: int) -> bool:
        """Whether ``stamp_ns`` comes before the next control instant (it is skipped)."""
        last = self.last_ns
        return last is not None and 0 < stamp_ns - last < self._early_ns

    def missing_steps(self, stamp_ns: int) -> int:
        if self.last_ns is None or stamp_ns <= self.last_ns:
            return 0
        return max(0, round((stamp_ns - self.last_ns) / self.period_ns) - 1)

    def step_dt(self, stamp_ns: int, verdict: str, nominal_s: float) -> float:
        """The dt a step of ``verdict`` integrates over, s: the measured interval for
        ``LATE``, the nominal period otherwise."""
        if verdict == seq.LATE and self.last_ns is not None:
            return (stamp_ns - self.last_ns) * 1e-9
        return nominal_s


class StreamLead:
    """A state's lead measured against the stream's own previous stamps.

    ``take(sample)`` returns the samples to pass on, in order, and a sample refused
    as leading the stream (or None). Each sample has a ``stamp_ns``.
    """

    def __init__(self, limit_ns: int = int(LEAD_LIMIT_S * 1e9)) -> None:
        self.limit_ns = limit_ns
        self.reset()

    def reset(self) -> None:
        """Forget the stream's stamps."""
        self.newest_ns: int | None = None
        self.held: Any = None

    def take(self, sample: Any) -> tuple[list[Any], Any]:
        held, self.held = self.held, None
        stamp = sample.stamp_ns
        if held is not None:
            if held.stamp_ns < stamp <= held.stamp_ns + self.limit_ns:
                self.newest_ns = stamp
                return [held, sample], None
            passed, _ = self.take(sample)
            return passed, held
        newest = self.newest_ns
        if newest is not None and stamp > newest + self.limit_ns:
            self.held = sample
            return [], None
        if newest is None or stamp > newest:
            self.newest_ns = stamp
        return [sample], None


class SlowStreamProbe:
    """Whether a broadcaster publishes slower than the control period, from the first
    ``PROBE_INTERVALS`` intervals between its stamps: slower when every one of them is
    beyond ``(1 + jitter)`` periods.
    """

    def __init__(self, period_ns: int, jitter: float = DEFAULT_JITTER,
                 intervals: int = PROBE_INTERVALS) -> None:
        self._late_ns = int(round((1.0 + jitter) * period_ns))
        self._wanted = intervals
        self.reset()

    def reset(self) -> None:
        self._last_ns: int | None = None
        self._intervals: list[int] = []
        self.decided = False
        self.slow_period_ns: int | None = None

    @property
    def waiting(self) -> bool:
        """Whether the stream's period is not known yet, after its first interval: the
        controller answers none of its states until it is."""
        return not self.decided and bool(self._intervals)

    def add(self, stamp_ns: int) -> bool:
        """Record a stamp; True once, when the stream is found to be slow."""
        if self.decided:
            return False
        last, self._last_ns = self._last_ns, stamp_ns
        if last is None or stamp_ns <= last:
            return False
        self._intervals.append(stamp_ns - last)
        if min(self._intervals) <= self._late_ns:
            self.decided = True
            return False
        if len(self._intervals) < self._wanted:
            return False
        self.decided = True
        self.slow_period_ns = sorted(self._intervals)[len(self._intervals) // 2]
        return True
