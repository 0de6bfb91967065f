"""The ROS loop's speed, each figure beside its bare transport (the same topology with empty
callbacks) measured in the same run:

- lockstep ``sim4_all``, one process per node, against the bare transport's processes
  (A-B-A rounds), and through the bring-up with its collector;
- the same composed (``arm_container``: every node in one process) against the in-process
  bare transport, in interleaved rounds;
- realtime at 1 kHz and 500 Hz, one process per node, and composed at 1 kHz (runs of
  ``--composed-realtime-s``), each beside its bare transport in the same mode;
- against the number of joints (two-link ``sim4_all``, six-joint ``puma6_all``, the
  seven-joint Panda ``panda_p3``): lockstep one process per node and composed, realtime
  composed at 1 kHz, each beside the bare transport with as many controllers, where a
  composed step's CPU goes (plant dynamics, laws, messages), and the table of the cost
  per joint-step;
- the controller's compute time per step outside ROS.

The bare transport publishes and takes plain rclpy message objects; each lockstep part
also runs it with the nodes' own serialized wire (``--serialized``), the transport with the
message layer's cost taken out as the nodes take it out, and gives the ratio against both.

    .venv/bin/python benchmarks/ros_lockstep_benchmark.py [--rounds 5] [--steps 3000]
    .venv/bin/python benchmarks/ros_lockstep_benchmark.py --composed-only
    .venv/bin/python benchmarks/ros_lockstep_benchmark.py --joints-only [--update-doc]
    .venv/bin/python benchmarks/ros_lockstep_benchmark.py --joints-only --rounds 1 --runs 1 \\
        --seconds 2     # a short check

Prints figures and ratios (no assertions). With ``--update-doc`` each part that ran writes
its record, ``benchmarks/results/<part>.json`` (``lockstep``, ``realtime``, ``composed``,
``joints``), and the blocks of docs/performance.md that read it. Its last lines are the
composed lockstep figure and, with the joints part, two lines per arm size. It uses its own
ROS_DOMAIN_ID (default 222) on localhost.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import numpy as np
from loop_runs import RunFailed, alone, bare_limit, system_run
from performance_tables import command_line, run_started, write_record

from adaptive_joint_ctrl.core.law import AdaptiveJointLaw, AdaptiveLawConfig, JointSample
from adaptive_joint_ctrl.core.reference import CycloidReference
from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.core.simulation import ClosedLoop
from adaptive_joint_ctrl.core.trajectory import Trajectory
from adaptive_joint_ctrl.runtime import scheduling

HERE = Path(__file__).resolve().parent
# The arms of the joints part (joint_scaling.py): 2, 6 and 7 joints.
JOINT_ARMS = ("sim4_all", "puma6_all", "panda_p3")


def law_compute_us(n_steps: int = 3000, repeats: int = 5, evict: bool = False
                   ) -> tuple[float, float]:
    """p50 and p99 of one controller step outside ROS: reference lookup plus law.

    ``evict`` runs, between steps and untimed, what a loaded node does between two of
    its steps to the caches: reads 32 MB and runs unrelated Python (a JSON dump). Each
    step then starts cold, as it does in the node.
    """
    ref = CycloidReference(-1.5707963267948966, 0.0, 1.0)
    table = Trajectory.from_samples([k * 1_000_000 for k in range(n_steps + 1)],
                                    [ref.sample(k * 0.001) for k in range(n_steps + 1)])
    junk = np.ones(4 * 1024 * 1024)
    other = {str(i): [i, str(i)] for i in range(20000)}
    timings = []
    for _ in range(repeats if not evict else 1):
        law = AdaptiveJointLaw(AdaptiveLawConfig())
        for k in range(n_steps):
            if evict:
                junk.sum()
                json.dumps(other)
            start = time.perf_counter_ns()
            r = table.sample(k * 1_000_000)
            law.compute(JointSample(-1.57 + 1e-4 * k, 0.01, r.position, r.velocity,
                                    r.acceleration), 0.001)
            timings.append(time.perf_counter_ns() - start)
    timings.sort()
    return timings[len(timings) // 2] / 1e3, timings[int(0.99 * len(timings))] / 1e3


def lockstep_rounds(rounds: int, n_steps: int, joints: list[str]) -> dict[str, object]:
    """Each round runs the bare transport before and after the system (A-B-A): the
    machine's speed drifts within minutes, and the mean of the two brackets the run.
    Returns the record's figures, one value per round (empty if every round failed)."""
    system, bare, floor, bringup = [], [], [], []
    plant_cpu, bare_cpu_per_round = [], []
    for round_ in range(rounds):
        bare_run = bare_limit(n_steps, joints)
        try:
            run = alone("sim4_all", n_steps / 1000.0)
        except RunFailed as failure:
            print(f"round {round_ + 1}: FAILED, left out: {failure}", flush=True)
            continue
        system.append(run["steps_per_wall_s"])
        bare_after = bare_limit(n_steps, joints)
        floor.append(bare_limit(n_steps, joints, serialized=True)["steps_per_wall_s"])
        bare.append(0.5 * (bare_run["steps_per_wall_s"] + bare_after["steps_per_wall_s"]))
        bare_cpu = 0.5 * (bare_run["process_cpu_us_per_step"]
                          + bare_after["process_cpu_us_per_step"])
        plant_cpu.append(run["process_cpu_us_per_step"])
        bare_cpu_per_round.append(bare_cpu)
        diag = system_run("sim4_all", n_steps / 1000.0, "lockstep")
        bringup.append(float(diag["steps_per_wall_s"]))
        print(f"round {round_ + 1}: processes {system[-1]:.0f} steps/s, bare transport "
              f"{bare_run['steps_per_wall_s']:.0f} before and "
              f"{bare_after['steps_per_wall_s']:.0f} after, ratio {system[-1] / bare[-1]:.2f} "
              f"(serialized bare {floor[-1]:.0f}, ratio {system[-1] / floor[-1]:.2f}); "
              f"plant process CPU per step {run['process_cpu_us_per_step']:.0f} us (bare "
              f"{bare_cpu:.0f} us); bring-up with its collector {bringup[-1]:.0f} steps/s; "
              + "; ".join(f"{k} {v}" for k, v in diag.items() if "compute" in k), flush=True)
    if not system:
        print("lockstep sim4_all, a process per node: every round failed", flush=True)
        return {}
    s, b = statistics.median(system), statistics.median(bare)
    ratios = [x / y for x, y in zip(system, bare)]
    print(f"lockstep sim4_all, a process per node: median {s:.0f} steps/s = {s / 1000:.2f}x "
          f"real time; bare transport median {b:.0f} steps/s; ratio per round "
          f"{min(ratios):.2f} to {max(ratios):.2f}, median {statistics.median(ratios):.2f} "
          f"(target >= 0.8); against the serialized bare transport, median "
          f"{statistics.median(x / y for x, y in zip(system, floor)):.2f}; "
          f"bring-up with its collector: median "
          f"{statistics.median(bringup):.0f} steps/s", flush=True)
    return {"scenario": "sim4_all", "steps": n_steps, "rounds": len(system),
            "steps_per_s": system, "bare_steps_per_s": bare, "ratio": ratios,
            "serialized_steps_per_s": floor,
            "serialized_ratio": [x / y for x, y in zip(system, floor)],
            "plant_cpu_us": plant_cpu, "bare_plant_cpu_us": bare_cpu_per_round,
            "bringup_steps_per_s": bringup}


