"""Plausibility bounds on a law's inputs and results, and the guarded step: propose,
check, then commit.

No rclpy here. A controller node steps its law through ``guarded_compute``: a sample
whose position, velocity or reference is non-finite or beyond its bound is refused before
the law sees it, and a step whose effort, gains or state would be non-finite or beyond its
bound is refused after the law proposed it and before the law commits it. A refused step
leaves the law's state as it was, so one bad sample cannot poison every later effort.
The offline runner calls ``compute`` (propose and commit at once, the same arithmetic),
so its numbers do not depend on the guard.

The bounds catch what no plant produces, not divergence: the plant declares a run
diverged at ``DIVERGENCE_SPEED_RAD_S`` (1e3 rad/s), and the defaults sit above what every shipped
scenario reaches before that (docs/reliability.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import NamedTuple, Protocol

from adaptive_joint_ctrl.core.law import JointSample, LawOutput, LawStep
from adaptive_joint_ctrl.core.params import ParameterSpec, spec_field
from adaptive_joint_ctrl.core.reference import ReferenceSample

NON_FINITE = "non_finite"
IMPLAUSIBLE = "implausible"
# Largest value a bound parameter takes: beyond it products of two bounded values overflow.
MAX_BOUND = 1e150
# The PUMA 560's largest published peak joint torque, N m: its shoulder's (Armstrong,
# Khatib and Burdick 1986; the largest effort limit of plant_sim.urdf_xml, a test keeps
# them equal; not imported, as the URDF writer brings Pinocchio).
PUMA560_PEAK_TORQUE_N_M = 186.4
# bounds.effort defaults to this many times the arm's rated peak: above every effort a
# shipped scenario commands before the plant declares it diverged, including the expected
# divergences (ch5_est_p05's last periods), so that no result depends on the bound.
EFFORT_BOUND_PEAKS = 1e7
# plant_sim.stepper.DIVERGENCE_SPEED_RAD_S (a test keeps them equal), not imported: the
# stepper brings numpy, and so its thread pool, into every process that reads parameters.
PLANT_DIVERGENCE_SPEED_RAD_S = 1e3
# After a pause, a resumed controller's effort changes by at most the arm's rated peak per
# this time, through its rejoin window: the thesis law's accelerator terms (k0 |r| r and
# f3 r a_r^2) give it a feedback gain that grows with the square of the rejoin blend's
# acceleration; past what the control period can hold, its efforts flip sign and grow
# each period (docs/reliability.md). Bounded so, with its adaptation frozen, it rides the
# blend.
RESUME_EFFORT_TIME_S = 0.005
RESUME_EFFORT_RATE_N_M_S = PUMA560_PEAK_TORQUE_N_M / RESUME_EFFORT_TIME_S


@dataclass(frozen=True)
class StepBounds:
    """Largest magnitudes a controller accepts, per joint and step.

    Attributes
    ----------
    position, reference_position : float
        rad: ten times the reference generator's range of start and goal angles.
    velocity, reference_velocity : float
        rad/s: the speed at which the plant declares a run diverged, so a state no plant
        publishes.
    reference_acceleration : float
        rad/s^2: 250 times the fastest shipped reference (39.5 rad/s^2 at p = 0.5 s).
    effort : float
        N m, before the law's own ``effort_limit`` clamp: ``EFFORT_BOUND_PEAKS`` times
        the arm's rated peak (``PUMA560_PEAK_TORQUE_N_M``). Diverging runs command up to
        9.4e8 N m in their last period before the plant declares the divergence
        (ch5_est_p05); a bound below that would turn a divergence into refused steps.
        A bound refuses an absurd step; it clamps nothing. What keeps a controller that
        resumes after a pause from commanding such efforts is its restart from the
        measured state (``runtime/controller_base.py``).
    law_state : float
        Each number of the law's state (its integrals, in their own units); stable runs
        stay below 300, diverging ones below 3e5 before the plant's verdict.
    """

    position: float = 1e3
    velocity: float = PLANT_DIVERGENCE_SPEED_RAD_S
    reference_position: float = 1e3
    reference_velocity: float = PLANT_DIVERGENCE_SPEED_RAD_S
    reference_acceleration: float = 1e4
    effort: float = EFFORT_BOUND_PEAKS * PUMA560_PEAK_TORQUE_N_M
    law_state: float = 1e9

    def __post_init__(self) -> None:
        for item in fields(self):
            value = getattr(self, item.name)
            if not (isinstance(value, (int, float)) and 0.0 < value <= MAX_BOUND):
                raise ValueError(f"bounds.{item.name} must be > 0 and <= {MAX_BOUND:g}, "
                                 f"got {value!r}")


_UNITS = {"position": "rad", "velocity": "rad/s", "reference_position": "rad",
          "reference_velocity": "rad/s", "reference_acceleration": "rad/s^2",
          "effort": "N m", "law_state": "in the state's own units"}
_WHAT = {"position": "|measured position|", "velocity": "|measured velocity|",
         "reference_position": "|reference position|",
         "reference_velocity": "|reference velocity|",
         "reference_acceleration": "|reference acceleration|",
         "effort": "|effort| a step may command (before effort_limit)",
         "law_state": "|each number of the law's state| (its integrals)"}


def bounds_specs() -> tuple[ParameterSpec, ...]:
    """The ``bounds.*`` parameters of the controller nodes, with their defaults."""
    defaults = StepBounds()
    return tuple(ParameterSpec(
        f"bounds.{item.name}", float(getattr(defaults, item.name)),
        f"largest plausible {_WHAT[item.name]}, {_UNITS[item.name]}: a step beyond it is "
        "refused (implausible), nothing is published", 1e-12, MAX_BOUND)
        for item in fields(StepBounds))


def bounds_from_params(values: dict[str, float]) -> StepBounds:
    """``StepBounds`` from ``bounds.<field>`` values (missing ones keep their default)."""
    prefix = "bounds."
    return StepBounds(**{k[len(prefix):]: float(v) for k, v in values.items()
                         if k.startswith(prefix)})


class Refusal(NamedTuple):
    """Why a step was refused: ``kind`` is its counter key (``NON_FINITE`` or
    ``IMPLAUSIBLE``), ``reason`` one line naming the value and its bound."""

    kind: str
    reason: str


class GuardedLaw(Protocol):
    """A ``JointLaw`` that can propose a step without taking it."""

    def propose(self, sample: JointSample, dt: float) -> LawStep:
        """The step from ``sample`` over ``dt`` (s), the law's state left as it is."""

    def commit(self, step: LawStep) -> None:
        """Adopt the state of a step ``propose`` returned."""


