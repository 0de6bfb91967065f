"""The per-step inputs read from their serialized form (``cdr``'s readers: one unpack for
their own shape, rclpy for any other) against rclpy's own ``deserialize_message``, the
independent answer: over random messages the same fields, and the same verdict of every
parser."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message

from adaptive_joint_ctrl.interface import cdr, conversions
from adaptive_joint_ctrl.interface.conversions import (
    BadInput,
    JointState,
    JointTrajectory,
    JointTrajectoryPoint,
)

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
arrays = st.lists(floats, max_size=4)
names = st.lists(st.text(max_size=12), max_size=4)


def joint_state(sec: int, nanosec: int, frame_id: str, name: list[str], position: list[float],
                velocity: list[float], effort: list[float]) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.header.frame_id = frame_id
    msg.name, msg.position, msg.velocity, msg.effort = name, position, velocity, effort
    return msg


def trajectory(sec: int, nanosec: int, frame_id: str, joint_names: list[str],
               point_values: list[tuple]) -> JointTrajectory:
    """A ``JointTrajectory`` of ``(positions, velocities, accelerations, effort, sec,
    nanosec)`` points."""
    msg = JointTrajectory()
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.header.frame_id, msg.joint_names = frame_id, joint_names
    for positions, velocities, accelerations, effort, p_sec, p_nanosec in point_values:
        point = JointTrajectoryPoint(positions=positions, velocities=velocities,
                                     accelerations=accelerations, effort=effort)
        point.time_from_start.sec, point.time_from_start.nanosec = p_sec, p_nanosec
        msg.points.append(point)
    return msg


def same_floats(a, b) -> bool:
    return len(a) == len(b) and all(x == y or (math.isnan(x) and math.isnan(y))
                                    for x, y in zip(a, b))


def assert_same_stamp(ours, theirs) -> None:
    assert (ours.sec, ours.nanosec) == (theirs.sec, theirs.nanosec)


def verdict(parse, msg, joint):
    try:
        return parse(msg, joint)
    except BadInput as error:
        return error.kind, str(error)


READERS = {"state": cdr.JointStateReader(("shoulder",)),
           "effort": cdr.JointStateReader(("shoulder",), ("effort",))}
# The lengths of position, velocity and effort of each reader's own shape.
OWN_LENGTHS = {"state": (1, 1, 1), "effort": (0, 0, 1)}


def assert_same_joint_state(ours, theirs) -> None:
    assert_same_stamp(ours.header.stamp, theirs.header.stamp)
    assert list(ours.name) == list(theirs.name)
    for field in ("position", "velocity", "effort"):
        assert same_floats(getattr(ours, field), getattr(theirs, field)), field


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(sorted(READERS)), st.integers(-2**31, 2**31 - 1),
       st.integers(0, 2**32 - 1), st.text(max_size=9), names, arrays, arrays, arrays)
def test_every_field_as_rclpy_reads_it(reader, sec, nanosec, frame_id, name, position,
                                       velocity, effort):
    data = serialize_message(joint_state(sec, nanosec, frame_id, name, position, velocity,
                                         effort))
    assert_same_joint_state(READERS[reader].read(data), deserialize_message(data, JointState))


@settings(max_examples=200, deadline=None)
@given(st.sampled_from([["shoulder"], ["elbow"], [], ["shoulder", "elbow"]]),
       st.lists(floats, max_size=2), st.lists(floats, max_size=2), st.lists(floats, max_size=2))
def test_the_parsers_give_the_same_sample_or_the_same_refusal(name, position, velocity,
                                                              effort):
    data = serialize_message(joint_state(1, 5, "", name, position, velocity, effort))
    theirs = deserialize_message(data, JointState)
    for reader in READERS.values():
        ours = reader.read(data)
        for parse in (conversions.parse_single_joint_state, conversions.parse_effort):
            a, b = verdict(parse, ours, "shoulder"), verdict(parse, theirs, "shoulder")
            assert a == b or (str(a) == str(b)), (parse.__name__, a, b)


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(sorted(READERS)), st.integers(-2**31, 2**31 - 1),
       st.integers(0, 2**32 - 1), st.sampled_from(["", "f"]),
       st.sampled_from([["shoulder"], ["elbow"], ["shoulde"], [], ["shoulder", "elbow"]]),
       st.lists(floats, max_size=2), st.lists(floats, max_size=2), st.lists(floats, max_size=2))
def test_a_shape_reader_gives_what_rclpy_gives(reader, sec, nanosec, frame_id, name,
                                               position, velocity, effort):
    """The one-unpack reader of one shape, on samples of that shape (rclpy's own
    serializer's, padding uninitialised) and of every nearby other: its own shape in one
    unpack, the others through rclpy, and either way the same fields and the same
    parsers' verdicts as rclpy's ``deserialize_message``, the independent answer."""
    data = serialize_message(joint_state(sec, nanosec, frame_id, name, position, velocity,
                                         effort))
    ours, theirs = READERS[reader].read(data), deserialize_message(data, JointState)
    own = (frame_id == "" and name == ["shoulder"]
           and (len(position), len(velocity), len(effort)) == OWN_LENGTHS[reader])
    # Only its own shape in one unpack (rclpy's serializer may leave bytes after a sample
    # of that shape, which then goes through rclpy).
    assert own or not isinstance(ours, cdr.SerializedJointState)
    assert_same_joint_state(ours, theirs)
    for parse in (conversions.parse_single_joint_state, conversions.parse_effort):
        a, b = verdict(parse, ours, "shoulder"), verdict(parse, theirs, "shoulder")
        assert a == b or (str(a) == str(b)), (parse.__name__, a, b)


SAMPLE_READERS = {"state": cdr.JointSampleReader("shoulder"),
                  "effort": cdr.JointSampleReader("shoulder", ("effort",))}


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(sorted(READERS)), st.integers(-2**31, 2**31 - 1),
       st.integers(0, 2**32 - 1), st.sampled_from(["", "f"]),
       st.sampled_from([["shoulder"], ["elbow"], ["shoulde"], [], ["shoulder", "elbow"]]),
       st.lists(floats, max_size=2), st.lists(floats, max_size=2), st.lists(floats, max_size=2))
def test_a_sample_reader_gives_the_parser_s_verdict(reader, sec, nanosec, frame_id, name,
                                                    position, velocity, effort):
    """The readers that check only the values of their own shape: on that shape (NaN and
    infinities included) and every nearby other, the sample or the refusal that the
    parser gives on rclpy's ``deserialize_message``."""
    data = serialize_message(joint_state(sec, nanosec, frame_id, name, position, velocity,
                                         effort))
    theirs = deserialize_message(data, JointState)
    if reader == "state":
        ours = verdict(lambda d, _: SAMPLE_READERS[reader].sample(d), data, "shoulder")
        expected = verdict(conversions.parse_single_joint_state, theirs, "shoulder")
    else:
        ours = verdict(lambda d, _: SAMPLE_READERS[reader].effort(d), data, "shoulder")
        expected = verdict(conversions.parse_effort, theirs, "shoulder")
    assert ours == expected or str(ours) == str(expected), (ours, expected)


def test_a_shape_reader_takes_its_own_shape_in_one_unpack_and_refuses_garbage(monkeypatch):
    state = cdr.JointStateBuffer(("shoulder",)).fill(7, (0.5,), (-0.25,), (1.0,))
    effort = cdr.EffortBuffer("shoulder").effort(2**40, -3.0)
    for reader, data in (("state", state), ("effort", effort)):
        with monkeypatch.context() as patched:  # the fast path, not the fallback
            patched.setattr(cdr, "deserialize", None)
            ours = READERS[reader].read(data)
        assert isinstance(ours, cdr.SerializedJointState)
        assert_same_joint_state(ours, deserialize_message(data, JointState))
    with pytest.raises(BadInput) as refused:
        READERS["state"].read(b"\x00\x01\x00\x00" + b"\xff" * (len(state) - 4))
    assert refused.value.kind == conversions.MALFORMED


def test_the_buffers_messages_read_back():
    state = cdr.JointStateBuffer(("shoulder",)).fill(3_000_001, (0.5,), (-0.25,), (7.0,))
    sample = conversions.parse_single_joint_state(READERS["state"].read(state), "shoulder")
    assert sample == (3_000_001, 0.5, -0.25)
    effort = cdr.EffortBuffer("elbow").effort(4_000_000, -1.5)
    assert conversions.parse_effort(cdr.JointStateReader(("elbow",), ("effort",)).read(
        effort), "elbow") == (4_000_000, -1.5)


@pytest.mark.parametrize("reader", sorted(READERS))
@pytest.mark.parametrize("cut", [5, 12, 20, 40, 83])
def test_a_truncated_sample_is_refused_as_malformed(reader, cut):
    data = serialize_message(joint_state(0, 1, "", ["shoulder"], [0.5], [0.1], [2.0]))
    with pytest.raises(BadInput) as refused:
        READERS[reader].read(data[:cut])
    assert refused.value.kind == conversions.MALFORMED


points = st.lists(st.tuples(arrays, arrays, arrays, arrays, st.integers(-2**31, 2**31 - 1),
                            st.integers(0, 2**32 - 1)), max_size=4)


def assert_same_trajectory(ours, theirs) -> None:
    assert_same_stamp(ours.header.stamp, theirs.header.stamp)
    assert list(ours.joint_names) == list(theirs.joint_names)
    assert len(ours.points) == len(theirs.points)
    for a, b in zip(ours.points, theirs.points):
        for field in ("positions", "velocities", "accelerations", "effort"):
            assert same_floats(getattr(a, field), getattr(b, field)), field
        assert_same_stamp(a.time_from_start, b.time_from_start)


@settings(max_examples=200, deadline=None)
@given(st.integers(-2**31, 2**31 - 1), st.integers(0, 2**32 - 1), st.text(max_size=9), names,
       points)
def test_every_trajectory_field_as_rclpy_reads_it(sec, nanosec, frame_id, joint_names,
                                                  point_values):
    data = serialize_message(trajectory(sec, nanosec, frame_id, joint_names, point_values))
    assert_same_trajectory(cdr.ReferenceChunkReader("shoulder").read(data),
                           deserialize_message(data, JointTrajectory))


def test_a_reference_chunk_parses_to_the_same_trajectory():
    from adaptive_joint_ctrl.core.reference import CycloidReference

    source = CycloidReference(-1.5707963267948966, 0.0, 1.0)
    times = [k * 1_000_000 for k in range(20)]
    chunk = cdr.ReferenceChunkBuffer("shoulder", 20).fill(
        0, times, [source.sample(t / 1e9) for t in times])
    data = chunk
    ours = conversions.parse_trajectory(cdr.ReferenceChunkReader("shoulder").read(
        data), "shoulder", 5)
    theirs = conversions.parse_trajectory(deserialize_message(data, JointTrajectory),
                                          "shoulder", 5)
    assert ours.points == theirs.points


one = st.lists(floats, min_size=1, max_size=1)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(0, 10**9 - 1), st.sampled_from(["", "x"]),
       st.sampled_from([["shoulder"], ["elbow"], ["shoulder", "elbow"]]),
       st.lists(st.tuples(one, st.one_of(one, arrays), one, st.sampled_from([[], [1.0]]),
                          st.integers(0, 2**31 - 1), st.integers(0, 10**9 - 1)),
                min_size=0, max_size=25))