def composed_lockstep_rounds(rounds: int, n_steps: int, joints: list[str],
                             scenario: str = "sim4_all", figures: dict | None = None) -> str:
    """Interleaved rounds, the order rotated every round: ``arm_container`` alone, the
    in-process bare transport (plain rclpy messages: the yardstick of the ratio) and the
    same with the nodes' serialized wire. Returns the closing line (printed last by
    ``main``); fills ``figures`` with the record's, one value per round."""
    order = ("bare", "composed", "serialized")
    composed, ratios, floor_ratios = [], [], []
    per_round: dict[str, list[float]] = {key: [] for key in (
        "bare_steps_per_s", "serialized_steps_per_s", "cpu_us", "bare_cpu_us",
        "serialized_cpu_us")}
    for round_ in range(rounds):
        runs = {}
        for kind in order[round_ % 3:] + order[:round_ % 3]:
            runs[kind] = (alone(scenario, n_steps / 1000.0, composed=True)
                          if kind == "composed" else
                          bare_limit(n_steps, joints, composed=True,
                                     serialized=kind == "serialized"))
        composed.append(runs["composed"]["steps_per_wall_s"])
        ratios.append(composed[-1] / runs["bare"]["steps_per_wall_s"])
        floor_ratios.append(composed[-1] / runs["serialized"]["steps_per_wall_s"])
        for key, kind in (("", "composed"), ("bare_", "bare"), ("serialized_", "serialized")):
            per_round[f"{key}cpu_us"].append(runs[kind]["process_cpu_us_per_step"])
            if kind != "composed":
                per_round[f"{key}steps_per_s"].append(runs[kind]["steps_per_wall_s"])
        print(f"composed round {round_ + 1}: arm_container {composed[-1]:.0f} steps/s, "
              f"{runs['composed']['process_cpu_us_per_step']:.0f} us of CPU per step; "
              f"in-process bare transport {runs['bare']['steps_per_wall_s']:.0f} steps/s, "
              f"{runs['bare']['process_cpu_us_per_step']:.0f} us; ratio {ratios[-1]:.2f}; "
              f"serialized {runs['serialized']['steps_per_wall_s']:.0f} steps/s, "
              f"{runs['serialized']['process_cpu_us_per_step']:.0f} us; ratio "
              f"{floor_ratios[-1]:.2f}", flush=True)
    median = statistics.median(composed)
    if figures is not None:
        figures.update({"scenario": scenario, "steps": n_steps, "rounds": rounds,
                        "steps_per_s": composed, "ratio": ratios,
                        "serialized_ratio": floor_ratios, **per_round})
    print(f"composed lockstep {scenario}: ratio {statistics.median(floor_ratios):.2f} of the "
          "in-process bare transport with the nodes' serialized wire", flush=True)
    return (f"composed lockstep {scenario}: median {median:.0f} steps/s = {median / 1000:.2f}x "
            f"real time; ratio {statistics.median(ratios):.2f} of the in-process bare "
            "transport")


