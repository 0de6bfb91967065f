"""The CDR codec of the per-step topics: their messages written and read as bytes.

A per-step publisher hands ``Publisher.publish`` the bytes of its sample, and a per-step
subscription is raw: rclpy's conversion of a message object costs more than the rest of
the wire (docs/performance.md). Each ``*Buffer`` compiles its message's fixed shape
(names, lengths, alignment) into one ``struct.Struct`` and writes a sample in one
``pack``; each ``*Reader`` takes a sample of its one expected shape in one ``unpack``,
into tuples with the fields the parsers of ``conversions`` read. A sample of any other
shape or encoding goes to rclpy's ``deserialize_message`` and reaches the same parsers as
a message, so their verdicts do not depend on the path a sample took.

Layouts are little-endian plain CDR (XCDR1), the alignment counted from after the 4-byte
encapsulation header, as Fast DDS writes them; every string is written with an empty
``frame_id``.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from math import isfinite
from operator import itemgetter
from typing import Any, NamedTuple

from rclpy.serialization import deserialize_message

from adaptive_joint_ctrl.core.law import LawOutput
from adaptive_joint_ctrl.core.reference import ReferenceSample
from adaptive_joint_ctrl.core.trajectory import Trajectory, TrajectoryPoint
from adaptive_joint_ctrl.interface.conversions import (
    CONTROLLER_STATE_FIELDS,
    JOINT_STATE_ARRAYS,
    MALFORMED,
    NS_PER_S,
    OVERSIZED,
    BadInput,
    Clock,
    JointSampleMsg,
    JointState,
    JointTrajectory,
    controller_state_values,
    parse_effort,
    parse_single_joint_state,
    parse_trajectory,
    reference_msg,
    time_to_ns,
)

__all__ = ["ClockBuffer", "clock_ns", "ControllerStateBuffer", "EffortBuffer",
           "JointSampleReader", "JointStateBuffer", "JointStateReader", "ReferenceChunkBuffer",
           "ReferenceChunkReader", "deserialize"]

# The XCDR1 encapsulation header of a little-endian plain CDR sample, and of a big-endian
# one, which rclpy's deserializer reads too.
_CDR_LE = b"\x00\x01"
_CDR_BE = b"\x00\x00"
# The longest joint name or frame_id, in serialized bytes, a state reader takes: a larger
# sample is refused before it is decoded, so a flood of large or malformed messages on a
# state topic costs a length check each, not a decoding.
MAX_NAME_BYTES = 256
_LENGTH = struct.Struct("<I")


def deserialize(data: bytes, msg_type: type) -> Any:
    """rclpy's ``deserialize_message(data, msg_type)``; ``BadInput`` (``malformed``) for
    bytes that are no such message."""
    try:
        return deserialize_message(data, msg_type)
    except Exception as error:  # noqa: BLE001 - rclpy raises bare exceptions here
        package = msg_type.__module__.split(".")[0]
        raise BadInput(MALFORMED, f"{len(data)} bytes that are no {package}/"
                                  f"{msg_type.__name__} ({error})") from None


class _CdrLayout:
    """The layout of one message of a fixed shape, as one ``struct.Struct``: constants
    (strings, sequence lengths) are written once into the argument list and the variable
    fields are slots in it, so a sample is one ``pack``."""

    def __init__(self) -> None:
        self._format = ["<4s"]
        self.args: list[Any] = [_CDR_LE + b"\x00\x00"]
        self._offset = 0

    def _field(self, code: str, size: int, value: Any) -> int:
        pad = -self._offset & (size - 1)
        if pad:
            self._format.append(f"{pad}x")
        self._format.append(code)
        self._offset += pad + size
        self.args.append(value)
        return len(self.args) - 1

    def int32(self, value: int = 0) -> int:
        return self._field("i", 4, value)

    def uint32(self, value: int = 0) -> int:
        return self._field("I", 4, value)

    def float64(self, value: float = 0.0) -> int:
        return self._field("d", 8, value)

    def string(self, text: str) -> None:
        if "\x00" in text:
            raise ValueError(f"{text!r}: a ROS string cannot hold a NUL character")
        encoded = text.encode() + b"\x00"
        self.uint32(len(encoded))
        self._format.append(f"{len(encoded)}s")
        self._offset += len(encoded)
        self.args.append(encoded)

    def strings(self, texts: Sequence[str]) -> None:
        self.uint32(len(texts))
        for text in texts:
            self.string(text)

    def float64s(self, count: int) -> list[int]:
        """A ``float64[]`` of ``count`` values: their slots."""
        self.uint32(count)
        return [self.float64() for _ in range(count)]

    def stamp(self) -> tuple[int, int]:
        """A ``builtin_interfaces/Time`` or ``Duration``: the slots of sec, nanosec."""
        return self.int32(), self.uint32()

    def compile(self) -> struct.Struct:
        return struct.Struct("".join(self._format))

    def constants(self, variable: Sequence[int]) -> tuple[Callable[[Sequence[Any]], Any], Any]:
        """For a reader: the getter of every slot but ``variable`` from an unpacked
        sample, and what it gives on this layout's own (a sample of this shape)."""
        skip = set(variable)
        getter = itemgetter(*(i for i in range(len(self.args)) if i not in skip))
        return getter, getter(self.args)