def _value_refusal(name: str, value: float, bound: float) -> Refusal | None:
    if not math.isfinite(value):
        return Refusal(NON_FINITE, f"{name} is {value}")
    if abs(value) > bound:
        return Refusal(IMPLAUSIBLE, f"{name} {value:.6g} is beyond bounds.{name} "
                                    f"({bound:g})")
    return None


def values_refusal(values: Sequence[tuple[str, float]], bounds: StepBounds
                   ) -> Refusal | None:
    """The first of ``(bound name, value)`` that is non-finite or beyond its bound."""
    for name, value in values:
        refusal = _value_refusal(name, value, getattr(bounds, name))
        if refusal is not None:
            return refusal
    return None


def sample_refusal(sample: JointSample, bounds: StepBounds) -> Refusal | None:
    """Why a law must not see ``sample``, or None."""
    b = bounds
    # One comparison chain on the path of every step; NaN fails every comparison.
    if (abs(sample.position) <= b.position and abs(sample.velocity) <= b.velocity
            and abs(sample.ref_position) <= b.reference_position
            and abs(sample.ref_velocity) <= b.reference_velocity
            and abs(sample.ref_acceleration) <= b.reference_acceleration
            and math.isfinite(sample.inertia)):
        return None
    return values_refusal((
        ("position", sample.position), ("velocity", sample.velocity),
        ("reference_position", sample.ref_position),
        ("reference_velocity", sample.ref_velocity),
        ("reference_acceleration", sample.ref_acceleration)), bounds) or Refusal(
        NON_FINITE, f"inertia estimate is {sample.inertia}")


