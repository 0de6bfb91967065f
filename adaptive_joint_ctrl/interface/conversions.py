"""The one boundary between ROS messages and the numerical core.

Only this module (and ``cdr``, its codec of the per-step topics) reads or writes message
fields. Every ``parse_*`` function validates what it reads and raises ``BadInput`` (with a
counter key) instead of letting a NaN, a wrong name or a malformed array through; every
``*_msg`` function builds a message. A parser takes rclpy's message or the tuples that
``cdr``'s readers make of a raw subscription's bytes alike. Time on the wire is integer
nanoseconds (``builtin_interfaces/Time``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

from builtin_interfaces.msg import Duration as DurationMsg
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from adaptive_joint_ctrl.core import guard
from adaptive_joint_ctrl.core.law import LawOutput
from adaptive_joint_ctrl.core.reference import ReferenceSample
from adaptive_joint_ctrl.core.trajectory import Trajectory, TrajectoryPoint

__all__ = ["BadInput", "Clock", "DiagnosticArray", "JointState", "JointTrajectory",
           "JointTrajectoryPoint"]

NS_PER_S = 1_000_000_000

DIAG_OK = DiagnosticStatus.OK
DIAG_WARN = DiagnosticStatus.WARN
DIAG_ERROR = DiagnosticStatus.ERROR

# Labels of a controller state (sensor_msgs/JointState used as a labelled vector,
# values in `position`); see docs/architecture.md.
CONTROLLER_STATE_FIELDS = ("e", "edot", "r", "k_i", "k_p", "k_d", "k_f", "effort",
                           "saturated")

# Counter keys of the bad inputs, shared by the nodes and /diagnostics.
WRONG_JOINT = "wrong_joint"
MALFORMED = "malformed"
OVERSIZED = "oversized"
BAD_ARRAYS = "bad_arrays"
STALE_STAMP = "stale_stamp"
FUTURE_STAMP = "future_stamp"
# A value beyond a plausibility bound, and a non-finite one: the guard's keys.
NON_FINITE = guard.NON_FINITE
IMPLAUSIBLE = guard.IMPLAUSIBLE


class BadInput(ValueError):
    """A message that must not reach the core; ``kind`` is its counter key."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


# --- time ---------------------------------------------------------------------------

def time_to_ns(stamp: TimeMsg) -> int:
    """``builtin_interfaces/Time`` to integer nanoseconds."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def ns_to_time(ns: int) -> TimeMsg:
    """Integer nanoseconds (>= 0) to ``builtin_interfaces/Time``."""
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return TimeMsg(sec=sec, nanosec=nanosec)


def duration_to_ns(duration: DurationMsg) -> int:
    return duration.sec * NS_PER_S + duration.nanosec


def ns_to_duration(ns: int) -> DurationMsg:
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return DurationMsg(sec=sec, nanosec=nanosec)


def clock_msg(ns: int) -> Clock:
    """``/clock`` at sim time ``ns``."""
    return Clock(clock=ns_to_time(ns))


# --- joint states and efforts ------------------------------------------------------

def joint_state_msg(stamp_ns: int, names: Sequence[str], positions: Sequence[float] = (),
                    velocities: Sequence[float] = (), efforts: Sequence[float] = ()
                    ) -> JointState:
    """A ``sensor_msgs/JointState`` (rad, rad/s, N m)."""
    msg = JointState()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.name = list(names)
    msg.position = [float(v) for v in positions]
    msg.velocity = [float(v) for v in velocities]
    msg.effort = [float(v) for v in efforts]
    return msg


JOINT_STATE_ARRAYS = ("position", "velocity", "effort")


def _finite(values: Sequence[float], what: str) -> None:
    for value in values:
        if not math.isfinite(value):
            raise BadInput(NON_FINITE, f"{what} holds a non-finite value {value}")


def _single_name(msg_names: Sequence[str], joint: str, what: str) -> None:
    if len(msg_names) != 1 or msg_names[0] != joint:
        raise BadInput(WRONG_JOINT, f"{what} names {list(msg_names)}, expected [{joint!r}]")


class JointSampleMsg(NamedTuple):
    """One joint's measured state: stamp (ns), position (rad), velocity (rad/s)."""

    stamp_ns: int
    position: float
    velocity: float


def parse_single_joint_state(msg: JointState, joint: str) -> JointSampleMsg:
    """``/<joint>/joint_state`` (one entry) to a validated sample."""
    names, positions, velocities = msg.name, msg.position, msg.velocity
    if len(names) != 1 or names[0] != joint:
        _single_name(names, joint, "joint_state")
    if len(positions) != 1 or len(velocities) != 1:
        raise BadInput(BAD_ARRAYS, f"joint_state needs one position and one velocity, got "
                                   f"{len(positions)} and {len(velocities)}")
    position, velocity = positions[0], velocities[0]
    if not (math.isfinite(position) and math.isfinite(velocity)):
        _finite((position, velocity), "joint_state")
    return JointSampleMsg(time_to_ns(msg.header.stamp), position, velocity)


