"""Lockstep throughput of the distributed system beside the bare transport limit, the
realtime mode at 1 kHz and 500 Hz beside the bare transport in the same mode, and the
controller's compute time per step.

    .venv/bin/python benchmarks/ros_lockstep_benchmark.py [--rounds 5] [--steps 3000]

Prints figures and ratios (no assertions): see docs/performance.md. It uses its own
ROS_DOMAIN_ID (default 222) on localhost.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from adaptive_joint_ctrl.bringup.run import BringUp
from adaptive_joint_ctrl.bringup.supervision import (
    Child,
    realtime_record_depth,
    start_child,
    stop_children,
    system_commands,
    system_nodes,
)
from adaptive_joint_ctrl.core.law import AdaptiveJointLaw, AdaptiveLawConfig, JointSample
from adaptive_joint_ctrl.core.reference import CycloidReference
from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.core.trajectory import Trajectory
from adaptive_joint_ctrl.interface.params_files import write_params_file
from adaptive_joint_ctrl.runtime import scheduling

HERE = Path(__file__).resolve().parent


def bare_limit(n_steps: int, joints: list[str], period_s: float | None = None,
               realtime_priority: int = 0) -> dict[str, float]:
    """The empty-callback topology's figures (``ros_bare_transport.py``): lockstep, or
    realtime on a ``period_s`` timer, under ``SCHED_FIFO`` if ``realtime_priority``.
    Keys as printed by its plant."""
    script = [sys.executable, str(HERE / "ros_bare_transport.py")]
    if realtime_priority:
        script += ["--realtime-priority", str(realtime_priority)]
    if period_s is not None:  # as the bring-up sets the nodes' record_depth
        script += ["--record-depth", str(realtime_record_depth(n_steps))]
    children = [Child(j, subprocess.Popen([*script, "controller", j]),
                      Path(os.devnull)) for j in joints]
    role = ["plant", str(n_steps)] if period_s is None else [
        "plant-realtime", str(n_steps), str(period_s)]
    try:
        out = subprocess.run([*script, *role, *joints],
                             capture_output=True, text=True, timeout=600).stdout
    finally:
        stop_children(children)
    return {key: float(value) for key, value in
            (item.split("=") for item in out.split() if "=" in item)}


def closing_figures(line: str) -> dict[str, float]:
    """The plant's closing log line to its figures (see PlantSimNode._finish)."""
    patterns = {"steps_per_wall_s": r"\((\d+) steps per wall second",
                "process_cpu_us_per_step": r"(\d+) us of process CPU per step",
                "deadline_miss_rate": r"\(rate ([\d.]+)\)",
                "latency_us": r"latency p50/p99/max ([\d.]+/[\d.]+/[\d.]+) us"}
    figures: dict[str, float] = {"diverged": float(line.startswith("diverged"))}
    for key, pattern in patterns.items():
        found = re.search(pattern, line)
        if found and key == "latency_us":
            for q, value in zip(("p50", "p99", "max"), found.group(1).split("/")):
                figures[f"latency_us_{q}"] = float(value)
        elif found:
            figures[key] = float(found.group(1))
    return figures


# The line each node logs once its participant exists (see the nodes' constructors).
STARTED_LINE = {"reference_generator": "reference points", "plant_sim": " plant, joints "}


