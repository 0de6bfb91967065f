"""QoS profiles of the system's topics, chosen once here (see docs/ros_interface.md).

Every publisher is reliable, so the ``ros2 topic echo`` / ``ros2 topic hz`` defaults
(reliable or best-effort, volatile) match all of them.

- The control loop (``/<joint>/joint_state``, ``/<joint>/effort``): reliable, volatile,
  keep-last ``CONTROL_LOOP_DEPTH`` (100) on the writer. The plant and the controllers only
  ever need the newest sample; the reason for the small depth is at the constant.
- Per-step telemetry (``/joint_states``, ``/<joint>/controller_state``, ``/disturbance``,
  ``/applied_effort``, ``/clock``): reliable, volatile, keep-last ``TELEMETRY_DEPTH``. In
  lockstep the plant never has more than one step in flight to the controllers, so the depth only
  matters to passive readers (a bag recorder, the bring-up's collector): it lets them fall
  that many steps behind without a loss. The writers' depth is the plant's and the
  controllers' ``record_depth`` parameter; a realtime bring-up sets it to the whole run
  (up to ``MAX_RECORD_DEPTH``), since a reader starved of CPU next to a ``SCHED_FIFO``
  loop lost samples at 1000 (docs/performance.md). Such a reader of the control-loop
  topics keeps the same depth in its own history, so its callbacks can lag as far; the writer's 100
  only bound how far back a sample its transport dropped can be resent. For a slower
  reader the plant offers back-pressure (``ack_every_steps``, off by
  default): every so many steps it waits, bounded by ``ack_timeout``, until every
  reliable reader has acknowledged ``/joint_states``, so the reader throttles the loop
  instead of losing samples. At the end of a run it always waits once, so a recorder
  holds the last step before the end is announced.
- Reference (``/<joint>/reference``): reliable, transient-local, depth 1: a latched
  horizon that a controller started late still receives. ``ros2 topic echo`` needs
  ``--qos-durability transient_local`` to see a horizon published before it started.
- Clock (``/clock``): as the telemetry above; rclpy's time source subscribes
  best-effort, which matches.
- Diagnostics and the external-torque input: reliable, volatile, depth 10 (the
  ``ros2 topic pub`` default).
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# 1 s of 1 kHz steps: a reader this far behind the loop still loses nothing. Deeper
# histories measurably slow every publish (docs/performance.md).
TELEMETRY_DEPTH = 1000
# The most a record writer keeps when a run asks for more (record_depth parameters): a
# minute at 1 kHz. Fast DDS allocates the history as samples arrive (a plant's resident
# size at start-up was the same at 60 000 as at 1000), so a short run costs only what it
# holds.
MAX_RECORD_DEPTH = 60_000
# Measured: at a depth of 1000 the 1 kHz loop missed a deadline every ~683 steps, at the
# same steps in every run; at 10 and at 100 it did not (docs/performance.md). Our reading:
# a reliable volatile writer frees the samples every reader has acknowledged, readers
# acknowledge when a heartbeat asks, and Fast DDS piggybacks one after a send buffer's
# worth of bytes, so ~683 samples were freed at once. The loop needs only the newest
# sample; 100 rather than 10 lets a starved recorder have 100 ms of samples resent.
CONTROL_LOOP_DEPTH = 100


def _reliable(depth: int, durability: DurabilityPolicy = DurabilityPolicy.VOLATILE
              ) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


def telemetry_qos(depth: int = TELEMETRY_DEPTH) -> QoSProfile:
    """Per-step state, effort and controller-state topics; ``depth`` is the writers'
    ``record_depth`` parameter where a node has one."""
    return _reliable(depth)


def control_loop_qos() -> QoSProfile:
    """What the plant and the controllers send each other per step: ``/<joint>/joint_state``
    and ``/<joint>/effort`` (their writers)."""
    return _reliable(CONTROL_LOOP_DEPTH)


def control_input_qos() -> QoSProfile:
    """What a controller or the plant reads per step: it only ever needs the newest few."""
    return _reliable(10)


def reference_qos() -> QoSProfile:
    """Latched reference horizon."""
    return _reliable(1, DurabilityPolicy.TRANSIENT_LOCAL)


def default_qos() -> QoSProfile:
    """Diagnostics, external torque, anything a human publishes with ``ros2 topic pub``."""
    return _reliable(10)
