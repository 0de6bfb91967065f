"""Speed of the numerical core on ``sim4_all`` (a benchmark, not a test).

Prints, for the best of several repeats (the machine may be shared, so the minimum is the
figure least disturbed by other load):

- offline simulated seconds per wall second of ``simulate()``;
- wall time per control step, mean and p50 / p99 of a per-step timing of
  ``ClosedLoop.step`` (controller, disturbances and 4 RK4 substeps);
- controller-only compute time per step: ``AdaptiveJointLaw.update`` p50 / p99, fed with
  the errors and reference accelerations of a real ``sim4_all`` run;
- the same for one plant period alone (``PlantStepper.advance``, replaying the efforts
  of that run).

Usage::

    .venv/bin/python benchmarks/core_benchmark.py [--repeats 5] [--scenario sim4_all]

Per-call timings include the cost of two ``time.perf_counter_ns`` calls, which is printed
too so it can be subtracted by eye. ``--update-doc`` writes the figures as
``benchmarks/results/core.json`` and the block of docs/performance.md that reads it.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable, Sequence

import numpy as np
from performance_tables import command_line, run_started, write_record

from adaptive_joint_ctrl.core.law import AdaptiveJointLaw
from adaptive_joint_ctrl.core.scenario import Scenario, load_scenario
from adaptive_joint_ctrl.core.simulation import ClosedLoop, SimulationResult, simulate


def _percentiles_us(samples_ns: Sequence[int]) -> tuple[float, float, float]:
    """Mean, p50 and p99 of nanosecond samples, in microseconds."""
    values = np.asarray(samples_ns, dtype=float) / 1e3
    return float(values.mean()), float(np.percentile(values, 50)), float(
        np.percentile(values, 99))


def time_simulate(scenario: Scenario, repeats: int) -> tuple[float, float]:
    """Best wall time and best CPU time of ``simulate(scenario)`` over ``repeats`` runs, s.

    The CPU time (``time.process_time``) is less disturbed by other processes on a shared
    machine than the wall time.
    """
    best_wall = best_cpu = float("inf")
    for _ in range(repeats):
        start_wall, start_cpu = time.perf_counter(), time.process_time()
        simulate(scenario)
        best_cpu = min(best_cpu, time.process_time() - start_cpu)
        best_wall = min(best_wall, time.perf_counter() - start_wall)
    return best_wall, best_cpu


def time_steps(scenario: Scenario, repeats: int) -> tuple[float, float, float]:
    """Per-step timing of ``ClosedLoop.step``: the repeat with the lowest p50, in us."""
    n_steps = scenario.timing.n_steps
    loops = [ClosedLoop(scenario)]

    def one_step() -> object:
        if loops[-1].plant.step_index >= n_steps:  # a fresh run for each repeat
            loops[-1] = ClosedLoop(scenario)
        return loops[-1].step()

    return time_calls(one_step, n_steps, repeats)


def law_inputs(scenario: Scenario, result: SimulationResult
               ) -> list[tuple[float, float, float]]:
    """``(e, edot, acc_ref)`` of the first joint, step by step, from a recorded run."""
    e = result.theta_r[:, 0] - result.theta[:, 0]
    edot = result.thetadot_r[:, 0] - result.thetadot[:, 0]
    acc = [scenario.references[0].sample(float(t)).acceleration for t in result.t]
    return [(float(a), float(b), float(c)) for a, b, c in zip(e, edot, acc)]


def time_calls(call: Callable[[], object], n_calls: int, repeats: int
               ) -> tuple[float, float, float]:
    """Per-call timing of ``call``: the repeat with the lowest p50, in us."""
    best: tuple[float, float, float] | None = None
    clock = time.perf_counter_ns
    for _ in range(repeats):
        samples = []
        for _ in range(n_calls):
            start = clock()
            call()
            samples.append(clock() - start)
        stats = _percentiles_us(samples)
        if best is None or stats[1] < best[1]:
            best = stats
    assert best is not None
    return best


def time_law(scenario: Scenario, result: SimulationResult, repeats: int
             ) -> tuple[float, float, float]:
    """Per-call timing of ``AdaptiveJointLaw.update`` on recorded inputs, in us."""
    inputs = law_inputs(scenario, result)
    dt = scenario.timing.control_period_s
    law = AdaptiveJointLaw()
    feed = iter(inputs * (repeats + 1))

    def one_update() -> object:
        e, edot, acc = next(feed)
        return law.update(e, edot, acc, dt)

    return time_calls(one_update, len(inputs), repeats)


def time_plant(scenario: Scenario, result: SimulationResult, repeats: int
               ) -> tuple[float, float, float]:
    """Per-call timing of one ``PlantStepper.advance`` replaying recorded efforts, in us."""
    plant = ClosedLoop(scenario).plant
    efforts = [tuple(float(u) for u in row) for row in result.effort]

    def one_period() -> object:
        if plant.step_index >= len(efforts):
            plant.reset()
        return plant.advance(efforts[plant.step_index])

    return time_calls(one_period, len(efforts), repeats)


def timer_overhead_us() -> float:
    """Median cost of two back-to-back ``perf_counter_ns`` calls, us."""
    clock = time.perf_counter_ns
    samples = []
    for _ in range(20000):
        start = clock()
        samples.append(clock() - start)
    return statistics.median(samples) / 1e3


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="sim4_all")
    parser.add_argument("--repeats", type=int, default=5,
                        help="runs per figure; the best is reported (default 5)")
    parser.add_argument("--update-doc", action="store_true",
                        help="write benchmarks/results/core.json and its block of "
                        "docs/performance.md")
    args = parser.parse_args(argv)
    started = run_started()
    scenario = load_scenario(args.scenario)
    timing = scenario.timing
    wall, cpu = time_simulate(scenario, args.repeats)
    print(f"scenario {scenario.name}: {timing.n_steps} steps of "
          f"{timing.control_period_s * 1e3:g} ms, {timing.plant_substeps} RK4 substeps; "
          f"best of {args.repeats} runs")
    print(f"simulate(): {wall:.3f} s wall ({cpu:.3f} s CPU) for {timing.duration_s:g} s "
          f"simulated = {timing.duration_s / wall:.1f} simulated s per wall s "
          f"({wall / timing.n_steps * 1e6:.1f} us per step, recording included)")
    result = simulate(scenario)
    rows = (
        ("ClosedLoop.step", time_steps(scenario, args.repeats)),
        ("AdaptiveJointLaw.update", time_law(scenario, result, args.repeats)),
        ("PlantStepper.advance", time_plant(scenario, result, args.repeats)),
    )
    for label, (mean, p50, p99) in rows:
        print(f"{label:<24} mean {mean:7.2f} us  p50 {p50:7.2f} us  p99 {p99:7.2f} us")
    period_us = timing.control_period_s * 1e6
    print(f"one offline step uses {rows[0][1][1] / period_us:.1%} (p50) and "
          f"{rows[0][1][2] / period_us:.1%} (p99) of a {period_us:g} us control period")
    overhead = timer_overhead_us()
    print(f"timer overhead (included above): {overhead:.2f} us per sample")
    if args.update_doc:
        write_record("core", command_line("core_benchmark.py", list(argv or sys.argv[1:])),
                     started,
                     {"scenario": scenario.name, "steps": timing.n_steps,
                      "repeats": args.repeats, "wall_s": wall, "cpu_s": cpu,
                      "simulated_s_per_wall_s": timing.duration_s / wall,
                      "calls": [{"label": label, "mean": mean, "p50": p50, "p99": p99}
                                for label, (mean, p50, p99) in rows],
                      "timer_overhead_us": overhead})


if __name__ == "__main__":
    main()
