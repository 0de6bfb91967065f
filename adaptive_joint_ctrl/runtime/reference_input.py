"""A controller's reference for one joint: what it holds, where it comes from, and what it
answers for a state's stamp (docs/ros_interface.md, "References").

Two inputs, both ``trajectory_msgs/JointTrajectory`` with joint_trajectory_controller's
semantics (``core/trajectory.py``), the newest replacing the older from its first point on:

- ``<joint>/reference``, the reference generator's rolling horizon (transient-local, so a
  controller started late gets the newest window). A state past the last point of a
  window waits for the next window as long as the stream has a publisher: holding there
  would give the arm another reference than the offline run whenever the generator falls
  behind the plant. Once the stream has no publisher, the reference comes to rest from
  the stream's last point (``stopped``); a generator whose liveliness lease lapsed
  (killed) counts as none, and is named.
- ``~/joint_trajectory`` (a joint controller's; volatile, what ``ros2 topic pub`` sends):
  a trajectory that ends. After its last point the controller holds it.

Each input has a size limit, checked on the serialized message before it is decoded
(the decoding itself would block the control loop and take the memory): a trajectory
sent by hand of more than ``MAX_TRAJECTORY_POINTS`` points, or a stream chunk of more
than ``MAX_CHUNK_POINTS`` (the reference generator's own cap on its horizon), is refused
whole (``oversized``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rclpy.node import Node
from rclpy.serialization import deserialize_message

from adaptive_joint_ctrl.core.guard import Refusal
from adaptive_joint_ctrl.core.reference import ReferenceSample
from adaptive_joint_ctrl.core.trajectory import Trajectory, TrajectoryPoint
from adaptive_joint_ctrl.interface import cdr, conversions, topics
from adaptive_joint_ctrl.interface.conversions import BadInput
from adaptive_joint_ctrl.output.exit_status import ExitStatus
from adaptive_joint_ctrl.runtime.diagnostics import NodeDiagnostics
from adaptive_joint_ctrl.runtime.endpoints import subscription
from adaptive_joint_ctrl.runtime.lease_watch import LeaseWatch

MISSING_REFERENCE = "missing_reference"
OVERSIZED = conversions.OVERSIZED
# Points of a trajectory sent to ~/joint_trajectory: a JTC goal is a few waypoints, and
# this many are decoded and checked in a few milliseconds.
MAX_TRAJECTORY_POINTS = 1000
# Points of a stream chunk: the reference generator's cap on its whole horizon.
MAX_CHUNK_POINTS = 100_000
# Serialized bytes a one-joint point can take at most (four arrays of one double, each
# with its length and alignment, and its time_from_start), and the message's own header,
# joint name and frame id at most.
POINT_BYTES = 72
MESSAGE_BYTES = 4096
# What ``lookup`` answers besides a sample.
WAIT = "wait"
MISSING = "missing"
# A stream that ends mid-motion (no publisher left) comes to rest over this long, s: its
# last point held at once would be a step in velocity and acceleration, which a law with
# high gains and acceleration feed-forward answers with a runaway effort within a few
# periods.
STOP_S = 0.5


def stopped(trajectory: Trajectory, stop_s: float = STOP_S, travel: bool = True
            ) -> Trajectory:
    """``trajectory``'s last point brought to rest ``stop_s`` later (s), continuous in
    position, velocity and acceleration: the minimum-jerk stop, whose free end lies
    ``v * stop_s / 2 + a * stop_s**2 / 12`` past the last position (rad, from the last
    point's velocity ``v`` and acceleration ``a``); without ``travel``, back at the last
    position (where the stop's end would be refused: beyond a joint limit)."""
    last_ns = trajectory.last_ns
    last = trajectory.sample(last_ns)
    rest = last.position
    if travel:
        rest += last.velocity * stop_s / 2 + last.acceleration * stop_s ** 2 / 12
    return Trajectory([TrajectoryPoint(last_ns, *last),
                       TrajectoryPoint(last_ns + round(stop_s * 1e9), rest, 0.0, 0.0)])


class ReferenceInput:
    """One joint's reference inputs on ``node``.

    Parameters
    ----------
    node : Node
        The controller; its subscriptions are created here.
    joint : str
        The joint.
    diagnostics : NodeDiagnostics
        Counts ``references`` (stream windows), ``trajectories`` (sent on
        ``~/joint_trajectory``) and the rejected ones by kind.
    now_ns : callable
        The controller's current time, ns: the stamp of the newest state it received.
    on_change : callable
        Called after a new trajectory was taken.
    command_topic : str or None
        The private topic of sent trajectories (``~/joint_trajectory``), or None.
    check : callable, optional
        ``check(point) -> Refusal | None`` for each point of a new trajectory: one that is
        refused (beyond the controller's plausibility bounds) rejects the whole message.
    """

    def __init__(self, node: Node, joint: str, diagnostics: NodeDiagnostics,
                 now_ns: Callable[[], int], on_change: Callable[[], None],
                 command_topic: str | None = topics.JOINT_TRAJECTORY.name,
                 check: Callable[[ReferenceSample], Refusal | None] | None = None) -> None:
        self.joint = joint
        self._check = check
        self.trajectory: Trajectory | None = None
        # The trajectory started from a measured state (or the stream's, stopped) by
        # ``lookup``, until ``commit``.
        self._started: Trajectory | None = None
        self._stopping = False
        self.from_stream = False
        self._node = node
        self._diagnostics = diagnostics
        self._now_ns = now_ns
        self._on_change = on_change
        # The stream is taken serialized: a chunk is read without building its message.
        self._chunk_reader = cdr.ReferenceChunkReader(joint)
        self._stream = subscription(node, topics.reference(joint), self._take_serialized,
                                    raw=True)
        self._lease = LeaseWatch(node, topics.REFERENCE_PRESENCE, self._on_lease)
        self._lease_error = ""
        self._command = None if command_topic is None else subscription(
            node, topics.JOINT_TRAJECTORY, self._take_command, name=command_topic, raw=True)

    @property
    def subscriptions(self) -> tuple[Any, ...]:
        return tuple(s for s in (self._stream, self._command) if s is not None)

    def stream_alive(self) -> bool:
        """Whether the reference stream has a publisher (not one whose lease lapsed)."""
        return self._stream.get_publisher_count() > 0 and not self._lease.lost

    def _on_lease(self) -> None:
        if self._lease.lost:
            self._lease_error = (f"the reference generator {self._lease.gone} is gone (its "
                                 f"liveliness lease on {self._lease.subscription.topic_name} "
                                 f"lapsed): {self.joint}'s reference comes to rest after its "
                                 "last point")
            self._diagnostics.set_error(self._lease_error)
            self._node.get_logger().error(self._lease_error)
            # The node's process exits NODE_FAILED (README, "Exit statuses"): the run lost
            # a node, and this joint followed another reference than the run's from then.
            if getattr(self._node, "run_failure", None) is None:
                self._node.run_failure = (ExitStatus.NODE_FAILED, (
                    f"the reference generator {self._lease.gone} was lost: the liveliness "
                    f"lease on {self._lease.subscription.topic_name} lapsed"))
        else:
            if self._diagnostics.status_fields()[1] == self._lease_error:
                self._diagnostics.set_error("")
            self._node.get_logger().info(f"{self._stream.topic_name} has a live publisher "
                                         "again")

    def _oversized(self, data: bytes, max_points: int, what: str) -> bool:
        if len(data) <= MESSAGE_BYTES + POINT_BYTES * max_points:
            return False
        self._diagnostics.bad_input(OVERSIZED, (
            f"{what} of {len(data)} bytes: more than {max_points} points; refused whole"))
        return True

    def _take_command(self, data: bytes) -> None:
        if self._oversized(data, MAX_TRAJECTORY_POINTS, "joint_trajectory"):
            return
        try:
            msg = deserialize_message(data, conversions.JointTrajectory)
        except Exception as error:  # noqa: BLE001 - any decoding error is a bad message
            self._diagnostics.bad_input(conversions.MALFORMED,
                                        f"joint_trajectory rejected: {error}")
            return
        if len(msg.points) > MAX_TRAJECTORY_POINTS:
            self._diagnostics.bad_input(OVERSIZED, (
                f"joint_trajectory of {len(msg.points)} points: more than "
                f"{MAX_TRAJECTORY_POINTS}; refused whole"))
            return
        self.take(msg, False)

    def _take_serialized(self, data: bytes) -> None:
        if self._oversized(data, MAX_CHUNK_POINTS, "reference chunk"):
            return
        self._take_parsed(lambda now: self._chunk_reader.trajectory(data, now), True)

    def take(self, msg: conversions.JointTrajectory, from_stream: bool) -> None:
        """A trajectory message from the stream (``from_stream``) or sent by hand."""
        self._take_parsed(lambda now: conversions.parse_trajectory(msg, self.joint, now),
                          from_stream)

    def _take_parsed(self, parse: Callable[[int], Trajectory], from_stream: bool) -> None:
        """The trajectory ``parse(now_ns)`` gives, checked against the bounds."""
        what = "reference" if from_stream else "joint_trajectory"
        now = self._now_ns()
        try:
            new = parse(now)
            self._check_points(new)
        except (BadInput, ValueError) as error:
            kind = error.kind if isinstance(error, BadInput) else conversions.BAD_ARRAYS
            self._diagnostics.bad_input(kind, f"{what} rejected: {error}")
            return
        old = self.trajectory
        self._started, self._stopping = None, False
        if old is None:
            self.trajectory = new
        elif new.first_ns > old.last_ns >= now:
            # The stream's next chunk (or a trajectory queued after the current one).
            old.extend(new)
            old.prune(now)
        else:
            self.trajectory = old.spliced(new, now)
        self.from_stream = from_stream
        self._diagnostics.count("references" if from_stream else "trajectories")
        if not from_stream:
            self._node.get_logger().info(
                f"following a trajectory of {len(new)} points for {self.joint}, "
                f"{new.first_ns / 1e9:.6f} s to {new.last_ns / 1e9:.6f} s (then holding "
                "its last point)")
        self._on_change()

    def _check_points(self, trajectory: Trajectory) -> None:
        if self._check is None:
            return
        for t_ns, point in trajectory.points.items():
            refusal = self._check(point)
            if refusal is not None:
                raise BadInput(refusal.kind, f"the point at {t_ns / 1e9:.6f} s: "
                                             f"{refusal.reason}")

    def lookup(self, stamp_ns: int, position: float, velocity: float, restart_ns: int = 0
               ) -> ReferenceSample | str:
        """The reference for a state at ``stamp_ns`` (rad, rad/s), or ``WAIT`` or
        ``MISSING``. It changes nothing: ``commit`` does, once the step was answered.

        Before the trajectory's first point the trajectory starts from that state, as
        joint_trajectory_controller starts from the current one; with ``restart_ns`` (a
        controller resuming after a pause) it restarts from that state and rejoins the
        trajectory ``restart_ns`` later (``Trajectory.restarted_from``), once the stream
        reaches that point: the chunks that come later then extend the restarted
        trajectory instead of replacing its blend. Past the last point of a stream that
        has no publisher any more, the stream's trajectory comes to rest (``stopped``).
        """
        self._started, self._stopping = None, False
        trajectory = self.trajectory
        if trajectory is None:
            return MISSING
        if not restart_ns:
            point = trajectory.points.get(stamp_ns)  # a stored instant: the usual case
            if point is not None:
                return point
        if stamp_ns < trajectory.first_ns:
            self._started = trajectory = trajectory.starting_from(stamp_ns, position,
                                                                  velocity)
        elif stamp_ns > trajectory.last_ns and self.from_stream and self.stream_alive():
            return WAIT
        elif restart_ns:
            if (stamp_ns + restart_ns > trajectory.last_ns and self.from_stream
                    and self.stream_alive()):
                return WAIT  # the point to rejoin has not come yet
            self._started = trajectory = trajectory.restarted_from(stamp_ns, position,
                                                                   velocity, restart_ns)
        elif stamp_ns > trajectory.last_ns and self.from_stream:
            self._started = trajectory = self._stopped(trajectory)
            self._stopping = True
        return trajectory.sample(stamp_ns)

    def _stopped(self, trajectory: Trajectory) -> Trajectory:
        """``stopped(trajectory)``, at the last position where its end would be refused."""
        stop = stopped(trajectory)
        if self._check is not None and self._check(stop.sample(stop.last_ns)) is not None:
            return stopped(trajectory, travel=False)
        return stop

    def commit(self) -> None:
        """The step of the last ``lookup`` was answered: a trajectory it started from the
        measured state, or the stream's stopped, is this input's trajectory from now on
        (a stopped stream's is held as a trajectory sent by hand is)."""
        if self._started is None:
            return
        self.trajectory, self._started = self._started, None
        if self._stopping:
            self._stopping, self.from_stream = False, False
            self._node.get_logger().warning(
                f"{self._stream.topic_name} ended at {self.trajectory.first_ns / 1e9:.6f} s "
                f"with no publisher left: {self.joint}'s reference comes to rest by "
                f"{self.trajectory.last_ns / 1e9:.6f} s")