def parse_joint_of_states(msg: JointState, joint: str) -> JointSampleMsg:
    """One joint's sample from a joint_state_broadcaster-style ``joint_states`` (every
    joint, in any order): ``wrong_joint`` when it does not name ``joint`` (or names it
    twice), ``bad_arrays`` when its position or velocity array does not match its names."""
    names = list(msg.name)
    if names.count(joint) != 1:
        raise BadInput(WRONG_JOINT, f"joint_states names {names}, not {joint!r} once")
    positions, velocities = msg.position, msg.velocity
    if len(positions) != len(names) or len(velocities) != len(names):
        raise BadInput(BAD_ARRAYS, f"joint_states has {len(names)} names, "
                                   f"{len(positions)} positions and {len(velocities)} "
                                   "velocities")
    index = names.index(joint)
    position, velocity = positions[index], velocities[index]
    _finite((position, velocity), "joint_states")
    return JointSampleMsg(time_to_ns(msg.header.stamp), position, velocity)


def effort_msg(stamp_ns: int, joint: str, effort: float) -> JointState:
    """``/<joint>/effort``: the effort (N m) answering the state stamped ``stamp_ns``."""
    msg = JointState()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.name = [joint]
    msg.effort = [effort]
    return msg


def parse_effort(msg: JointState, joint: str) -> tuple[int, float]:
    """``/<joint>/effort`` to ``(stamp_ns, effort)``."""
    names, efforts = msg.name, msg.effort
    if len(names) != 1 or names[0] != joint:
        _single_name(names, joint, "effort")
    if len(efforts) != 1:
        raise BadInput(BAD_ARRAYS, f"effort message needs one effort, got {len(efforts)}")
    effort = efforts[0]
    if not math.isfinite(effort):
        _finite(efforts, "effort")
    return time_to_ns(msg.header.stamp), effort


@dataclass(frozen=True)
class ArmStateMsg:
    """All joints' state in a given joint order: stamp (ns), tuples of floats."""

    stamp_ns: int
    positions: tuple[float, ...]
    velocities: tuple[float, ...]
    efforts: tuple[float, ...]


def parse_joint_states(msg: JointState, joint_names: Sequence[str]) -> ArmStateMsg:
    """``/joint_states`` (or any all-joints JointState) reordered to ``joint_names``.

    Positions and velocities are required for every joint; efforts may be empty (then
    zeros are returned).
    """
    names = list(msg.name)
    if sorted(names) != sorted(joint_names) or len(set(names)) != len(names):
        raise BadInput(WRONG_JOINT, f"joint_states names {names}, expected {list(joint_names)}")
    n = len(names)
    if len(msg.position) != n or len(msg.velocity) != n or len(msg.effort) not in (0, n):
        raise BadInput(BAD_ARRAYS, "joint_states arrays do not match its names")
    order = [names.index(name) for name in joint_names]
    efforts = msg.effort if len(msg.effort) else [0.0] * n
    positions = tuple(msg.position[i] for i in order)
    velocities = tuple(msg.velocity[i] for i in order)
    applied = tuple(efforts[i] for i in order)
    _finite(positions + velocities + applied, "joint_states")
    return ArmStateMsg(time_to_ns(msg.header.stamp), positions, velocities, applied)


def parse_joint_efforts(msg: JointState, joint_names: Sequence[str]
                        ) -> tuple[int, dict[str, float]]:
    """A JointState of efforts for some of ``joint_names`` to ``(stamp_ns, {name: N m})``.

    Used for the run-time external torque (a subset of joints is fine) and for the
    plant's ``/disturbance`` and ``/applied_effort`` outputs.
    """
    names = list(msg.name)
    if not names:
        raise BadInput(BAD_ARRAYS, "effort message names no joint")
    unknown = [n for n in names if n not in joint_names]
    if unknown or len(set(names)) != len(names):
        raise BadInput(WRONG_JOINT, f"effort message names {names}; known joints "
                                    f"{list(joint_names)}")
    if len(msg.effort) != len(names):
        raise BadInput(BAD_ARRAYS, f"{len(names)} names but {len(msg.effort)} efforts")
    values = list(msg.effort)
    _finite(values, "effort message")
    return time_to_ns(msg.header.stamp), dict(zip(names, values))


def effort_command_msg(efforts: Sequence[float]) -> Float64MultiArray:
    """``<controller>/commands``: the efforts (N m) in the controller's joint order, as a
    ``JointGroupEffortController`` takes them (``data`` only, an empty layout)."""
    return Float64MultiArray(data=[float(v) for v in efforts])


def robot_description_msg(urdf: str) -> String:
    """``robot_description``: the arm's URDF text."""
    return String(data=urdf)


def parse_effort_command(msg: Float64MultiArray, n_joints: int) -> tuple[float, ...]:
    """A ``JointGroupEffortController`` command to its ``n_joints`` efforts, N m."""
    values = tuple(msg.data)
    if len(values) != n_joints:
        raise BadInput(BAD_ARRAYS, f"effort command needs {n_joints} values, got "
                                   f"{len(values)}")
    _finite(values, "effort command")
    return values


# --- controller state -----------------------------------------------------------------

