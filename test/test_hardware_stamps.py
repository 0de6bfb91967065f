"""The rule a controller steps a hardware ``/joint_states`` by (runtime/hardware_stamps.py):
nominal dt within the jitter tolerance, measured when late, one period over a gap; the
lead of a stamp against the stream's own stamps; a slower broadcaster found."""

from __future__ import annotations

from typing import NamedTuple

import pytest

from adaptive_joint_ctrl.runtime import answer_sequencer as seq
from adaptive_joint_ctrl.runtime.hardware_stamps import (
    EARLY,
    HardwareSequencer,
    SlowStreamProbe,
    StreamLead,
)

P = 2_000_000  # 2 ms


class Sample(NamedTuple):
    stamp_ns: int


def never() -> bool:
    return False


def test_the_verdicts_by_interval():
    stamps = HardwareSequencer(P, 0.25)
    assert stamps.classify(5 * P + 17, never) == seq.ANSWER
    stamps.answered(0)
    cases = {P: seq.ANSWER, int(0.76 * P): seq.ANSWER, int(1.24 * P): seq.ANSWER,
             int(0.74 * P): EARLY, int(1.3 * P): seq.LATE, int(1.74 * P): seq.LATE,
             int(1.76 * P): seq.GAP, 5 * P + 3: seq.GAP, 0: seq.REPEAT, -1: seq.STALE}
    assert {delta: stamps.classify(delta, never) for delta in cases} == cases
    assert stamps.is_early(int(0.5 * P)) and not stamps.is_early(P)


def test_the_step_dt_is_nominal_within_the_tolerance_and_measured_when_late():
    stamps = HardwareSequencer(P, 0.25)
    stamps.answered(10 * P)
    jittered = 11 * P + 300_000
    assert stamps.step_dt(jittered, stamps.classify(jittered, never), 0.002) == 0.002
    late = 10 * P + 3_000_000
    assert stamps.step_dt(late, stamps.classify(late, never), 0.002) == pytest.approx(0.003)
    gap = 14 * P + 100_000
    assert stamps.classify(gap, never) == seq.GAP
    assert stamps.step_dt(gap, seq.GAP, 0.002) == 0.002  # the law's gap rule: one period
    assert stamps.missing_steps(gap) == 3


def test_a_tolerance_beyond_half_a_period_is_refused():
    with pytest.raises(ValueError, match="stamp_jitter"):
        HardwareSequencer(P, 0.6)


def test_a_stamp_leading_the_stream_is_taken_only_when_the_next_one_follows_it():
    lead = StreamLead(limit_ns=50_000_000)
    assert lead.take(Sample(0)) == ([Sample(0)], None)
    assert lead.take(Sample(P)) == ([Sample(P)], None)
    bogus = Sample(3_500_000_000)
    assert lead.take(bogus) == ([], None)  # held
    assert lead.take(Sample(2 * P)) == ([Sample(2 * P)], bogus)  # refused
    pause = Sample(900_000_000)
    assert lead.take(pause) == ([], None)
    after = Sample(900_000_000 + P)
    assert lead.take(after) == ([pause, after], None)  # the hardware paused
    assert lead.newest_ns == after.stamp_ns


def test_a_broadcaster_slower_than_the_period_is_found_from_its_first_intervals():
    slow = SlowStreamProbe(P, 0.25, intervals=4)
    found = [slow.add(k * 5 * P) for k in range(6)]
    assert found == [False, False, False, False, True, False]
    assert slow.slow_period_ns == 5 * P
    fast = SlowStreamProbe(P, 0.25, intervals=4)
    assert not fast.add(0) and not fast.waiting
    assert not fast.add(3 * P) and fast.waiting  # a lost sample: not decided yet
    assert not fast.add(4 * P) and fast.decided and fast.slow_period_ns is None
    jittered = SlowStreamProbe(P, 0.25)
    assert not any(jittered.add(k * P + (k % 2) * 400_000) for k in range(10))
    assert jittered.slow_period_ns is None


def test_a_state_off_the_references_start_is_beyond_the_tolerance_on_any_joint():
    from adaptive_joint_ctrl.core.reference import ReferenceSample
    from adaptive_joint_ctrl.runtime.hardware_stamps import (
        START_TOLERANCE_RAD,
        START_TOLERANCE_RAD_S,
        off_the_start,
    )

    refs = [ReferenceSample(-1.0, 0.0, 0.0), ReferenceSample(0.5, 0.2, 1.0)]
    assert not off_the_start(refs, (-1.0, 0.5), (0.0, 0.2))  # on it: lockstep's case
    near = 0.9 * START_TOLERANCE_RAD
    assert not off_the_start(refs, (-1.0 + near, 0.5 - near), (0.0, 0.2))
    assert off_the_start(refs, (-1.0, 0.5 + 2 * START_TOLERANCE_RAD), (0.0, 0.2))
    assert off_the_start(refs, (-1.0, 0.5), (2 * START_TOLERANCE_RAD_S, 0.2))