def composed_realtime_runs(scenario: str, runs: int, seconds: float, joints: list[str],
                           priorities: list[int]) -> dict[str, object]:
    """``runs`` interleaved rounds at 1 kHz, the order rotated every round:
    ``arm_container`` realtime, and the in-process bare transport on the same timer with
    plain rclpy messages and with the nodes' serialized wire; the median miss rate of
    each. Returns the record's figures, one value per run."""
    n_ticks = int(round(seconds * 1000))
    labels = {"composed": "arm_container", "bare": "in-process bare transport",
              "serialized": "in-process bare transport, serialized"}
    order = tuple(labels)
    record: dict[str, object] = {"scenario": scenario, "runs": runs, "seconds": seconds,
                                 "by_priority": {}}
    cpu_ms: dict[str, list[float]] = {"composed": [], "serialized": []}
    for priority in priorities:
        policy = f"SCHED_FIFO {priority}" if priority else "default scheduler"
        rates: dict[str, list[float]] = {kind: [] for kind in labels}
        record["by_priority"][str(priority)] = rates
        for run in range(runs):
            for kind in order[run % 3:] + order[:run % 3]:
                figures = (alone(scenario, seconds, "realtime", 0.001,
                                 realtime_priority=priority, composed=True)
                           if kind == "composed" else
                           bare_limit(n_ticks, joints, 0.001, priority, composed=True,
                                      serialized=kind == "serialized"))
                rates[kind].append(figures["deadline_miss_rate"])
                if kind in cpu_ms:
                    cpu_ms[kind].append(figures["process_cpu_us_per_step"] / 1000.0)
                print(realtime_row(f"composed realtime 1 kHz {scenario} run {run + 1}, "
                                   f"{labels[kind]}, {policy}", figures), flush=True)
        composed, bare, floor = (statistics.median(rates[k]) for k in labels)
        print(f"composed realtime 1 kHz {scenario}, {policy}: median deadline-miss rate "
              f"{composed:.4f} over {runs} runs of {seconds:g} s (target <= 0.01); in-process "
              f"bare transport {bare:.4f}; " + (f"{composed / bare:.2f}x the bare's (target "
                                                 "<= 2x)" if bare else "the bare missed none")
              + f"; serialized bare transport {floor:.4f}", flush=True)
    record["cpu_ms_per_tick"] = cpu_ms
    return record