class _Stamp(NamedTuple):
    sec: int
    nanosec: int


class _Header(NamedTuple):
    stamp: _Stamp


# --- joint states -----------------------------------------------------------------------

def _joint_state_layout(names: Sequence[str], fields: tuple[str, ...]
                        ) -> tuple[_CdrLayout, tuple[int, int], list[list[int]]]:
    """A ``JointState``'s layout: the layout, the stamp's slots and those of position,
    velocity and effort (empty for a field not carried)."""
    unknown = set(fields) - set(JOINT_STATE_ARRAYS)
    if unknown:
        raise ValueError(f"JointState has no array fields {sorted(unknown)}")
    layout = _CdrLayout()
    stamp = layout.stamp()
    layout.string("")
    layout.strings(names)
    arrays = [layout.float64s(len(names) if field in fields else 0)
              for field in JOINT_STATE_ARRAYS]
    return layout, stamp, arrays


class JointStateBuffer:
    """The serialized ``sensor_msgs/JointState`` of a per-step publisher, with fixed names.

    ``fill`` writes the sample in one ``struct.pack`` and returns the bytes, which
    ``Publisher.publish`` sends as they are.

    Parameters
    ----------
    names : sequence of str
        Joint names (or labels), fixed for the buffer's life.
    fields : tuple of str
        Which of ``position``, ``velocity``, ``effort`` the message carries, each of
        length ``len(names)``; the others stay empty.
    """

    def __init__(self, names: Sequence[str],
                 fields: tuple[str, ...] = JOINT_STATE_ARRAYS) -> None:
        layout, stamp, arrays = _joint_state_layout(names, fields)
        self._lengths = tuple(len(slots) for slots in arrays)
        # The constants before, between and after the stamp and the three arrays, whose
        # values are consecutive: fill passes all of them to one pack, with no loop.
        constants, cursor = [], 0
        for group in (stamp, *arrays):
            constants.append(tuple(layout.args[cursor:group[0]]) if group else ())
            cursor = group[-1] + 1 if group else cursor
        constants.append(tuple(layout.args[cursor:]))
        self._constants = tuple(constants)
        self._pack = layout.compile().pack
        self._data = self._pack(*layout.args)

    def fill(self, stamp_ns: int, positions: Sequence[float] = (),
             velocities: Sequence[float] = (), efforts: Sequence[float] = ()) -> bytes:
        """The serialized message stamped ``stamp_ns`` with the given arrays (rad, rad/s,
        N m): one value per name for a field the buffer carries, none for the others."""
        if (len(positions), len(velocities), len(efforts)) != self._lengths:
            self._refuse((positions, velocities, efforts))
        before, after_stamp, after_position, after_velocity, after_effort = self._constants
        self._data = self._pack(*before, *divmod(stamp_ns, NS_PER_S), *after_stamp,
                                *positions, *after_position, *velocities, *after_velocity,
                                *efforts, *after_effort)
        return self._data

    def _refuse(self, given: tuple[Sequence[float], ...]) -> None:
        for field, values, length in zip(JOINT_STATE_ARRAYS, given, self._lengths):
            if len(values) != length:
                raise ValueError(f"{field} needs {length} values, got {len(values)}")

    @property
    def message(self) -> bytes:
        """The message as last filled, to publish again unchanged (a repeated answer)."""
        return self._data


