"""A joint's reference as a trajectory of points at absolute times, with the semantics of
ros2_controllers' joint_trajectory_controller (JTC).

No rclpy here. Times are integer nanoseconds (as ROS stamps carry them), angles rad.

- Points carry a position, and optionally a velocity, and optionally (with a velocity) an
  acceleration. Between two points the reference is the polynomial JTC uses for what both
  carry: linear in position (velocity the slope, acceleration 0) for positions only, a
  cubic Hermite for positions and velocities, a quintic Hermite for all three; velocity
  and acceleration are its derivatives.
- At a stored instant the point is returned as given, its missing derivatives taken from
  the segment that starts there. That is what makes a lockstep run exact: the reference
  generator publishes the offline runner's samples at the control instants.
- After the last point the trajectory holds it: its position, zero velocity and zero
  acceleration. Before the first point there is no reference (``None``); a controller
  then starts the trajectory from its measured state (``starting_from``), as JTC does.
- A new trajectory replaces the old one from its first point on (``spliced``): the old
  points before it stay, so a rolling horizon never leaves a gap behind the plant. One
  that starts after the old one's last point extends it in place (``extend``), at a cost
  proportional to the new points only, and the points the controller has passed are
  dropped (``prune``): a stream of short chunks costs the same per point however long
  it runs.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from typing import NamedTuple

from adaptive_joint_ctrl.core.reference import ReferenceSample

NS_PER_S = 1_000_000_000
# ``prune`` drops the points before the current one once there are this many: the list
# is rebuilt rarely, so dropping costs O(1) per point.
PRUNE_AT = 256


class TrajectoryPoint(NamedTuple):
    """A point at ``time_ns``: position (rad), velocity (rad/s) and acceleration (rad/s^2),
    the last two ``None`` where the point does not carry them."""

    time_ns: int
    position: float
    velocity: float | None = None
    acceleration: float | None = None

    @property
    def order(self) -> int:
        """Degree of the polynomial this point supports: 1, 3 or 5."""
        if self.velocity is None:
            return 1
        return 3 if self.acceleration is None else 5


def _check(points: Sequence[TrajectoryPoint]) -> None:
    if not points:
        raise ValueError("a trajectory needs at least one point")
    for a, b in zip(points, points[1:]):
        if b.time_ns <= a.time_ns:
            raise ValueError("trajectory points must be strictly increasing in time")
    for point in points:
        values = [point.position] + [v for v in (point.velocity, point.acceleration)
                                     if v is not None]
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"trajectory point at {point.time_ns} ns is not finite")
        if point.acceleration is not None and point.velocity is None:
            raise ValueError("a trajectory point with an acceleration needs a velocity")


def _segment(p0: TrajectoryPoint, p1: TrajectoryPoint, t_ns: int) -> ReferenceSample:
    """The reference at ``t_ns`` in ``[p0.time_ns, p1.time_ns]``."""
    h = (p1.time_ns - p0.time_ns) / NS_PER_S
    tau = (t_ns - p0.time_ns) / NS_PER_S
    dp = p1.position - p0.position
    order = min(p0.order, p1.order)
    if order == 1:
        return ReferenceSample(p0.position + dp * tau / h, dp / h, 0.0)
    v0, v1 = p0.velocity, p1.velocity
    if order == 3:
        c2 = (3.0 * dp - (2.0 * v0 + v1) * h) / (h * h)
        c3 = (-2.0 * dp + (v0 + v1) * h) / (h * h * h)
        return ReferenceSample(p0.position + tau * (v0 + tau * (c2 + tau * c3)),
                               v0 + tau * (2.0 * c2 + 3.0 * c3 * tau),
                               2.0 * c2 + 6.0 * c3 * tau)
    a0, a1 = p0.acceleration, p1.acceleration
    h2, h3 = h * h, h * h * h
    c2 = 0.5 * a0
    c3 = (20.0 * dp - (8.0 * v1 + 12.0 * v0) * h - (3.0 * a0 - a1) * h2) / (2.0 * h3)
    c4 = (-30.0 * dp + (14.0 * v1 + 16.0 * v0) * h + (3.0 * a0 - 2.0 * a1) * h2) / (
        2.0 * h3 * h)
    c5 = (12.0 * dp - 6.0 * (v1 + v0) * h - (a0 - a1) * h2) / (2.0 * h3 * h2)
    position = p0.position + tau * (v0 + tau * (c2 + tau * (c3 + tau * (c4 + tau * c5))))
    velocity = v0 + tau * (2.0 * c2 + tau * (3.0 * c3 + tau * (4.0 * c4 + 5.0 * c5 * tau)))
    acceleration = 2.0 * c2 + tau * (6.0 * c3 + tau * (12.0 * c4 + 20.0 * c5 * tau))
    return ReferenceSample(position, velocity, acceleration)


class Trajectory:
    """One joint's trajectory; see the module docstring for its semantics.

    Parameters
    ----------
    points : sequence of TrajectoryPoint
        Strictly increasing in time, finite, at least one.

    Raises
    ------
    ValueError
        For points that break the conditions above.
    """

    def __init__(self, points: Sequence[TrajectoryPoint]) -> None:
        _check(points)
        self._build(list(points))

    @classmethod
    def of_checked(cls, points: list[TrajectoryPoint]) -> Trajectory:
        """A trajectory of ``points`` that its caller has checked against the conditions
        above as it read them (``conversions.parse_trajectory``), so that each point
        entering from a message is checked once. ``points`` is kept, not copied."""
        trajectory = cls.__new__(cls)
        trajectory._build(points)
        return trajectory

    def _build(self, points: list[TrajectoryPoint]) -> None:
        self._points = points
        self._times = [p.time_ns for p in self._points]
        # The reference at every stored instant, as given where given: a caller on the
        # hot path takes an exact point with one dict lookup.
        self.points: dict[int, ReferenceSample] = {
            p.time_ns: self._at_point(i) for i, p in enumerate(self._points)}
        last = self._points[-1]
        self._hold = ReferenceSample(last.position, 0.0, 0.0)

    @classmethod
    def from_samples(cls, times_ns: Sequence[int], samples: Sequence[ReferenceSample]
                     ) -> Trajectory:
        """Full points (position, velocity, acceleration) at ``times_ns``."""
        if len(times_ns) != len(samples):
            raise ValueError("a trajectory needs as many samples as instants")
        return cls([TrajectoryPoint(t, *s) for t, s in zip(times_ns, samples)])

    def _at_point(self, i: int) -> ReferenceSample:
        point = self._points[i]
        if point.order == 5:
            return ReferenceSample(point.position, point.velocity, point.acceleration)
        if i + 1 < len(self._points):
            filled = _segment(point, self._points[i + 1], point.time_ns)
        else:
            filled = ReferenceSample(point.position, 0.0, 0.0)
        velocity = filled.velocity if point.velocity is None else point.velocity
        return ReferenceSample(point.position, velocity, filled.acceleration)

    def __len__(self) -> int:
        return len(self._points)

    @property
    def first_ns(self) -> int:
        return self._times[0]

    @property
    def last_ns(self) -> int:
        return self._times[-1]

    @property
    def trajectory_points(self) -> tuple[TrajectoryPoint, ...]:
        return tuple(self._points)

    def sample(self, t_ns: int) -> ReferenceSample | None:
        """The reference at ``t_ns``: a stored point, the segment's polynomial, the hold
        after the last point, or ``None`` before the first."""
        point = self.points.get(t_ns)
        if point is not None:
            return point
        if t_ns > self._times[-1]:
            return self._hold
        if t_ns < self._times[0]:
            return None
        hi = bisect.bisect_right(self._times, t_ns)
        return _segment(self._points[hi - 1], self._points[hi], t_ns)

    def extend(self, newer: Trajectory) -> None:
        """Append ``newer``, whose first point comes after this one's last, in place."""
        if newer.first_ns <= self._times[-1]:
            raise ValueError("only a trajectory that starts after the last point extends it")
        joint = len(self._points) - 1
        self._points.extend(newer._points)
        self._times.extend(newer._times)
        self.points.update(newer.points)
        # The old last point has a segment after it now: its missing derivatives follow it.
        self.points[self._times[joint]] = self._at_point(joint)
        self._hold = newer._hold

    def prune(self, now_ns: int) -> None:
        """Drop the points before the last one at or before ``now_ns`` (the controller's
        current time) once there are ``PRUNE_AT`` of them."""
        current = bisect.bisect_right(self._times, now_ns) - 1
        if current < PRUNE_AT:
            return
        for t_ns in self._times[:current]:
            del self.points[t_ns]
        del self._points[:current]
        del self._times[:current]

    def starting_from(self, t_ns: int, position: float, velocity: float) -> Trajectory:
        """This trajectory started at ``t_ns`` from a measured state (rad, rad/s), which
        must lie before its first point."""
        if t_ns >= self._times[0]:
            raise ValueError("a start point must come before the trajectory's first point")
        return Trajectory([TrajectoryPoint(t_ns, position, velocity), *self._points])

    def restarted_from(self, t_ns: int, position: float, velocity: float, blend_ns: int
                       ) -> Trajectory:
        """This trajectory restarted at ``t_ns`` from a measured state (rad, rad/s): from
        it to this trajectory's reference at ``t_ns + blend_ns`` (the polynomial of what
        both carry), then on along this one; a hold if that lies past the last point.

        A controller resumes so after a pause: as JTC does on activation, it starts from
        where the arm is, and rejoins the reference over ``blend_ns`` instead of in one
        period.
        """
        if blend_ns <= 0:
            raise ValueError(f"blend_ns must be > 0, got {blend_ns}")
        rejoin_ns = t_ns + blend_ns
        start = TrajectoryPoint(t_ns, position, velocity)
        if rejoin_ns > self._times[-1]:
            return Trajectory([start, TrajectoryPoint(rejoin_ns, *self._hold)])
        at = self.sample(rejoin_ns) if rejoin_ns >= self._times[0] else None
        later = self._points[bisect.bisect_right(self._times, rejoin_ns):]
        if at is None:
            return Trajectory([start, *later])
        return Trajectory([start, TrajectoryPoint(rejoin_ns, *at), *later])

    def spliced(self, newer: Trajectory, now_ns: int) -> Trajectory:
        """``newer`` from its first point on, this one up to it (JTC's trajectory
        replacement).

        ``now_ns`` is the controller's current time. Of this trajectory only its part from
        ``now_ns`` to ``newer``'s first point stays, starting with its reference at
        ``now_ns`` (a held last point included), so memory stays bounded however long a
        rolling horizon runs and a trajectory sent while the arm holds starts from the
        hold.
        """
        if now_ns >= newer.first_ns:
            return newer
        cut = bisect.bisect_left(self._times, newer.first_ns)
        if now_ns < self._times[0]:
            kept = self._points[:cut]
        else:
            kept = self._points[bisect.bisect_right(self._times, now_ns):cut]
            current = self.sample(now_ns)
            kept.insert(0, TrajectoryPoint(now_ns, *current))
        if not kept:
            return newer
        return Trajectory([*kept, *newer._points])
