"""The joints part of ``ros_lockstep_benchmark.py``: throughput and realtime misses against
the number of joints (2, 6, 7), each beside the serialized bare transport, where a
composed step's CPU goes and the closing lines; with ``--update-doc``, the record
``benchmarks/results/joints.json`` and the page's joints block. Run it through
``ros_lockstep_benchmark.py --joints-only``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from loop_runs import alone, bare_limit
from performance_tables import command_line, joints_rows, run_started, write_record
from ros_lockstep_benchmark import offline_split, realtime_row

from adaptive_joint_ctrl.core.scenario import load_scenario

# sim4_all's disturbances and gains diverge when misses hold efforts (as sim1_p1's do,
# docs/comparison.md): the two-link arm runs realtime on sim1_p3, the same arm and joints.
REALTIME_SCENARIO = {"sim4_all": "sim1_p3"}


def arm_processes(name: str, n_steps: int, joints: list[str]) -> dict[str, float]:
    """One lockstep run of ``name`` a process per node, beside the bare transport's
    processes (plain and serialized) run just before and after it."""
    bare = bare_limit(n_steps, joints)
    processes = alone(name, n_steps / 1000.0)
    bare_cdr = bare_limit(n_steps, joints, serialized=True)
    return {"steps_per_wall_s": processes["steps_per_wall_s"],
            "plant_cpu_us": processes["process_cpu_us_per_step"],
            "bare": bare["steps_per_wall_s"], "bare_plant_cpu_us": bare["process_cpu_us_per_step"],
            "serialized": bare_cdr["steps_per_wall_s"],
            "serialized_plant_cpu_us": bare_cdr["process_cpu_us_per_step"]}


def arm_composed_rounds(name: str, rounds: int, n_steps: int, joints: list[str]
                        ) -> dict[str, list[float]]:
    """``rounds`` rounds of ``arm_container`` and the serialized in-process bare transport
    (the nodes' wire, empty callbacks), the order swapped every round."""
    figures: dict[str, list[float]] = {"steps": [], "cpu": [], "floor": [], "floor_cpu": []}
    for round_ in range(rounds):
        runs = {}
        for kind in ("composed", "serialized")[::1 if round_ % 2 == 0 else -1]:
            runs[kind] = (alone(name, n_steps / 1000.0, composed=True) if kind == "composed"
                          else bare_limit(n_steps, joints, composed=True, serialized=True))
        figures["steps"].append(runs["composed"]["steps_per_wall_s"])
        figures["cpu"].append(runs["composed"]["process_cpu_us_per_step"])
        figures["floor"].append(runs["serialized"]["steps_per_wall_s"])
        figures["floor_cpu"].append(runs["serialized"]["process_cpu_us_per_step"])
        print(f"{len(joints)} joints ({name}) composed round {round_ + 1}: arm_container "
              f"{figures['steps'][-1]:.0f} steps/s, {figures['cpu'][-1]:.0f} us of CPU per "
              f"step; serialized in-process bare transport {figures['floor'][-1]:.0f} steps/s, "
              f"{figures['floor_cpu'][-1]:.0f} us; ratio "
              f"{figures['steps'][-1] / figures['floor'][-1]:.2f}", flush=True)
    return figures


def arm_realtime_runs(name: str, runs: int, seconds: float, joints: list[str],
                      priorities: list[int]) -> dict[int, dict[str, list[float]]]:
    """``runs`` composed runs at 1 kHz per scheduler, each beside the serialized
    in-process bare transport on the same timer, the order swapped every run."""
    n_ticks = int(round(seconds * 1000))
    rates: dict[int, dict[str, list[float]]] = {}
    for priority in priorities:
        policy = f"SCHED_FIFO {priority}" if priority else "default scheduler"
        rates[priority] = {"composed": [], "serialized": []}
        for run in range(runs):
            for kind in ("composed", "serialized")[::1 if run % 2 == 0 else -1]:
                figures = (alone(name, seconds, "realtime", 0.001, realtime_priority=priority,
                                 composed=True) if kind == "composed" else
                           bare_limit(n_ticks, joints, 0.001, priority, composed=True,
                                      serialized=True))
                label = (f"{len(joints)} joints ({name}) realtime 1 kHz run {run + 1}, "
                         + ("arm_container" if kind == "composed" else
                            "serialized bare transport") + f", {policy}")
                if "deadline_miss_rate" not in figures:  # a run that diverged early
                    print(f"{label}: ended without a miss rate, left out: {figures}",
                          flush=True)
                    continue
                rates[priority][kind].append(figures["deadline_miss_rate"])
                print(realtime_row(label, figures), flush=True)
    return rates


def joint_figures(name: str, rounds: int, n_steps: int, realtime_runs: int,
                  realtime_s: float, priorities: list[int], processes: bool = True
                  ) -> dict[str, object]:
    """Every figure of one arm in the joints part (see ``joint_scaling``)."""
    joints = list(load_scenario(name).joint_names)
    figures: dict[str, object] = {"name": name, "joints": len(joints)}
    if processes:
        figures["processes"] = arm_processes(name, n_steps, joints)
    figures["composed"] = arm_composed_rounds(name, rounds, n_steps, joints)
    figures["dynamics_us"], figures["laws_us"] = offline_split(name, min(n_steps, 3000))
    figures["realtime_scenario"] = REALTIME_SCENARIO.get(name, name)
    figures["realtime"] = arm_realtime_runs(figures["realtime_scenario"], realtime_runs,
                                            realtime_s, joints, priorities)
    return figures


def cost_split(figures: dict) -> dict[str, float]:
    """A composed step's CPU (median over the rounds) and its parts, us per step."""
    composed = figures["composed"]
    cpu = statistics.median(composed["cpu"])
    messages = statistics.median(composed["floor_cpu"])
    dynamics, laws = figures["dynamics_us"], figures["laws_us"]
    return {"cpu": cpu, "messages": messages, "dynamics": dynamics, "laws": laws,
            "other": cpu - messages - dynamics - laws}


def joints_closing_lines(figures: dict) -> list[str]:
    """The two closing lines of one arm size."""
    n, composed = figures["joints"], figures["composed"]
    steps = statistics.median(composed["steps"])
    ratio = statistics.median(a / b for a, b in zip(composed["steps"], composed["floor"]))
    rates = {p: statistics.median(r["composed"]) for p, r in figures["realtime"].items()
             if r["composed"]}
    fifo = next((f"{rate:.4f}" for p, rate in rates.items() if p), "not run")
    default = f"{rates[0]:.4f}" if 0 in rates else "not run"
    return [f"composed lockstep {n} joints: median {steps:.0f} steps/s = {steps / 1000:.2f}x "
            f"real time; ratio {ratio:.2f} of the serialized bare transport",
            f"composed realtime {n} joints at 1 kHz: median miss rate {fifo} (SCHED_FIFO), "
            f"{default} (default)"]


def arm_summary(figures: dict) -> dict[str, object]:
    """One arm's row of the joints table as data (a record's ``arms`` entry): medians
    and ranges of the rounds, the cost per joint-step and its parts, us."""
    n, composed = figures["joints"], figures["composed"]
    ratios = [a / b for a, b in zip(composed["steps"], composed["floor"])]
    summary: dict[str, object] = {
        "name": figures["name"], "joints": n, "realtime_scenario": figures["realtime_scenario"],
        "steps_per_s": statistics.median(composed["steps"]),
        "ratio": {"median": statistics.median(ratios), "min": min(ratios), "max": max(ratios)},
        "cpu_per_joint_step_us": {k: v / n for k, v in cost_split(figures).items()},
        "rounds": composed}
    for priority, rates in figures["realtime"].items():
        if rates["composed"]:
            key = "miss_rate_fifo" if priority else "miss_rate_default"
            summary[key] = statistics.median(rates["composed"])
    proc = figures.get("processes")
    if proc:
        summary["processes"] = {"steps_per_s": proc["steps_per_wall_s"],
                                "serialized_ratio": proc["steps_per_wall_s"] / proc["serialized"],
                                "bare_steps_per_s": proc["bare"],
                                "serialized_steps_per_s": proc["serialized"]}
    return summary


def joints_table(arms: list[dict], command: str, load: tuple[str, str]) -> str:
    """The joints block of docs/performance.md for ``arms`` (as ``joint_figures`` gives
    them), with the command and the load it ran under."""
    lines = [f"`{command}` on {time.strftime('%Y-%m-%d', time.gmtime())}, {os.cpu_count()} "
             f"cores, load average {load[0]} at the start and {load[1]} at the end.", "",
             *joints_rows([arm_summary(arm) for arm in arms])]
    return "\n".join(lines)


def joint_scaling(args: argparse.Namespace, priorities: list[int]) -> list[str]:
    """Throughput, CPU and realtime misses against the number of joints (``--arms``):
    each arm a process per node beside the bare transport's processes, composed in
    ``args.rounds`` rounds beside the serialized in-process bare transport, and at 1 kHz
    realtime in ``args.composed_realtime_runs`` runs of ``args.composed_realtime_s``; where
    a composed step's CPU goes (messages: the serialized bare transport's CPU per step;
    plant dynamics and laws timed offline, hot; the rest: the nodes' own Python and what
    cold caches add). Returns the closing lines; with ``args.update_doc`` writes the record
    ``joints`` and the blocks of docs/performance.md that read it."""
    started = run_started()
    arms = []
    for name in args.arms.split(","):
        arm = joint_figures(name, args.rounds, args.steps, args.composed_realtime_runs,
                            args.composed_realtime_s, priorities)
        proc, split = arm["processes"], cost_split(arm)
        print(f"{arm['joints']} joints ({name}), a process per node: "
              f"{proc['steps_per_wall_s']:.0f} steps/s (plant process "
              f"{proc['plant_cpu_us']:.0f} us of CPU per step); bare transport "
              f"{proc['bare']:.0f} (bare plant {proc['bare_plant_cpu_us']:.0f} us), ratio "
              f"{proc['steps_per_wall_s'] / proc['bare']:.2f}; serialized "
              f"{proc['serialized']:.0f} (bare plant {proc['serialized_plant_cpu_us']:.0f} "
              f"us), ratio {proc['steps_per_wall_s'] / proc['serialized']:.2f}", flush=True)
        print(f"{arm['joints']} joints, where a composed step's {split['cpu']:.0f} us of CPU "
              f"go: messages (the serialized in-process bare transport) "
              f"{split['messages']:.0f} us, plant dynamics {split['dynamics']:.0f} us and laws "
              f"{split['laws']:.0f} us (offline, hot), the nodes' other work and cold caches "
              f"{split['other']:.0f} us", flush=True)
        arms.append(arm)
    command = command_line("ros_lockstep_benchmark.py")
    print(joints_table(arms, command, (str(started["load_average"]["start"]),
                                       f"{os.getloadavg()[0]:.1f}")), flush=True)
    if args.update_doc:
        write_record("joints", command, started,
                     {"arms": [arm_summary(arm) for arm in arms]})
    return [line for arm in arms for line in joints_closing_lines(arm)]