class EffortBuffer(JointStateBuffer):
    """The serialized ``/<joint>/effort`` message of one joint (``conversions.effort_msg``)."""

    def __init__(self, joint: str) -> None:
        super().__init__((joint,), ("effort",))

    def effort(self, stamp_ns: int, effort: float) -> bytes:
        return self.fill(stamp_ns, efforts=(effort,))


class ControllerStateBuffer(JointStateBuffer):
    """The serialized controller state message (``conversions.controller_state_msg``)."""

    def __init__(self) -> None:
        super().__init__(CONTROLLER_STATE_FIELDS, ("position",))

    def state(self, stamp_ns: int, e: float, edot: float, out: LawOutput) -> bytes:
        return self.fill(stamp_ns, positions=controller_state_values(e, edot, out))


_CLOCK = struct.Struct("<4siI")


class ClockBuffer:
    """The serialized ``/clock`` message of a sim-time publisher."""

    def clock(self, ns: int) -> bytes:
        return _CLOCK.pack(_CDR_LE + b"\x00\x00", *divmod(ns, NS_PER_S))


def clock_ns(data: bytes) -> int:
    """A serialized ``rosgraph_msgs/Clock`` (as a raw subscription takes it) to ns: the
    shape ``ClockBuffer`` writes in one ``unpack``, anything else through rclpy
    (``deserialize``). A controller reads the plant's clock on nearly every state."""
    if len(data) == _CLOCK.size and data[:2] == _CDR_LE:
        _, sec, nanosec = _CLOCK.unpack(data)
        return sec * NS_PER_S + nanosec
    return time_to_ns(deserialize(data, Clock).clock)


class SerializedJointState(NamedTuple):
    """A ``sensor_msgs/JointState`` read from its serialized form, with the fields the
    parsers read (``header.stamp``, ``name``, ``position``, ``velocity``, ``effort``):
    every parser of a ``JointState`` takes it as it takes the message."""

    header: _Header
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


class JointStateReader:
    """Reads a serialized ``sensor_msgs/JointState`` of one shape (``names``, the arrays
    of ``fields``, an empty ``frame_id``: what ``JointStateBuffer`` writes) in one
    ``struct.unpack``. A sample of any other shape or encoding is rclpy's message
    (``deserialize``); bytes that are no ``JointState`` raise ``BadInput`` (``malformed``).
    """

    def __init__(self, names: Sequence[str],
                 fields: tuple[str, ...] = JOINT_STATE_ARRAYS) -> None:
        layout, stamp, arrays = _joint_state_layout(names, fields)
        self._struct = layout.compile()
        self._constants, self._expected = layout.constants(
            [*stamp, *(slot for slots in arrays for slot in slots)])
        self._stamp = itemgetter(*stamp)
        # Each array's values are consecutive in the unpacked tuple.
        self._arrays = [slice(slots[0], slots[-1] + 1) if slots else slice(0, 0)
                        for slots in arrays]
        self._names = tuple(names)
        # A header with its frame_id, each name, and three arrays of one double per joint
        # (lengths and alignment included), every string at its longest.
        self.max_bytes = 64 + MAX_NAME_BYTES + len(self._names) * (MAX_NAME_BYTES + 48)

    def _own(self, data: bytes) -> tuple | None:
        """``data`` unpacked when it has the reader's own shape, else None."""
        if len(data) == self._struct.size:
            values = self._struct.unpack(data)
            if self._constants(values) == self._expected:
                return values
        return None

    def _stamp_ns(self, values: tuple) -> int:
        sec, nanosec = self._stamp(values)
        return sec * NS_PER_S + nanosec

    def read(self, data: bytes) -> SerializedJointState | JointState:
        """``data`` as the parsers take it: a ``SerializedJointState`` for the reader's
        own shape, else rclpy's ``JointState``. Refused before any decoding: more than
        ``max_bytes`` (``oversized``), no CDR encapsulation (``malformed``)."""
        values = self._own(data)
        if values is not None:
            position, velocity, effort = self._arrays
            return SerializedJointState(_Header(_Stamp(*self._stamp(values))),
                                        self._names, values[position],
                                        values[velocity], values[effort])
        size = len(data)
        if size > self.max_bytes:
            raise BadInput(OVERSIZED, f"{size} bytes, more than a JointState of "
                                      f"{len(self._names)} joints takes ({self.max_bytes})")
        if size < 4 or data[:2] not in (_CDR_LE, _CDR_BE):
            raise BadInput(MALFORMED, f"{size} bytes without a CDR encapsulation")
        return deserialize(data, JointState)


