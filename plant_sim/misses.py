"""Seeded deadline misses: whether the effort answering a step arrives too late.

No rclpy here. In realtime, a deadline miss means that the plant holds the previous
effort for one more period while the controller, which did run, has advanced its
integrals. ``MissModel`` makes that event reproducible: ``PlantStepper`` draws it once
per step, offline and in the ``plant_sim`` node alike, so a seed gives the same run
offline and over ROS in lockstep.

The burst model is a two-state Markov chain, one transition per control step::

    P(late | on time) = a,   P(late | late) = 1 - 1 / B,   a = rate / (B (1 - rate))

whose stationary late fraction is ``rate`` and whose late runs have a geometric length
of mean ``B`` periods (``burst``). Without a burst length the draws are independent
(``P(late) = rate`` at every step, mean run ``1 / (1 - rate)``). The first step is drawn
from the stationary distribution. ``a <= 1`` needs ``B >= rate / (1 - rate)``.

Scenario keys: ``timing.miss_rate`` (0 to 1), ``timing.miss_seed`` (int) and
``timing.miss_burst`` (mean late run, periods, >= 1; absent: independent draws).
"""

from __future__ import annotations

import math
import random

# Seeds are 31-bit: what a ROS integer parameter and a scenario file carry alike.
MAX_MISS_SEED = 2**31 - 1


def check_miss_parameters(rate: float, seed: int, burst: float | None) -> None:
    """Raise ``ValueError`` naming the parameter that a ``MissModel`` cannot take."""
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not (
            math.isfinite(rate) and 0.0 <= rate <= 1.0):
        raise ValueError(f"miss_rate must be a number from 0 to 1, got {rate!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_MISS_SEED:
        raise ValueError(f"miss_seed must be an integer from 0 to {MAX_MISS_SEED}, got "
                         f"{seed!r}")
    if burst is None:
        return
    if isinstance(burst, bool) or not isinstance(burst, (int, float)) or not (
            math.isfinite(burst) and burst >= 1.0):
        raise ValueError(f"miss_burst must be a mean run length >= 1 period, got {burst!r}")
    if 0.0 < rate < 1.0 and rate / (burst * (1.0 - rate)) > 1.0:
        raise ValueError(f"miss_burst {burst:g} is too short for miss_rate {rate:g}: a "
                         f"late fraction of {rate:g} needs runs of at least "
                         f"{rate / (1.0 - rate):.3g} periods on average")


class MissModel:
    """Draws, step by step, whether the effort answering the step arrives late.

    Parameters
    ----------
    rate : float
        Stationary fraction of late steps, 0 to 1.
    seed : int
        Seed of the draws (Python's Mersenne Twister, ``random.Random``).
    burst : float, optional
        Mean length of a run of late steps, periods (>= 1); None for independent draws.
    """

    def __init__(self, rate: float = 0.0, seed: int = 0, burst: float | None = None) -> None:
        check_miss_parameters(rate, seed, burst)
        self.rate = float(rate)
        self.seed = seed
        self.burst = None if burst is None else float(burst)
        if self.burst is None:
            self.p_enter = self.p_stay = self.rate
        elif self.rate >= 1.0:
            self.p_enter = self.p_stay = 1.0
        else:
            self.p_stay = 1.0 - 1.0 / self.burst
            self.p_enter = self.rate / (self.burst * (1.0 - self.rate))
        self.reset()

    @property
    def active(self) -> bool:
        """Whether any step can be late."""
        return self.rate > 0.0

    def reset(self) -> None:
        """Back to the first step of the seeded sequence."""
        self._random = random.Random(self.seed)
        self._late: bool | None = None

    def late(self) -> bool:
        """Draw the next step: True when its effort arrives late."""
        u = self._random.random()
        if self._late is None:
            late = u < self.rate
        else:
            late = u < (self.p_stay if self._late else self.p_enter)
        self._late = late
        return late
