"""Disturbances of the thesis as a time schedule: payload, gravity, random and constant torque.

Every disturbance is a pure function of time, so the offline runner and the ROS plant node
apply exactly the same values at the same control step. The simulator samples the schedule
at the start of each control period and holds the result over the period.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from plant_sim.model import PlantConditions

# A step that starts within this much before an event's time already applies it, so
# that events at multiples of the control period land on the intended step despite
# floating-point time (k * dt).
TIME_EPS = 1e-9
# The most draws a random torque may hold (per joint): its window over hold_s. The draws
# are made at once, so a tiny hold_s over a long window would take the memory.
MAX_RANDOM_DRAWS = 1_000_000


@dataclass(frozen=True)
class PayloadChange:
    """Set the payload to ``payload_kg`` from ``t_s`` on."""

    t_s: float
    payload_kg: float


@dataclass(frozen=True)
class GravityScale:
    """Set the gravity multiplier to ``scale`` from ``t_s`` on."""

    t_s: float
    scale: float


@dataclass(frozen=True)
class RandomTorque:
    """Random joint torque for ``t_start_s <= t < t_end_s``.

    A new value is drawn every ``hold_s`` seconds and held. ``uniform`` draws from
    ``[-amplitude, amplitude]``; ``normal`` from N(0, amplitude / 3) clipped to
    ``+-amplitude``. The draws come from ``numpy.random.default_rng(seed)`` and depend only
    on the seed and the window, so runs are reproducible.

    Attributes
    ----------
    joints : tuple of str
        Joints that receive the torque; empty means every joint.
    """

    t_start_s: float
    t_end_s: float
    amplitude: float
    hold_s: float = 0.01
    distribution: str = "uniform"
    seed: int = 0
    joints: tuple[str, ...] = ()


@dataclass(frozen=True)
class ConstantTorque:
    """Constant external torque per joint (N m) for ``t_start_s <= t < t_end_s``."""

    torques: Mapping[str, float]
    t_start_s: float = 0.0
    t_end_s: float = math.inf


Disturbance = PayloadChange | GravityScale | RandomTorque | ConstantTorque


def _validate(event: Disturbance) -> None:
    if isinstance(event, PayloadChange) and not event.payload_kg >= 0.0:
        raise ValueError(f"payload must be >= 0 kg, got {event.payload_kg}")
    if isinstance(event, GravityScale) and not math.isfinite(event.scale):
        raise ValueError(f"gravity scale must be finite, got {event.scale}")
    if isinstance(event, RandomTorque):
        if not event.t_end_s > event.t_start_s:
            raise ValueError("random torque window must have t_end_s > t_start_s")
        if not event.hold_s > 0.0:
            raise ValueError(f"random torque hold_s must be > 0, got {event.hold_s}")
        if not event.amplitude >= 0.0:
            raise ValueError(f"random torque amplitude must be >= 0, got {event.amplitude}")
        draws = (event.t_end_s - event.t_start_s) / event.hold_s
        if not draws <= MAX_RANDOM_DRAWS:
            raise ValueError(f"random torque window / hold_s is {draws:.3g} draws, more "
                             f"than {MAX_RANDOM_DRAWS}")
        if event.distribution not in ("uniform", "normal"):
            raise ValueError(
                f"random torque distribution must be 'uniform' or 'normal', "
                f"got {event.distribution!r}"
            )


def _draw_random(event: RandomTorque, n_joints: int) -> np.ndarray:
    n_holds = int(math.ceil((event.t_end_s - event.t_start_s) / event.hold_s - TIME_EPS))
    rng = np.random.default_rng(event.seed)
    if event.distribution == "uniform":
        return rng.uniform(-event.amplitude, event.amplitude, size=(n_holds, n_joints))
    sigma = event.amplitude / 3.0
    return np.clip(rng.normal(0.0, sigma, size=(n_holds, n_joints)), -event.amplitude,
                   event.amplitude)


@dataclass
class DisturbanceSchedule:
    """All disturbances of one run, evaluated as functions of time.

    Parameters
    ----------
    joint_names : sequence of str
        Joint order of the torque vectors returned.
    events : sequence of Disturbance
        The schedule; order does not matter, later times win.
    initial : PlantConditions
        Conditions before any event.
    """

    joint_names: Sequence[str]
    events: Sequence[Disturbance] = ()
    initial: PlantConditions = field(default_factory=PlantConditions)

    def __post_init__(self) -> None:
        self.joint_names = tuple(self.joint_names)
        for event in self.events:
            _validate(event)
            self._check_joints(event)
        self._payload = sorted(
            (e for e in self.events if isinstance(e, PayloadChange)), key=lambda e: e.t_s)
        self._gravity = sorted(
            (e for e in self.events if isinstance(e, GravityScale)), key=lambda e: e.t_s)
        self._random = [
            (e, _draw_random(e, len(self.joint_names)), self._joint_mask(e.joints))
            for e in self.events if isinstance(e, RandomTorque)
        ]
        self._constant = [e for e in self.events if isinstance(e, ConstantTorque)]

    def _check_joints(self, event: Disturbance) -> None:
        names: Sequence[str] = ()
        if isinstance(event, RandomTorque):
            names = event.joints
        elif isinstance(event, ConstantTorque):
            names = tuple(event.torques)
        unknown = [n for n in names if n not in self.joint_names]
        if unknown:
            raise ValueError(f"disturbance names unknown joints {unknown}; "
                             f"the model has {list(self.joint_names)}")

    def _joint_mask(self, joints: Sequence[str]) -> tuple[float, ...]:
        if not joints:
            return tuple(1.0 for _ in self.joint_names)
        return tuple(1.0 if n in joints else 0.0 for n in self.joint_names)

    def conditions_at(self, t: float) -> PlantConditions:
        """Payload and gravity scale in force at time ``t`` (s)."""
        payload = self.initial.payload_kg
        for event in self._payload:
            if t + TIME_EPS >= event.t_s:
                payload = event.payload_kg
        scale = self.initial.gravity_scale
        for event in self._gravity:
            if t + TIME_EPS >= event.t_s:
                scale = event.scale
        return PlantConditions(payload_kg=payload, gravity_scale=scale)

    def external_torque(self, t: float) -> tuple[float, ...]:
        """Sum of random and constant external torques at ``t``, shape (n,), N m."""
        total = [0.0] * len(self.joint_names)
        for event, draws, mask in self._random:
            if event.t_start_s <= t + TIME_EPS and t + TIME_EPS < event.t_end_s:
                index = min(int((t - event.t_start_s + TIME_EPS) / event.hold_s),
                            len(draws) - 1)
                for j, weight in enumerate(mask):
                    total[j] += weight * float(draws[index, j])
        for event in self._constant:
            if event.t_start_s <= t + TIME_EPS and t + TIME_EPS < event.t_end_s:
                for j, name in enumerate(self.joint_names):
                    total[j] += float(event.torques.get(name, 0.0))
        return tuple(total)

    def event_times(self) -> list[tuple[float, str]]:
        """Times (s) and labels of every event, for marking figures."""
        marks: list[tuple[float, str]] = []
        for e in self._payload:
            marks.append((e.t_s, f"payload {e.payload_kg:g} kg"))
        for e in self._gravity:
            marks.append((e.t_s, f"gravity x{e.scale:g}"))
        for e, _, _ in self._random:
            marks.append((e.t_start_s, f"random +-{e.amplitude:g} N m on"))
            marks.append((e.t_end_s, "random off"))
        for e in self._constant:
            if e.t_start_s > 0.0:
                marks.append((e.t_start_s, "constant torque on"))
            if math.isfinite(e.t_end_s):
                marks.append((e.t_end_s, "constant torque off"))
        return sorted(marks)

    def last_event_time(self) -> float:
        """Latest finite event time, s (0 when there are none)."""
        times = [t for t, _ in self.event_times() if math.isfinite(t)]
        return max(times, default=0.0)


def disturbance_from_dict(item: Mapping[str, Any]) -> Disturbance:
    """One entry of a scenario's ``disturbances`` list (also a plant node parameter)."""
    values = dict(item)
    kind = values.pop("type", None)
    if kind == "payload_change":
        return PayloadChange(float(values["t_s"]), float(values["payload_kg"]))
    if kind == "gravity_scale":
        return GravityScale(float(values["t_s"]), float(values["scale"]))
    if kind == "random_torque":
        joints = tuple(values.pop("joints", ()))
        return RandomTorque(joints=joints, **values)
    if kind == "constant_torque":
        torques = {str(k): float(v) for k, v in values.pop("torques").items()}
        return ConstantTorque(torques, **{k: float(v) for k, v in values.items()})
    raise ValueError(f"unknown disturbance type {kind!r}; known: payload_change, "
                     "gravity_scale, random_torque, constant_torque")