class JointSampleReader(JointStateReader):
    """Reads one joint's per-step ``JointState`` as ``JointStateBuffer`` writes it: its state
    (``sample``) or, with ``fields=("effort",)``, its effort (``effort``). The reader's own
    shape already names the joint and sizes every array, so of such a sample only the
    values are checked (finite); any other sample, and a non-finite value, goes through the
    parser of ``conversions``, whose verdict it gets."""

    def __init__(self, joint: str, fields: tuple[str, ...] = JOINT_STATE_ARRAYS) -> None:
        super().__init__((joint,), fields)
        self.joint = joint
        self._position, self._velocity, self._effort = (a.start for a in self._arrays)

    def sample(self, data: bytes) -> JointSampleMsg:
        """The state of ``data``; ``BadInput`` as ``parse_single_joint_state`` refuses."""
        values = self._own(data)
        if values is not None:
            position, velocity = values[self._position], values[self._velocity]
            if isfinite(position) and isfinite(velocity):
                return JointSampleMsg(self._stamp_ns(values), position, velocity)
        return parse_single_joint_state(self.read(data), self.joint)

    def effort(self, data: bytes) -> tuple[int, float]:
        """The stamp (ns) and effort (N m) of ``data``; ``BadInput`` as ``parse_effort``."""
        values = self._own(data)
        if values is not None and isfinite(values[self._effort]):
            return self._stamp_ns(values), values[self._effort]
        return parse_effort(self.read(data), self.joint)


# --- reference chunks -------------------------------------------------------------------

def _chunk_layout(joint: str, n_points: int
                  ) -> tuple[_CdrLayout, tuple[int, int], list[tuple[int, ...]]]:
    """A reference chunk's layout (``conversions.reference_msg``'s shape): the layout, the
    stamp's slots and, per point, the slots of position, velocity, acceleration, and
    time_from_start's sec and nanosec."""
    layout = _CdrLayout()
    stamp = layout.stamp()
    layout.string("")
    layout.strings((joint,))
    layout.uint32(n_points)
    points = []
    for _ in range(n_points):
        values = [*layout.float64s(1), *layout.float64s(1), *layout.float64s(1)]
        layout.float64s(0)  # effort
        points.append((*values, *layout.stamp()))
    return layout, stamp, points


class ReferenceChunkBuffer:
    """The serialized one-joint ``JointTrajectory`` of ``n_points`` points with positions,
    velocities and accelerations: the reference generator's chunk, written in one
    ``struct.pack`` like ``JointStateBuffer``."""

    def __init__(self, joint: str, n_points: int) -> None:
        self._joint = joint
        layout, self._stamp_slots, self._points = _chunk_layout(joint, n_points)
        self._args = layout.args
        self._struct = layout.compile()

    def fill(self, stamp_ns: int, times_ns: Sequence[int],
             samples: Sequence[ReferenceSample]) -> bytes | JointTrajectory:
        """``reference_msg(joint, stamp_ns, times_ns, samples)`` serialized, when the
        number of points is the buffer's own (else that message)."""
        if len(times_ns) != len(self._points) or len(samples) != len(self._points):
            return reference_msg(self._joint, stamp_ns, times_ns, samples)
        args = self._args
        sec_slot, nanosec_slot = self._stamp_slots
        args[sec_slot], args[nanosec_slot] = divmod(stamp_ns, NS_PER_S)
        for (position, velocity, acceleration, sec, nanosec), t_ns, sample in zip(
                self._points, times_ns, samples):
            args[position], args[velocity], args[acceleration] = sample
            args[sec], args[nanosec] = divmod(t_ns - stamp_ns, NS_PER_S)
        return self._struct.pack(*args)


class SerializedTrajectoryPoint(NamedTuple):
    """A ``trajectory_msgs/JointTrajectoryPoint`` read from its serialized form."""

    positions: tuple[float, ...]
    velocities: tuple[float, ...]
    accelerations: tuple[float, ...]
    effort: tuple[float, ...]
    time_from_start: _Stamp


class SerializedTrajectory(NamedTuple):
    """A ``trajectory_msgs/JointTrajectory`` read from its serialized form, with the
    fields ``conversions.parse_trajectory`` reads."""

    header: _Header
    joint_names: tuple[str, ...]
    points: tuple[SerializedTrajectoryPoint, ...]