def wait_for_line(log: Path, text: str, timeout_s: float) -> str:
    """The first line of ``log`` that contains ``text``, polled until ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if log.exists():
            for line in log.read_text().splitlines():
                if text in line:
                    return line
        time.sleep(0.05)
    raise RuntimeError(f"{log.name} did not log {text!r} within {timeout_s} s")


def four_processes(name: str, duration: float, mode: str = "lockstep",
                   period_s: float | None = None, plant_step: str = "auto",
                   realtime_priority: int = 0) -> dict[str, float]:
    """Reference, two controllers and plant alone (no reader other than the controllers:
    the topology of the bare limit): the figures of the plant's closing log line.
    ``plant_step`` is the plant's RK4 (``auto``, ``compiled`` or ``python``);
    ``realtime_priority`` the controllers' and plant's ``SCHED_FIFO`` priority."""
    overrides = {"timing.duration_s": duration}
    if period_s is not None:
        overrides["timing.control_period_s"] = period_s
    scenario = load_scenario(name, overrides)
    with tempfile.TemporaryDirectory() as out:
        params = write_params_file(scenario, Path(out) / "params.yaml")
        children = []
        try:
            nodes = system_nodes(scenario, mode, 0, realtime_priority)
            for child_name, command in system_commands(nodes, params):
                # The last value of a parameter wins: no bring-up starts or activates them.
                command = [*command, "-p", "autostart:=true"]
                if child_name == "plant_sim":
                    command += ["-p", f"plant_step:={plant_step}"]
                children.append(start_child(child_name, command, Path(out) / "logs"))
                # One participant at a time (docs/ros_interface.md): the next starts once
                # this one has logged from its constructor.
                wait_for_line(Path(out) / "logs" / f"{child_name}.log",
                              STARTED_LINE.get(child_name, "active: answering"), 60.0)
            closing = wait_for_line(Path(out) / "logs" / "plant_sim.log", " steps per wall "
                                    "second", 120.0)
            return closing_figures(re.search(r"(finished|diverged).*", closing).group(0))
        finally:
            stop_children(children)


def system_run(name: str, duration: float, mode: str, realtime_priority: int = 0
               ) -> dict[str, str]:
    scenario = load_scenario(name, {"timing.duration_s": duration})
    with tempfile.TemporaryDirectory() as out:
        bringup = BringUp(scenario, Path(out), timing_mode=mode, record_bag=False,
                          timeout_s=900.0, log=lambda _m: None,
                          realtime_priority=realtime_priority)
        bringup.run()
    values = dict(bringup.record.plant_diagnostics)
    for node, diag in bringup.record.node_diagnostics.items():
        for figure in ("compute_us", "compute_cpu_us"):
            if f"{figure}_p50" in diag:
                values[f"{node} {figure} p50/p99"] = (f"{diag[f'{figure}_p50']}/"
                                                      f"{diag[f'{figure}_p99']}")
    return values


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


def lockstep_rounds(rounds: int, n_steps: int, joints: list[str]) -> None:
    """Each round runs the bare transport before and after the system (A-B-A): the
    machine's speed drifts within minutes, and the mean of the two brackets the run."""
    system, python_step, bare, bringup = [], [], [], []
    for round_ in range(rounds):
        bare_run = bare_limit(n_steps, joints)
        run = four_processes("sim4_all", n_steps / 1000.0)
        system.append(run["steps_per_wall_s"])
        bare_after = bare_limit(n_steps, joints)["steps_per_wall_s"]
        bare.append(0.5 * (bare_run["steps_per_wall_s"] + bare_after))
        python_step.append(four_processes("sim4_all", n_steps / 1000.0,
                                          plant_step="python")["steps_per_wall_s"])
        diag = system_run("sim4_all", n_steps / 1000.0, "lockstep")
        bringup.append(float(diag["steps_per_wall_s"]))
        step = diag.get("plant_step", "?")
        print(f"round {round_ + 1}: 4-process system {system[-1]:.0f} steps/s ({step} RK4; "
              f"{python_step[-1]:.0f} with the Python RK4), bare "
              f"transport {bare_run['steps_per_wall_s']:.0f} before and {bare_after:.0f} "
              f"after, mean {bare[-1]:.0f} steps/s, ratio {system[-1] / bare[-1]:.2f} (Python "
              f"RK4 {python_step[-1] / bare[-1]:.2f}); plant process CPU per step "
              f"{run['process_cpu_us_per_step']:.0f} us (bare "
              f"{bare_run['process_cpu_us_per_step']:.0f} us); full bring-up (+ collector "
              f"process) {bringup[-1]:.0f} steps/s; "
              + "; ".join(f"{k} {v}" for k, v in diag.items() if "compute" in k), flush=True)
    s, b = statistics.median(system), statistics.median(bare)
    ratios = [x / y for x, y in zip(system, bare)]
    print(f"lockstep sim4_all, 4 processes: median {s:.0f} steps/s = {s / 1000:.2f}x real time "
          f"at 1 ms; bare transport limit median {b:.0f} steps/s; ratio of the medians "
          f"{s / b:.2f}, per round {min(ratios):.2f} to {max(ratios):.2f} (median "
          f"{statistics.median(ratios):.2f}; targets: ratio >= "
          f"0.8, >= 1.5x real time); with the Python RK4: median "
          f"{statistics.median(python_step):.0f} steps/s, ratio "
          f"{statistics.median(python_step) / b:.2f}; bring-up with its collector: median "
          f"{statistics.median(bringup):.0f} steps/s", flush=True)