def state_refusal(positions: Sequence[float], velocities: Sequence[float],
                  bounds: StepBounds, joint_names: Sequence[str]) -> Refusal | None:
    """Why a measured state (rad, rad/s per joint) must not be taken at all, naming the
    joint of an arm (several joints), or None."""
    for joint, position, velocity in zip(joint_names, positions, velocities):
        if abs(position) <= bounds.position and abs(velocity) <= bounds.velocity:
            continue  # NaN fails both comparisons
        refusal = values_refusal((("position", position), ("velocity", velocity)), bounds)
        if len(joint_names) > 1:
            return Refusal(refusal.kind, f"{joint}: {refusal.reason}")
        return refusal
    return None


def reference_refusal(ref: ReferenceSample, bounds: StepBounds) -> Refusal | None:
    """Why a reference point must not be taken, or None."""
    # One comparison chain for every point of a reference; NaN fails every comparison.
    if (abs(ref.position) <= bounds.reference_position
            and abs(ref.velocity) <= bounds.reference_velocity
            and abs(ref.acceleration) <= bounds.reference_acceleration):
        return None
    return values_refusal((("reference_position", ref.position),
                           ("reference_velocity", ref.velocity),
                           ("reference_acceleration", ref.acceleration)), bounds)


@dataclass(frozen=True)
class JointLimits:
    """A joint's limits from its URDF (``<limit lower upper velocity>``), rad and rad/s.

    ``lower == upper`` means no position limit (a continuous joint), ``velocity == 0``
    no velocity limit: the defaults limit nothing.
    """

    lower: float = spec_field(0.0, "the URDF's lower position limit, rad: a reference "
                              "beyond it is refused (lower == upper: none)", -1e3, 1e3)
    upper: float = spec_field(0.0, "the URDF's upper position limit, rad", -1e3, 1e3)
    velocity: float = spec_field(0.0, "the URDF's velocity limit, rad/s: a reference faster "
                                 "is refused (0: none)", 0.0, 1e3)

    def __post_init__(self) -> None:
        if self.lower > self.upper or self.velocity < 0.0:
            raise ValueError(f"limits need lower <= upper and velocity >= 0, got "
                             f"[{self.lower}, {self.upper}] rad, {self.velocity} rad/s")


def limits_refusal(ref: ReferenceSample, limits: JointLimits) -> Refusal | None:
    """Why a reference point beyond its joint's URDF limits must not be taken, or None."""
    if limits.lower < limits.upper and not limits.lower <= ref.position <= limits.upper:
        return Refusal(IMPLAUSIBLE, f"reference position {ref.position} rad is beyond the "
                                    f"joint's limits [{limits.lower}, {limits.upper}] rad")
    if limits.velocity and abs(ref.velocity) > limits.velocity:
        return Refusal(IMPLAUSIBLE, f"|reference velocity| {abs(ref.velocity)} rad/s is "
                                    f"beyond the joint's limit {limits.velocity} rad/s")
    return None


def output_refusal(output: LawOutput, state: Sequence[float], bounds: StepBounds
                   ) -> Refusal | None:
    """Why a proposed step must not be taken (its effort, gains or state), or None."""
    limit = bounds.law_state
    if (abs(output.effort) <= bounds.effort and all(map(math.isfinite, output[1:6]))
            and all(map(limit.__ge__, map(abs, state)))):
        return None
    refusal = _value_refusal("effort", output.effort, bounds.effort)
    if refusal is not None:
        return refusal
    for name in ("r", "k_i", "k_p", "k_d", "k_f"):
        value = getattr(output, name)
        if not math.isfinite(value):
            return Refusal(NON_FINITE, f"the step's {name} is {value}")
    worst = next(i for i, value in enumerate(state) if not abs(value) <= limit)
    kind = IMPLAUSIBLE if math.isfinite(state[worst]) else NON_FINITE
    return Refusal(kind, f"the law's state would become {state[worst]:.6g} (entry {worst}), "
                         f"beyond bounds.law_state ({limit:g})")