def controller_state_msg(stamp_ns: int, e: float, edot: float, out: LawOutput) -> JointState:
    """``/<joint>/controller_state`` (labelled values in ``position``)."""
    msg = JointState()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.name = list(CONTROLLER_STATE_FIELDS)
    msg.position = controller_state_values(e, edot, out)
    return msg


def controller_state_values(e: float, edot: float, out: LawOutput) -> list[float]:
    """The values of a controller state, in ``CONTROLLER_STATE_FIELDS``' order."""
    return [e, edot, out.r, out.k_i, out.k_p, out.k_d, out.k_f, out.effort,
            1.0 if out.saturated else 0.0]


def parse_controller_state(msg: JointState) -> tuple[int, dict[str, float]]:
    """``/<joint>/controller_state`` to ``(stamp_ns, {label: value})``, by label."""
    names = list(msg.name)
    if len(names) != len(msg.position):
        raise BadInput(BAD_ARRAYS, "controller_state names and values differ in length")
    return time_to_ns(msg.header.stamp), dict(zip(names, msg.position))


# --- reference trajectories ------------------------------------------------------------

def reference_msg(joint: str, stamp_ns: int, times_ns: Sequence[int],
                  samples: Sequence[ReferenceSample]) -> JointTrajectory:
    """A one-joint ``JointTrajectory``: points at absolute ``times_ns``, relative to
    ``stamp_ns`` (the time of the first point for the reference generator's windows)."""
    msg = JointTrajectory()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.joint_names = [joint]
    points = []
    for t_ns, sample in zip(times_ns, samples):
        point = JointTrajectoryPoint()
        point.positions = [sample.position]
        point.velocities = [sample.velocity]
        point.accelerations = [sample.acceleration]
        point.time_from_start = ns_to_duration(t_ns - stamp_ns)
        points.append(point)
    msg.points = points
    return msg


def _fields_of(point: JointTrajectoryPoint, index: int) -> tuple[int, int, int]:
    counts = (len(point.positions), len(point.velocities), len(point.accelerations))
    if counts[0] != 1 or counts[1] not in (0, 1) or counts[2] not in (0, 1):
        raise BadInput(BAD_ARRAYS, f"trajectory point {index} needs one position and at "
                                   f"most one velocity and acceleration, got {counts}")
    if counts[2] and not counts[1]:
        raise BadInput(BAD_ARRAYS, f"trajectory point {index} has an acceleration but no "
                                   "velocity")
    return counts


def parse_trajectory(msg: JointTrajectory, joint: str, now_ns: int = 0) -> Trajectory:
    """A one-joint ``JointTrajectory`` to a ``Trajectory`` at absolute times; the whole
    message or nothing (a bad point rejects it).

    As in joint_trajectory_controller, ``header.stamp`` 0 means "start now": the points'
    ``time_from_start`` count from ``now_ns`` (the controller's current time); any other
    stamp is the absolute time they count from. Points carry positions, optionally
    velocities, optionally accelerations, the same fields in every point
    (core/trajectory.py fills in the rest). The points are checked here, as they are
    read, against every condition of a ``Trajectory``, and only here.
    """
    _single_name(msg.joint_names, joint, "trajectory")
    if not msg.points:
        raise BadInput(BAD_ARRAYS, "trajectory has no points")
    stamp_ns = time_to_ns(msg.header.stamp)
    start_ns = now_ns if stamp_ns == 0 else stamp_ns
    fields = _fields_of(msg.points[0], 0)
    points: list[TrajectoryPoint] = []
    for index, point in enumerate(msg.points):
        if _fields_of(point, index) != fields:
            raise BadInput(BAD_ARRAYS, f"trajectory point {index} carries other fields than "
                                       "point 0; every point needs the same")
        values = (point.positions[0], *point.velocities, *point.accelerations)
        if not all(map(math.isfinite, values)):
            _finite(values, f"trajectory point {index}")
        t_ns = start_ns + duration_to_ns(point.time_from_start)
        if points and t_ns <= points[-1].time_ns:
            raise BadInput(STALE_STAMP, f"trajectory point {index} is not later than the "
                                        f"point before it")
        points.append(TrajectoryPoint(t_ns, *values))
    return Trajectory.of_checked(points)


# --- diagnostics ----------------------------------------------------------------------

def diagnostic_array_msg(stamp_ns: int, name: str, level: bytes, message: str,
                         values: Mapping[str, str]) -> DiagnosticArray:
    """One node's status as a ``diagnostic_msgs/DiagnosticArray``."""
    status = DiagnosticStatus(level=level, name=name, message=message, hardware_id=name)
    status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    array = DiagnosticArray(status=[status])
    array.header.stamp = ns_to_time(stamp_ns)
    return array


def parse_diagnostics(msg: DiagnosticArray) -> dict[str, tuple[int, str, dict[str, str]]]:
    """``/diagnostics`` to ``{status name: (level, message, {key: value})}``."""
    out = {}
    for status in msg.status:
        level = status.level if isinstance(status.level, int) else ord(status.level)
        out[status.name] = (level, status.message, {kv.key: kv.value for kv in status.values})
    return out