class ReferenceChunkReader:
    """Reads a serialized reference chunk of ``joint`` (the shape ``ReferenceChunkBuffer``
    writes, of any number of points up to ``max_points``) in one ``struct.unpack``; any
    other sample is rclpy's message, as ``JointStateReader``'s.

    The layout of each number of points is compiled when first seen, for the first
    ``max_shapes`` numbers only: a stream has a few (its chunk, and shorter first and last
    ones), and a writer of every length must not grow the cache without bound.
    """

    def __init__(self, joint: str, max_points: int = 1000, max_shapes: int = 8) -> None:
        self._joint = joint
        self._names = (joint,)
        self._max_points = max_points
        self._max_shapes = max_shapes
        # Where the number of points sits: after the stamp, frame_id "" and the name.
        self._count_offset = _chunk_layout(joint, 0)[0].compile().size - 4
        self._shapes: dict[int, tuple[struct.Struct, Callable, tuple, tuple, list]] = {}

    def _shape(self, n_points: int) -> tuple[struct.Struct, Callable, tuple, tuple, list]:
        layout, stamp, points = _chunk_layout(self._joint, n_points)
        constants, expected = layout.constants(
            [*stamp, *(slot for point in points for slot in point)])
        shape = (layout.compile(), constants, expected, stamp, points)
        self._shapes[n_points] = shape
        return shape

    def _own(self, data: bytes) -> tuple[tuple, tuple, list] | None:
        """A chunk of the reader's shape unpacked, with its stamp's and points' slots."""
        if len(data) > self._count_offset + 4 and data[:2] == _CDR_LE:
            (n_points,) = _LENGTH.unpack_from(data, self._count_offset)
            shape = self._shapes.get(n_points)
            if (shape is None and 0 < n_points <= self._max_points
                    and len(self._shapes) < self._max_shapes):
                shape = self._shape(n_points)
            if shape is not None and len(data) == shape[0].size:
                layout, constants, expected, stamp, points = shape
                values = layout.unpack(data)
                if constants(values) == expected:
                    return values, stamp, points
        return None

    def read(self, data: bytes) -> SerializedTrajectory | JointTrajectory:
        """``data`` as ``parse_trajectory`` takes it: a ``SerializedTrajectory`` for a
        chunk of the reader's shape, else rclpy's ``JointTrajectory`` (``BadInput``
        ``malformed`` for bytes that are none)."""
        own = self._own(data)
        if own is None:
            return deserialize(data, JointTrajectory)
        values, (sec, nanosec), points = own
        return SerializedTrajectory(_Header(_Stamp(values[sec], values[nanosec])),
                                    self._names, _chunk_points(values, points))

    def trajectory(self, data: bytes, now_ns: int = 0) -> Trajectory:
        """``parse_trajectory(self.read(data), joint, now_ns)``. A chunk of the reader's
        shape names the joint and carries full points, so only its values (finite) and
        times (increasing) are checked, each point once; any other sample, and a chunk
        that fails either check, goes through the parser, whose verdict it gets."""
        own = self._own(data)
        if own is not None:
            values, (sec, nanosec), slots = own
            stamp_ns = values[sec] * NS_PER_S + values[nanosec]
            start_ns = now_ns if stamp_ns == 0 else stamp_ns
            points: list[TrajectoryPoint] = []
            for p, v, a, s, n in slots:
                t_ns = start_ns + values[s] * NS_PER_S + values[n]
                if points and t_ns <= points[-1].time_ns:
                    break
                if not (isfinite(values[p]) and isfinite(values[v]) and isfinite(values[a])):
                    break
                points.append(TrajectoryPoint(t_ns, values[p], values[v], values[a]))
            else:
                return Trajectory.of_checked(points)
        return parse_trajectory(self.read(data), self._joint, now_ns)


def _chunk_points(values: tuple, points: list[tuple[int, ...]]
                  ) -> tuple[SerializedTrajectoryPoint, ...]:
    """A chunk's points from its unpacked sample, at ``_chunk_layout``'s slots."""
    return tuple(SerializedTrajectoryPoint(values[p:p + 1], values[v:v + 1], values[a:a + 1],
                                           (), _Stamp(values[s], values[n]))
                 for p, v, a, s, n in points)