def realtime_row(label: str, figures: dict[str, float]) -> str:
    return (f"{label}: {figures['steps_per_wall_s']:.0f} ticks/s, deadline-miss rate "
            f"{figures['deadline_miss_rate']:.4f} (target < 0.005), latency p50/p99/max "
            f"{figures['latency_us_p50']:.0f}/{figures['latency_us_p99']:.0f}/"
            f"{figures['latency_us_max']:.0f} us, plant process CPU "
            f"{figures['process_cpu_us_per_step']:.0f} us per tick"
            + ("; the run diverged" if figures.get("diverged") else ""))


def realtime_rounds(scenario: str, seconds: float, periods: list[float],
                    joints: list[str], priorities: list[int]) -> None:
    for period in periods:
        n_ticks = int(round(seconds / period))
        rate = f"{1 / period:.0f} Hz"
        for priority in priorities:
            policy = f"SCHED_FIFO {priority}" if priority else "default scheduler"
            print(realtime_row(f"realtime {rate}, bare transport, {policy}", bare_limit(
                n_ticks, joints, period, priority)), flush=True)
            print(realtime_row(f"realtime {rate}, {scenario}, 4 processes, {policy}",
                               four_processes(scenario, seconds, "realtime", period,
                                              realtime_priority=priority)), flush=True)
    for priority in priorities:
        policy = f"SCHED_FIFO {priority}" if priority else "default scheduler"
        label = f"realtime 1 kHz {scenario} through the bring-up (+ collector), {policy}"
        try:
            rt = system_run(scenario, seconds, "realtime", priority)
        except RuntimeError as failed:  # a figure of its own: say it, and go on
            print(f"{label}: the bring-up failed: {failed}", flush=True)
            continue
        print(f"{label}: "
              f"{rt['steps']} steps, state {rt.get('state')}, deadline misses "
              f"{rt['deadline_misses']} (rate {rt['deadline_miss_rate']}), latency "
              f"p50/p99/max {rt['latency_us_p50']}/{rt['latency_us_p99']}/"
              f"{rt['latency_us_max']} us; "
              + "; ".join(f"{k} {v}" for k, v in rt.items() if "compute" in k), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--realtime-s", type=float, default=3.0)
    parser.add_argument("--realtime-periods", default="0.001,0.002",
                        help="comma-separated control periods of the realtime runs, s")
    # sim1_p1's thesis gains are at the sampled-data limit at 1 ms (docs/comparison.md):
    # the efforts a deadline miss holds one more period are enough to make it diverge.
    # sim1_p3 has the margin to run to the end, so its miss rate is over the whole run.
    parser.add_argument("--realtime-scenario", default="sim1_p3")
    parser.add_argument("--lockstep-only", action="store_true",
                        help="only the lockstep rounds (no realtime runs)")
    parser.add_argument("--realtime-only", action="store_true",
                        help="only the realtime runs and the controller step outside ROS")
    parser.add_argument("--realtime-priority", type=int, default=50,
                        help="SCHED_FIFO priority of the realtime runs repeated under it "
                        "(0: only the default scheduler); skipped where not permitted")
    args = parser.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", "222")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()}")
    joints = list(load_scenario("sim4_all").joint_names)
    if not args.realtime_only:
        lockstep_rounds(args.rounds, args.steps, joints)
    if args.lockstep_only:
        return
    priorities = [0]
    if args.realtime_priority and scheduling.fifo_permitted(args.realtime_priority):
        priorities.append(args.realtime_priority)
    elif args.realtime_priority:
        print(f"SCHED_FIFO {args.realtime_priority} is not permitted here: those runs "
              "are skipped", flush=True)
    realtime_rounds(args.realtime_scenario, args.realtime_s,
                    [float(p) for p in args.realtime_periods.split(",")], joints, priorities)
    p50, p99 = law_compute_us()
    print(f"controller step (lookup + law) outside ROS: p50 {p50:.2f} us, "
          f"p99 {p99:.2f} us (target < 20 us)")
    p50, p99 = law_compute_us(n_steps=1500, evict=True)
    print(f"the same, caches evicted before each step (as in a loaded node): p50 "
          f"{p50:.2f} us, p99 {p99:.2f} us", flush=True)


if __name__ == "__main__":
    main()
