"""Lockstep throughput of the distributed system beside the bare transport limit, the
realtime mode at 1 kHz, and the controller's compute time per step.

    .venv/bin/python benchmarks/ros_lockstep_benchmark.py [--rounds 2] [--steps 3000]

Prints figures and ratios (no assertions): see docs/performance.md. It uses its own
ROS_DOMAIN_ID (default 222) on localhost.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from adaptive_joint_ctrl import conversions
from adaptive_joint_ctrl.bringup import BringUp, Child, start_child, stop_children, system_commands
from adaptive_joint_ctrl.core.law import AdaptiveJointLaw, AdaptiveLawConfig, JointSample
from adaptive_joint_ctrl.core.reference import CycloidReference
from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.reference_generator import horizon
from adaptive_joint_ctrl.ros_params import write_params_file

HERE = Path(__file__).resolve().parent


def bare_limit(n_steps: int, joints: list[str]) -> dict[str, float]:
    """Steps per wall second of the empty-callback topology, and the plant's process CPU
    per step (us)."""
    script = str(HERE / "ros_bare_transport.py")
    children = [Child(j, subprocess.Popen([sys.executable, script, "controller", j]),
                      Path(os.devnull)) for j in joints]
    try:
        out = subprocess.run([sys.executable, script, "plant", str(n_steps), *joints],
                             capture_output=True, text=True, timeout=600).stdout
    finally:
        stop_children(children)
    return {key: float(value) for key, value in
            (item.split("=") for item in out.split())}


def four_processes(name: str, duration: float, mode: str = "lockstep"
                   ) -> tuple[float, float, str]:
    """Steps per wall second of reference, two controllers and plant alone (no reader
    other than the controllers: the topology of the bare limit), the plant's process CPU
    per step (us), and its closing log line (with deadline misses and latency in realtime
    mode)."""
    scenario = load_scenario(name, {"timing.duration_s": duration})
    with tempfile.TemporaryDirectory() as out:
        params = write_params_file(scenario, Path(out) / "params.yaml")
        children = []
        try:
            for child_name, command in system_commands(scenario, params, mode, 0):
                if child_name == "plant_sim":
                    command = [*command, "-p", "autostart:=true"]  # the last one wins
                children.append(start_child(child_name, command, Path(out) / "logs"))
                time.sleep(1.0)  # one participant at a time (docs/ros_interface.md)
            log = Path(out) / "logs" / "plant_sim.log"
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:
                found = re.search(r"\((\d+) steps per wall second; (\d+) us of process CPU "
                                  r"per step\)(.*)", log.read_text())
                if found:
                    return float(found.group(1)), float(found.group(2)), found.group(0)
                time.sleep(0.2)
            raise RuntimeError("the plant did not finish")
        finally:
            stop_children(children)


def system_run(name: str, duration: float, mode: str) -> dict[str, str]:
    scenario = load_scenario(name, {"timing.duration_s": duration})
    with tempfile.TemporaryDirectory() as out:
        bringup = BringUp(scenario, Path(out), timing_mode=mode, record_bag=False,
                          timeout_s=900.0, log=lambda _m: None)
        bringup.run()
    values = dict(bringup.record.plant_diagnostics)
    for node, diag in bringup.record.node_diagnostics.items():
        if "compute_us_p50" in diag:
            values[f"{node} compute_us p50/p99"] = (f"{diag['compute_us_p50']}/"
                                                    f"{diag['compute_us_p99']}")
    return values


def law_compute_us(n_steps: int = 3000, repeats: int = 5) -> tuple[float, float]:
    """p50 and p99 of one controller step outside ROS: reference lookup plus law."""
    ref = CycloidReference(-1.5707963267948966, 0.0, 1.0)
    times, samples = horizon(ref, 0.001, n_steps)
    table = conversions.ReferenceHorizon(times, samples)
    timings = []
    for _ in range(repeats):
        law = AdaptiveJointLaw(AdaptiveLawConfig())
        for k in range(n_steps):
            start = time.perf_counter_ns()
            r = table.lookup(k * 1_000_000)
            law.compute(JointSample(-1.57 + 1e-4 * k, 0.01, r.position, r.velocity,
                                    r.acceleration), 0.001)
            timings.append(time.perf_counter_ns() - start)
    timings.sort()
    return timings[len(timings) // 2] / 1e3, timings[int(0.99 * len(timings))] / 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--realtime-s", type=float, default=3.0)
    # In realtime mode the effort answering state k is applied from tick k+1 on: a
    # one-period delay that sim1_p1's thesis gains, already at the sampled-data limit at
    # 1 ms (docs/comparison.md), do not survive. sim1_p3 has the margin to run to the end.
    parser.add_argument("--realtime-scenario", default="sim1_p3")
    args = parser.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", "222")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()}")
    joints = list(load_scenario("sim4_all").joint_names)
    system, bare, bringup = [], [], []
    for round_ in range(args.rounds):
        bare_run = bare_limit(args.steps, joints)
        bare.append(bare_run["steps_per_wall_s"])
        steps_per_s, plant_cpu, _ = four_processes("sim4_all", args.steps / 1000.0)
        system.append(steps_per_s)
        diag = system_run("sim4_all", args.steps / 1000.0, "lockstep")
        bringup.append(float(diag["steps_per_wall_s"]))
        print(f"round {round_ + 1}: 4-process system {system[-1]:.0f} steps/s, bare transport "
              f"{bare[-1]:.0f} steps/s, ratio {system[-1] / bare[-1]:.2f}; plant process CPU "
              f"per step {plant_cpu:.0f} us (bare {bare_run['process_cpu_us_per_step']:.0f} "
              f"us); full bring-up "
              f"(+ collector process) {bringup[-1]:.0f} steps/s, plant latency p50/p99 "
              f"{diag['latency_us_p50']}/{diag['latency_us_p99']} us; "
              + "; ".join(f"{k} {v}" for k, v in diag.items() if "compute" in k))
    s, b = statistics.median(system), statistics.median(bare)
    print(f"lockstep sim4_all, 4 processes: median {s:.0f} steps/s = {s / 1000:.2f}x real time "
          f"at 1 ms; bare transport limit {b:.0f} steps/s; ratio {s / b:.2f} "
          f"(targets: ratio >= 0.8, >= 1.5x real time); bring-up with its collector: "
          f"median {statistics.median(bringup):.0f} steps/s")
    rt = system_run(args.realtime_scenario, args.realtime_s, "realtime")
    print(f"realtime 1 kHz {args.realtime_scenario} {args.realtime_s} s: {rt['steps']} steps, "
          f"state {rt.get('state')}, deadline misses "
          f"{rt['deadline_misses']} (rate {rt['deadline_miss_rate']}, target < 0.005), "
          f"latency p50/p99/max {rt['latency_us_p50']}/{rt['latency_us_p99']}/"
          f"{rt['latency_us_max']} us")
    *_, alone = four_processes(args.realtime_scenario, args.realtime_s, "realtime")
    print(f"realtime 1 kHz {args.realtime_scenario}, the 4 processes alone (no collector): "
          f"{alone}")
    p50, p99 = law_compute_us()
    print(f"controller step (lookup + law) outside ROS: p50 {p50:.2f} us, p99 {p99:.2f} us "
          f"(target < 20 us)")


if __name__ == "__main__":
    main()
