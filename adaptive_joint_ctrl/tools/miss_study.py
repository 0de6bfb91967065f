"""The deadline-miss robustness study: how many late efforts each controller survives.

No rclpy here. Every thesis scenario, every controller of the comparison (plus the thesis
law on backward Euler, the rule the earlier realtime runs used), runs with seeded misses
(``timing.miss_rate``, ``timing.miss_seed``, ``timing.miss_burst``; ``plant_sim.misses``)
at rising miss rates, over many seeds, for independent misses and for bursts. A
controller *survives* a rate when no seed diverges or loses its path (``|e|`` past the
scenario's ``tracking_loss_rad``) there nor at any lower rate of the grid; the study
reports the largest such rate per burst length.

A ladder (one scenario, controller and burst length) climbs the rates and stops after the
first rate at which some seed diverges: that rate's seeds all run, so its diverged
fraction is known, and the rates above it are not run. Ladders go to worker processes;
a ladder whose runs are those of another (a controller that does not take the scenario's
gains, on scenarios that differ only in their controller section, such as sim1_p1,
sim2_p1 and ch5_est_p1) is run once and its rows copied.
Results are ``sweeps.CaseResult`` rows (sweep ``"misses"``, the rate as the value, the
burst as the label).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import multiprocessing
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from adaptive_joint_ctrl.core.metrics import DEFAULT_TRACKING_LOSS_RAD
from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.tools import executors, sweeps

SWEEP = "misses"
INDEPENDENT = "independent"


def burst_label(burst: float | None) -> str:
    """The label of a burst length in tables: ``independent`` or ``bursts of B``."""
    return INDEPENDENT if burst is None else f"bursts of {burst:g}"


@dataclass(frozen=True)
class MissGrid:
    """Coordinates of the study: scenarios, rising miss rates, burst lengths (None:
    independent draws), seeds, and an optional shorter run length (s)."""

    scenarios: tuple[str, ...]
    rates: tuple[float, ...]
    bursts: tuple[float | None, ...]
    seeds: tuple[int, ...]
    duration_s: float | None = None


def full_miss_grid() -> MissGrid:
    """The grid of docs/comparison.md: every thesis scenario, 20 seeds."""
    return MissGrid(scenarios=tuple(sweeps.thesis_scenarios()),
                    rates=(0.002, 0.01, 0.05, 0.1, 0.2, 0.3, 0.5),
                    bursts=(None, 10.0), seeds=tuple(range(20)))


def reduced_miss_grid() -> MissGrid:
    """A few points on 1 s runs: the CI version of the same code."""
    return MissGrid(scenarios=("sim1_p1",), rates=(0.05, 0.5), bursts=(None, 10.0),
                    seeds=(0, 1), duration_s=1.0)


def study_controllers(specs: Sequence[sweeps.ControllerSpec]
                      ) -> tuple[sweeps.ControllerSpec, ...]:
    """The comparison's controllers and, after the thesis law, the thesis law on backward
    Euler (the default rule until the integration rule changed; the earlier realtime runs
    of docs/performance.md ran it)."""
    out: list[sweeps.ControllerSpec] = []
    for spec in specs:
        out.append(spec)
        if spec.type == "thesis_adaptive" and spec.from_scenario:
            out.append(sweeps.ControllerSpec(
                f"{spec.name}, euler_backward", spec.type, True,
                every_joint={**spec.every_joint, "integration": "euler_backward"}))
    return tuple(out)


@dataclass(frozen=True)
class Ladder:
    """One scenario, controller and burst length, up the grid's rates."""

    scenario: str
    spec: sweeps.ControllerSpec
    burst: float | None
    rates: tuple[float, ...]
    seeds: tuple[int, ...]
    duration_s: float | None = None

    def point(self, rate: float, seed: int) -> sweeps.SweepPoint:
        overrides: dict = {"timing.miss_rate": rate, "timing.miss_seed": seed}
        if self.burst is not None:
            overrides["timing.miss_burst"] = self.burst
        if self.duration_s is not None:
            overrides["timing.duration_s"] = self.duration_s
        return sweeps.SweepPoint(SWEEP, self.scenario, rate, overrides, seed,
                                 label=burst_label(self.burst))


def climb(ladder: Ladder) -> list[sweeps.CaseResult]:
    """Run a ladder: first the run without misses (rate 0; when it diverges, nothing
    else), then each rate over every seed until a rate at which some seed diverges."""
    clean, _ = sweeps.run_point(ladder.point(0.0, ladder.seeds[0]), ladder.spec)
    cases = [clean]
    if not survives(clean):
        return cases
    for rate in ladder.rates:
        at_rate = [sweeps.run_point(ladder.point(rate, seed), ladder.spec)[0]
                   for seed in ladder.seeds]
        cases += at_rate
        if not all(map(survives, at_rate)):
            break
    return cases


@functools.cache
def _tracking_loss_rad(scenario: str) -> float:
    try:
        return load_scenario(scenario).tracking_loss_rad
    except (FileNotFoundError, ValueError):  # rows of a scenario not known here
        return DEFAULT_TRACKING_LOSS_RAD


def survives(case: sweeps.CaseResult) -> bool:
    """Whether the run neither diverged nor lost its path (``|e|`` past its scenario's
    ``tracking_loss_rad``): a run far off the reference has not survived its misses."""
    return case.stable and not case.max_error_rad > _tracking_loss_rad(case.point.scenario)