def offline_split(scenario_name: str, n_steps: int) -> tuple[float, float]:
    """Hot us per step of the plant's dynamics (``PlantStepper.advance``) and of every
    joint's law, offline, in this process."""
    scenario = load_scenario(scenario_name, {"timing.duration_s": n_steps / 1000.0})
    loop = ClosedLoop(scenario)
    plant, controller = loop.plant, loop.controller
    dynamics = laws = 0
    for _ in range(n_steps):
        t = plant.time_s
        refs = [ref.sample(t) for ref in scenario.references]
        started = time.perf_counter_ns()
        outputs = controller.compute(t, plant.positions(), plant.velocities(), refs,
                                     plant.period_s)
        middle = time.perf_counter_ns()
        plant.advance([o.effort for o in outputs])
        dynamics += time.perf_counter_ns() - middle
        laws += middle - started
    return dynamics / n_steps / 1e3, laws / n_steps / 1e3


# The arms of the joints part: two (the two-link arm, compiled RK4), six (the PUMA 560 on
# Pinocchio) and seven joints (the Panda of example-robot-data on Pinocchio).

def run_length_refusal(args: argparse.Namespace) -> str:
    """Why a run length of ``args`` is shorter than a scenario it runs allows (its
    disturbances fall outside the run), or ``""``."""
    from joint_scaling import REALTIME_SCENARIO

    lengths = [("--steps", args.steps / 1000.0, "sim4_all"),
               ("--realtime-s", args.realtime_s, args.realtime_scenario),
               ("--seconds", args.composed_realtime_s, args.realtime_scenario)]
    for name in args.arms.split(","):
        lengths += [("--steps", args.steps / 1000.0, name),
                    ("--seconds", args.composed_realtime_s, REALTIME_SCENARIO.get(name, name))]
    for option, seconds, scenario in lengths:
        try:
            load_scenario(scenario, {"timing.duration_s": seconds})
        except ValueError as error:
            return f"{option} {seconds:g} s: {error}"
    return ""


def realtime_row(label: str, figures: dict[str, float]) -> str:
    return (f"{label}: {figures['steps_per_wall_s']:.0f} ticks/s, deadline-miss rate "
            f"{figures['deadline_miss_rate']:.4f}, latency p50/p99/max "
            f"{figures['latency_us_p50']:.0f}/{figures['latency_us_p99']:.0f}/"
            f"{figures['latency_us_max']:.0f} us, plant process CPU "
            f"{figures['process_cpu_us_per_step']:.0f} us per tick"
            + ("; the run diverged" if figures.get("diverged") else ""))


