"""The per-step message buffers go over the wire as freshly built messages do, and the
log-bin histogram's quantiles agree with numpy's within its bin width.

Messages are compared after a serialization round trip, not as bytes: CDR padding bytes
are not initialised by the serializer."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from rclpy.serialization import deserialize_message, serialize_message

from adaptive_joint_ctrl.core.law import LawOutput
from adaptive_joint_ctrl.interface import conversions
from adaptive_joint_ctrl.runtime.diagnostics import LogHistogram

STAMPS_NS = (0, 999_999_999, 1_000_000_000, 123_456_789_012)


def wire(msg):
    """``msg`` as a subscriber receives it."""
    return deserialize_message(serialize_message(msg), type(msg))


@pytest.mark.parametrize("stamp_ns", STAMPS_NS)
def test_joint_state_buffer_serializes_like_a_new_message(stamp_ns):
    names = ("shoulder", "elbow")
    buffer = conversions.JointStateBuffer(names)
    buffer.fill(7, (9.0, 9.0), (9.0, 9.0), (9.0, 9.0))  # refilled, not appended to
    values = ((0.5, -1.25), (2.0, 1e-9), (-30.0, 4.5))
    assert wire(buffer.fill(stamp_ns, *values)) == conversions.joint_state_msg(
        stamp_ns, names, *values)


def test_effort_only_buffer_leaves_the_other_arrays_empty():
    buffer = conversions.JointStateBuffer(("a", "b"), ("effort",))
    msg = buffer.fill(5, efforts=(1.0, 2.0))
    assert wire(msg) == conversions.joint_state_msg(5, ("a", "b"), efforts=(1.0, 2.0))
    assert len(msg.position) == 0 and len(msg.velocity) == 0


def test_effort_controller_state_and_clock_buffers_match_their_builders():
    out = LawOutput(effort=3.5, r=0.25, k_i=1.0, k_p=2.0, k_d=3.0, k_f=4.0, saturated=True)
    pairs = [
        (conversions.EffortBuffer("elbow").effort(42, -7.5),
         conversions.effort_msg(42, "elbow", -7.5)),
        (conversions.ControllerStateBuffer().state(42, 0.1, -0.2, out),
         conversions.controller_state_msg(42, 0.1, -0.2, out)),
        (conversions.ClockBuffer().clock(1_500_000_000), conversions.clock_msg(1_500_000_000)),
    ]
    for filled, built in pairs:
        assert wire(filled) == built


def test_buffer_refuses_a_wrong_length_and_an_unknown_field():
    buffer = conversions.JointStateBuffer(("a", "b"))
    with pytest.raises(ValueError, match="position needs 2 values"):
        buffer.fill(0, (1.0,), (1.0, 2.0), (1.0, 2.0))
    with pytest.raises(ValueError, match="no array fields"):
        conversions.JointStateBuffer(("a",), ("acceleration",))


def test_histogram_quantiles_within_the_bin_width_of_numpy():
    rng = np.random.default_rng(3)
    samples = np.concatenate([rng.lognormal(13.0, 0.4, 20000), rng.uniform(1e6, 5e6, 300)])
    histogram = LogHistogram(relative_width=0.02)
    for value in samples:
        histogram.add(float(value))
    for fraction in (0.01, 0.5, 0.9, 0.99, 0.999):
        assert_allclose(histogram.quantile(fraction), np.quantile(samples, fraction),
                        rtol=0.02)
    assert histogram.count == samples.size
    assert histogram.max == samples.max() and histogram.min == samples.min()
    assert histogram.quantile(1.0) == samples.max()


def test_histogram_empty_small_values_and_reset():
    histogram = LogHistogram()
    assert math.isnan(histogram.quantile(0.5))
    for value in (0.0, 0.5, 3.0):
        histogram.add(value)
    assert histogram.min == 0.0 and histogram.quantile(0.0) == 0.0
    assert histogram.quantile(1.0) == 3.0
    histogram.reset()
    assert histogram.count == 0 and math.isnan(histogram.quantile(0.99))
    with pytest.raises(ValueError):
        LogHistogram(relative_width=0.0)
