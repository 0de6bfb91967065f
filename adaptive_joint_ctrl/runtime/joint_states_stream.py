"""A controller's hardware ``joint_states`` stream between its parsing and its step: each
sample's lead over the stream, the broadcaster's period at start-up, and the samples
before the next control instant, by the rules of ``runtime/hardware_stamps.py``.

The joint controller takes its joint from each message, the computed-torque controller
every joint; both hand the sample (anything with a ``stamp_ns``) to ``take``, which
passes what is to be stepped on to the node's ``_on_sample``.
"""

from __future__ import annotations

from typing import Any

from adaptive_joint_ctrl.interface import conversions
from adaptive_joint_ctrl.runtime import hardware_stamps

# The counter (and ERROR) of states refused from a broadcaster slower than the period.
SLOW = "slow_stream"
# The stream's counters besides it.
STREAM_KEYS = ("states_decimated", "states_probing", "late_states")


class JointStatesStream:
    """The hardware stream of a controller ``node`` (a ``ControllerNode`` with a
    ``HardwareSequencer``).

    Parameters
    ----------
    node : ControllerNode
        Its ``diagnostics``, ``sequencer``, ``_active``, ``_dt`` and ``_on_sample``.
    period_ns : int
        The control period, ns.
    jitter : float
        ``stamp_jitter``: the tolerance on a stamp's interval, a fraction of the period.
    """

    def __init__(self, node: Any, period_ns: int, jitter: float) -> None:
        self._node = node
        self._lead = hardware_stamps.StreamLead()
        self._probe = hardware_stamps.SlowStreamProbe(period_ns, jitter)

    def reset(self) -> None:
        """Forget the stream's stamps and period (a reset of the controller)."""
        self._lead.reset()
        self._probe.reset()

    def take(self, sample: Any) -> None:
        """A parsed sample: its lead checked against the stream's own stamps."""
        passed, refused = self._lead.take(sample)
        if refused is not None:
            self._node.diagnostics.bad_input(conversions.FUTURE_STAMP, (
                f"state stamped {refused.stamp_ns / 1e9:.9f} s leads the stream by more "
                f"than {hardware_stamps.LEAD_LIMIT_S} s and the next state does not follow "
                "it; refused"))
        for each in passed:
            self._step(each)

    def _step(self, sample: Any) -> None:
        node, probe = self._node, self._probe
        diagnostics = node.diagnostics
        if probe.add(sample.stamp_ns):
            diagnostics.fault(SLOW, (
                f"joint_states come every {probe.slow_period_ns / 1e6:.3f} ms, slower "
                f"than control_period {node._dt * 1e3:.3f} ms: refused (run the broadcaster "
                "at least as fast, or set control_period to its period)"))
        if probe.slow_period_ns is not None:
            diagnostics.count(SLOW)
            return
        if probe.waiting:
            diagnostics.count("states_probing")
            return
        if node._active and node.sequencer.is_early(sample.stamp_ns):
            diagnostics.count("states_decimated")
            return
        node._on_sample(sample)