def guarded_compute(law: GuardedLaw, sample: JointSample, dt: float, bounds: StepBounds,
                    adapt: bool = True) -> LawOutput | Refusal:
    """One step of ``law``, or the ``Refusal`` that kept its state as it was; with
    ``adapt`` False (a rejoin window) the step is checked but the law keeps its state."""
    refusal = sample_refusal(sample, bounds)
    if refusal is not None:
        return refusal
    step = law.propose(sample, dt)
    refusal = output_refusal(step.output, step.state, bounds)
    if refusal is not None:
        return refusal
    if adapt:
        law.commit(step)
    return step.output


class RejoinWindow:
    """The rejoin window of a controller that resumed after a pause: until it ends, each
    effort is at most ``rate`` times the time since the previous answer away from the
    previous effort (starting from the effort sent before the pause, which the plant's
    ``hold`` safe action applied meanwhile), and the law's adaptation is frozen.

    Parameters
    ----------
    rate : float
        The bound on the effort's rate of change, N m/s.
    """

    def __init__(self, rate: float = RESUME_EFFORT_RATE_N_M_S) -> None:
        if not 0.0 < rate <= MAX_BOUND:
            raise ValueError(f"rate must be > 0 and <= {MAX_BOUND:g} N m/s, got {rate!r}")
        self.rate = rate
        self.stop()

    def stop(self) -> None:
        """No window (a reset, or one that ended)."""
        self._until_ns: int | None = None
        self._last_ns = 0
        self._last: tuple[float, ...] = ()
        self._proposed: tuple[int, int, tuple[float, ...]] | None = None

    def covers(self, stamp_ns: int, restart_ns: int, previous_ns: int,
               previous: Sequence[float]) -> bool:
        """Whether the step at ``stamp_ns`` lies in a window; ``restart_ns`` > 0 opens one
        that long, from the efforts ``previous`` applied until ``previous_ns`` (the
        plant held them through the pause: one period before ``stamp_ns``). Nothing
        changes until ``commit``."""
        if restart_ns:
            self._proposed = (stamp_ns + restart_ns, previous_ns, tuple(previous))
            return True
        self._proposed = None
        return self._until_ns is not None and stamp_ns < self._until_ns

    def bounded(self, stamp_ns: int, efforts: Sequence[float]) -> tuple[float, ...]:
        """``efforts`` (N m) within the rate bound of the step ``covers`` accepted."""
        _, last_ns, last = self._proposed or (0, self._last_ns, self._last)
        reach = self.rate * (stamp_ns - last_ns) * 1e-9
        return tuple(min(max(u, held - reach), held + reach)
                     for u, held in zip(efforts, last))

    def bound(self, stamp_ns: int, outputs: Sequence[LawOutput]
              ) -> tuple[list[LawOutput], int]:
        """The outputs of the step ``covers`` accepted, their efforts within the rate
        bound, and how many were bounded; the step is committed (nothing refuses it
        after this)."""
        efforts = self.bounded(stamp_ns, [out.effort for out in outputs])
        self.commit(stamp_ns, efforts)
        bounded = [out if out.effort == u else out._replace(effort=u)
                   for out, u in zip(outputs, efforts)]
        return bounded, sum(out.effort != u for out, u in zip(outputs, efforts))

    def commit(self, stamp_ns: int, efforts: Sequence[float]) -> None:
        """The step at ``stamp_ns`` was answered with ``efforts``."""
        if self._proposed is not None:
            self._until_ns = self._proposed[0]
            self._proposed = None
        if self._until_ns is not None and stamp_ns >= self._until_ns:
            self.stop()
            return
        self._last_ns, self._last = stamp_ns, tuple(efforts)


def arm_refusal(positions: Sequence[float], velocities: Sequence[float],
                refs: Sequence[ReferenceSample], outputs: Sequence[LawOutput] | None,
                bounds: StepBounds, joint_names: Sequence[str]) -> Refusal | None:
    """For an arm controller (computed torque): why its inputs (``outputs`` None) or its
    outputs must not be used, naming the joint."""
    for j, joint in enumerate(joint_names):
        if outputs is None:
            refusal = sample_refusal(JointSample(
                positions[j], velocities[j], refs[j].position, refs[j].velocity,
                refs[j].acceleration), bounds)
        else:
            refusal = output_refusal(outputs[j], (), bounds)
        if refusal is not None:
            return Refusal(refusal.kind, f"{joint}: {refusal.reason}")
    return None