def ladders(grid: MissGrid, specs: Sequence[sweeps.ControllerSpec]) -> list[Ladder]:
    return [Ladder(name, spec, burst, grid.rates, grid.seeds, grid.duration_s)
            for name in grid.scenarios for spec in specs for burst in grid.bursts]


def _runs_key(ladder: Ladder) -> str:
    """Equal for ladders whose runs are the same: the scenario without its name, prose
    and controller section, for a controller that brings its own gains."""
    if ladder.spec.from_scenario:
        physics = ladder.scenario
    else:
        raw = dict(load_scenario(ladder.scenario).raw)
        for key in ("name", "description", "thesis_figure", "expect_divergence",
                    "controller"):
            raw.pop(key, None)
        physics = json.dumps(raw, sort_keys=True)
    return json.dumps([physics, ladder.spec.name, ladder.burst])


def _renamed(cases: Sequence[sweeps.CaseResult], scenario: str) -> list[sweeps.CaseResult]:
    return [dataclasses.replace(c, point=dataclasses.replace(c.point, scenario=scenario))
            for c in cases]


def run_study(grid: MissGrid, specs: Sequence[sweeps.ControllerSpec], workers: int = 1,
              progress: Callable[[int, int], None] | None = None,
              executor: executors.Executor | None = None) -> list[sweeps.CaseResult]:
    """Every ladder of ``grid`` for ``specs``, in ``min(workers, MAX_WORKERS)`` processes
    or on ``executor``; each set of ladders with the same runs is run once."""
    every = ladders(grid, specs)
    keys = [_runs_key(ladder) for ladder in every]
    first: dict[str, Ladder] = {}
    for key, ladder in zip(keys, every):
        first.setdefault(key, ladder)
    tasks = list(first.values())
    workers = max(1, min(int(workers), sweeps.MAX_WORKERS))
    done: dict[str, list[sweeps.CaseResult]] = {}
    if executor is not None:
        tasks = []  # the executor runs them
        done = dict(zip(first, executor.run([executors.Task(
            climb, ladder, executors.point_key(key, ladder),
            f"{ladder.scenario} {ladder.spec.name} {burst_label(ladder.burst)}")
            for key, ladder in first.items()])))
    with (multiprocessing.get_context("spawn").Pool(workers) if workers > 1 and tasks
          else _Serial()) as pool:
        for k, (key, cases) in enumerate(zip(first, pool.imap(climb, tasks))):
            done[key] = cases
            if progress is not None:
                progress(k + 1, len(tasks))
    return [case for key, ladder in zip(keys, every)
            for case in _renamed(done[key], ladder.scenario)]


class _Serial:
    """``Pool``'s ``imap`` in this process, for one worker."""

    def __enter__(self) -> _Serial:
        return self

    def __exit__(self, *_exc: object) -> None:
        return None

    @staticmethod
    def imap(function: Callable, items: Sequence) -> map:
        return map(function, items)


@dataclass
class Survival:
    """What one ladder's runs say: the run without misses, and per rate the seeds run,
    diverged and the worst max |e| (rad) of the stable ones."""

    clean_stable: bool
    by_rate: dict[float, tuple[int, int, float]] = field(default_factory=dict)

    @property
    def survived(self) -> float | None:
        """Largest rate with no diverged seed there nor below; 0.0 when the first rate
        fails; None when the run diverges without misses."""
        if not self.clean_stable:
            return None
        best = 0.0
        for rate in sorted(self.by_rate):
            runs, diverged, _ = self.by_rate[rate]
            if diverged:
                break
            best = rate
        return best

    @property
    def first_failure(self) -> tuple[float, int, int] | None:
        """``(rate, diverged, runs)`` at the first rate with a diverged seed, if any."""
        for rate in sorted(self.by_rate):
            runs, diverged, _ = self.by_rate[rate]
            if diverged:
                return rate, diverged, runs
        return None


def survival(cases: Sequence[sweeps.CaseResult], scenario: str, controller: str,
             label: str) -> Survival | None:
    """The ``Survival`` of one ladder from the study's rows; None when it has none."""
    mine = [c for c in cases if c.point.sweep == SWEEP and c.point.scenario == scenario
            and c.controller == controller and c.point.label == label]
    if not mine:
        return None
    clean = [c for c in mine if c.point.value == 0.0]
    out = Survival(all(map(survives, clean)))
    for rate in sorted({c.point.value for c in mine if c.point.value > 0.0}):
        group = [c for c in mine if c.point.value == rate]
        stable = [c.max_error_rad for c in group if survives(c)]
        out.by_rate[rate] = (len(group), len(group) - len(stable),
                             max(stable, default=math.inf))
    return out


def _survival_cell(item: Survival | None) -> str:
    if item is None:
        return "-"
    if item.survived is None:
        return "div at 0"
    failure = item.first_failure
    text = f"{item.survived:g}"
    if failure is not None:
        rate, diverged, runs = failure
        text += f" ({diverged}/{runs} div at {rate:g})"
    return text


def survival_table(cases: Sequence[sweeps.CaseResult], grid: MissGrid,
                   controllers: Sequence[str]) -> str:
    """Markdown: per scenario and burst length, each controller's largest miss rate
    survived over every seed, and where it first failed."""
    lines = ["| scenario | misses | " + " | ".join(controllers) + " |",
             "|" + "---|" * (len(controllers) + 2)]
    for scenario in grid.scenarios:
        for burst in grid.bursts:
            label = burst_label(burst)
            cells = [_survival_cell(survival(cases, scenario, name, label))
                     for name in controllers]
            lines.append(f"| {scenario} | {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