def realtime_rounds(scenario: str, seconds: float, periods: list[float],
                    joints: list[str], priorities: list[int]) -> dict[str, object]:
    """A process per node and its bare transport at each period and scheduler, and the
    bring-up at 1 kHz; returns the record's figures by period and priority."""
    by_period: dict[str, dict[str, dict[str, dict[str, float]]]] = {}
    for period in periods:
        n_ticks = int(round(seconds / period))
        rate = f"{1 / period:.0f} Hz"
        for priority in priorities:
            policy = f"SCHED_FIFO {priority}" if priority else "default scheduler"
            runs = by_period.setdefault(str(period), {}).setdefault(str(priority), {})
            runs["bare"] = bare_limit(n_ticks, joints, period, priority)
            print(realtime_row(f"realtime {rate}, bare transport, {policy}", runs["bare"]),
                  flush=True)
            runs["nodes"] = alone(scenario, seconds, "realtime", period,
                                  realtime_priority=priority)
            print(realtime_row(f"realtime {rate}, {scenario}, a process per node, {policy}",
                               runs["nodes"]), flush=True)
    for priority in priorities:
        policy = f"SCHED_FIFO {priority}" if priority else "default scheduler"
        label = f"realtime 1 kHz {scenario} through the bring-up (+ collector), {policy}"
        try:
            rt = system_run(scenario, seconds, "realtime", priority)
        except RuntimeError as failed:  # a figure of its own: say it, and go on
            print(f"{label}: the bring-up failed: {failed}", flush=True)
            continue
        by_period.setdefault("0.001", {}).setdefault(str(priority), {})["bringup"] = {
            "deadline_miss_rate": float(rt["deadline_miss_rate"])}
        print(f"{label}: "
              f"{rt['steps']} steps, state {rt.get('state')}, deadline misses "
              f"{rt['deadline_misses']} (rate {rt['deadline_miss_rate']}), latency "
              f"p50/p99/max {rt['latency_us_p50']}/{rt['latency_us_p99']}/"
              f"{rt['latency_us_max']} us; "
              + "; ".join(f"{k} {v}" for k, v in rt.items() if "compute" in k), flush=True)
    return {"scenario": scenario, "seconds": seconds, "priority": max(priorities),
            "periods": by_period}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--realtime-s", type=float, default=3.0)
    parser.add_argument("--realtime-periods", default="0.001,0.002",
                        help="comma-separated control periods of the realtime runs, s")
    parser.add_argument("--composed-realtime-runs", "--runs", type=int, default=5)
    parser.add_argument("--composed-realtime-s", "--seconds", type=float, default=10.0,
                        help="length of each composed realtime run, s")
    parser.add_argument("--arms", default=",".join(JOINT_ARMS),
                        help="comma-separated scenarios of the joints part")
    parser.add_argument("--update-doc", action="store_true",
                        help="write each part's record (benchmarks/results/) and the blocks "
                        "of docs/performance.md that read it")
    # sim1_p1's thesis gains are at the sampled-data limit at 1 ms (docs/comparison.md):
    # the efforts a deadline miss holds one more period are enough to make it diverge.
    # sim1_p3 has the margin to run to the end, so its miss rate is over the whole run.
    parser.add_argument("--realtime-scenario", default="sim1_p3")
    parts = parser.add_mutually_exclusive_group()
    parts.add_argument("--lockstep-only", action="store_true",
                       help="only the lockstep rounds, a process per node")
    parts.add_argument("--realtime-only", action="store_true",
                       help="only the realtime runs, a process per node, and the "
                       "controller step outside ROS")
    parts.add_argument("--composed-only", action="store_true",
                       help="only the composed lockstep rounds and realtime runs")
    parts.add_argument("--joints-only", action="store_true",
                       help="only the throughput against the number of joints")
    parser.add_argument("--realtime-priority", type=int, default=50,
                        help="SCHED_FIFO priority of the realtime runs repeated under it "
                        "(0: only the default scheduler); skipped where not permitted")
    args = parser.parse_args()
    refused = run_length_refusal(args)
    if refused:
        parser.error(refused)
    os.environ.setdefault("ROS_DOMAIN_ID", "222")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()}", flush=True)
    started, records = run_started(), {}
    joints = list(load_scenario("sim4_all").joint_names)
    only = args.lockstep_only or args.realtime_only or args.composed_only or args.joints_only
    priorities = [0]
    if args.realtime_priority and scheduling.fifo_permitted(args.realtime_priority):
        priorities.append(args.realtime_priority)
    elif args.realtime_priority:
        print(f"SCHED_FIFO {args.realtime_priority} is not permitted here: those runs "
              "are skipped", flush=True)
    if args.lockstep_only or not only:
        records["lockstep"] = lockstep_rounds(args.rounds, args.steps, joints)
    if args.realtime_only or not only:
        realtime = realtime_rounds(args.realtime_scenario, args.realtime_s,
                                   [float(p) for p in args.realtime_periods.split(",")],
                                   joints, priorities)
        p50, p99 = law_compute_us()
        print(f"controller step (lookup + law) outside ROS: p50 {p50:.2f} us, "
              f"p99 {p99:.2f} us (target < 20 us)")
        cold_p50, cold_p99 = law_compute_us(n_steps=1500, evict=True)
        print(f"the same, caches evicted before each step (as in a loaded node): p50 "
              f"{cold_p50:.2f} us, p99 {cold_p99:.2f} us", flush=True)
        realtime["controller_step_us"] = {"hot": {"p50": p50, "p99": p99},
                                          "evicted": {"p50": cold_p50, "p99": cold_p99}}
        records["realtime"] = realtime
    closing_lines = []
    if args.joints_only or not only:
        from joint_scaling import joint_scaling  # it imports this module's run helpers
        closing_lines = joint_scaling(args, priorities)
    if args.composed_only or not only:
        composed = {"realtime": composed_realtime_runs(
            args.realtime_scenario, args.composed_realtime_runs, args.composed_realtime_s,
            joints, priorities), "lockstep": {}}
        closing = composed_lockstep_rounds(args.rounds, args.steps, joints,
                                           figures=composed["lockstep"])
        closing_lines.insert(0, closing)
        records["composed"] = composed
    print(f"machine at the end: load average {os.getloadavg()}", flush=True)
    if args.update_doc:
        for part, figures in records.items():
            if figures:  # a part whose every round failed keeps its last record
                write_record(part, command_line("ros_lockstep_benchmark.py"), started,
                             figures)
    for line in closing_lines:
        print(line, flush=True)


if __name__ == "__main__":
    main()