def test_the_chunk_reader_gives_what_rclpy_gives(sec, nanosec, frame_id, joint_names,
                                                 point_values):
    """The one-unpack chunk reader on chunks of its shape and of nearby others (a second
    name, an effort, a missing velocity): its own shape in one unpack, the others through
    rclpy, and either way the same fields as rclpy's ``deserialize_message`` and the same
    trajectory, or the same refusal, from ``parse_trajectory``."""
    data = serialize_message(trajectory(sec, nanosec, frame_id, joint_names, point_values))
    ours, theirs = cdr.ReferenceChunkReader("shoulder").read(data), deserialize_message(
        data, JointTrajectory)
    own = (frame_id == "" and joint_names == ["shoulder"] and point_values != []
           and all((len(p), len(v), len(a), len(e)) == (1, 1, 1, 0)
                   for p, v, a, e, _, _ in point_values))
    assert own or not isinstance(ours, cdr.SerializedTrajectory)  # as for JointState
    assert_same_trajectory(ours, theirs)

    def parsed(trajectory):
        try:
            return repr(conversions.parse_trajectory(trajectory, "shoulder", 5).points)
        except BadInput as error:
            return error.kind, str(error)
    assert parsed(ours) == parsed(theirs)
    # The reader's own trajectory, built with one check of each point: the same again.
    try:
        direct = repr(cdr.ReferenceChunkReader("shoulder").trajectory(data, 5).points)
    except BadInput as error:
        direct = error.kind, str(error)
    assert direct == parsed(theirs)


def test_the_chunk_reader_keeps_a_bounded_number_of_shapes():
    from adaptive_joint_ctrl.core.reference import ReferenceSample

    reader = cdr.ReferenceChunkReader("shoulder", max_shapes=3)
    for n_points in range(1, 30):
        times = [k * 1_000_000 for k in range(n_points)]
        data = cdr.ReferenceChunkBuffer("shoulder", n_points).fill(
            0, times, [ReferenceSample(0.5, 0.0, 0.0)] * n_points)
        ours = reader.read(data)
        assert isinstance(ours, cdr.SerializedTrajectory) == (n_points <= 3)
        assert_same_trajectory(ours, deserialize_message(data, JointTrajectory))
    assert len(reader._shapes) == 3


def test_a_truncated_chunk_is_refused_as_malformed():
    from adaptive_joint_ctrl.core.reference import ReferenceSample

    chunk = conversions.reference_msg("shoulder", 0, [0, 1_000_000],
                                      [ReferenceSample(0.0, 0.0, 0.0)] * 2)
    data = serialize_message(chunk)
    with pytest.raises(BadInput) as refused:
        cdr.ReferenceChunkReader("shoulder").read(data[:len(data) // 2])
    assert refused.value.kind == conversions.MALFORMED
