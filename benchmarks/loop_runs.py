"""Runs of the arm's nodes and of the bare transport, for the benchmarks: start the
processes (a process per node, or one ``arm_container``), wait for the plant's closing
log line and return its figures. Each benchmark script composes its parts from these.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from adaptive_joint_ctrl.bringup.run import BringUp
from adaptive_joint_ctrl.bringup.supervision import (
    Child,
    realtime_record_depth,
    start_child,
    stop_children,
    system_commands,
    system_nodes,
)
from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.interface.params_files import write_params_file
from adaptive_joint_ctrl.interface.system import CONTAINER_EXECUTABLE
from adaptive_joint_ctrl.interface.topics import REFERENCE_NODE

HERE = Path(__file__).resolve().parent


def bare_limit(n_steps: int, joints: list[str], period_s: float | None = None,
               realtime_priority: int = 0, composed: bool = False,
               serialized: bool = False) -> dict[str, float]:
    """The empty-callback topology's figures (``ros_bare_transport.py``): lockstep, or
    realtime on a ``period_s`` timer, under ``SCHED_FIFO`` if ``realtime_priority``; a
    process per node, or (``composed``) all in one; plain rclpy messages, or
    (``serialized``) the nodes' own CDR. Keys as printed by its plant."""
    script = [sys.executable, str(HERE / "ros_bare_transport.py")]
    if serialized:
        script.append("--serialized")
    if realtime_priority:
        script += ["--realtime-priority", str(realtime_priority)]
    if period_s is not None:  # as the bring-up sets the nodes' record_depth
        script += ["--record-depth", str(realtime_record_depth(n_steps))]
    children = [] if composed else [
        Child(name, subprocess.Popen([*script, *role]), Path(os.devnull))
        for name, role in [("reference", ["reference", *joints]),
                           *((j, ["controller", j]) for j in joints)]]
    kind = "composed" if composed else "plant"
    role = [kind, str(n_steps)] if period_s is None else [
        f"{kind}-realtime", str(n_steps), str(period_s)]
    try:
        out = subprocess.run([*script, *role, *joints],
                             capture_output=True, text=True, timeout=600).stdout
    finally:
        stop_children(children)
    return {key: float(value) for key, value in
            (item.split("=") for item in out.split() if "=" in item)}


def closing_figures(line: str) -> dict[str, float]:
    """The plant's closing log line to its figures (see PlantSimNode.finish)."""
    patterns = {"steps_per_wall_s": r"\((\d+) steps per wall second",
                "process_cpu_us_per_step": r"(\d+) us of process CPU per step",
                "deadline_miss_rate": r"\(rate ([\d.]+)[,)]",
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
STARTED_LINE = {"reference_generator": "streaming ", "plant_sim": " plant, joints ",
                CONTAINER_EXECUTABLE: "streaming "}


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


class RunFailed(RuntimeError):
    """A run of the nodes alone ended neither finished nor diverged (a lost controller,
    say): reported in its round, which is left out of the medians."""


def alone(name: str, duration: float, mode: str = "lockstep", period_s: float | None = None,
          plant_step: str = "auto", realtime_priority: int = 0, composed: bool = False
          ) -> dict[str, float]:
    """The arm's nodes alone (no reader other than the controllers: the topology of the
    bare transport), a process each or (``composed``) in one ``arm_container``: the
    figures of the plant's closing log line. ``plant_step`` is the plant's RK4 (``auto``,
    ``compiled`` or ``python``); ``realtime_priority`` the loop's ``SCHED_FIFO`` priority
    (the controllers' and the plant's; the container's, which hosts them all)."""
    overrides = {"timing.duration_s": duration}
    if period_s is not None:
        overrides["timing.control_period_s"] = period_s
    scenario = load_scenario(name, overrides)
    with tempfile.TemporaryDirectory() as out:
        params = write_params_file(scenario, Path(out) / "params.yaml")
        children = []
        nodes = system_nodes(scenario, mode, 0, realtime_priority)
        for node in nodes:  # no bring-up starts or activates them
            if node.name != REFERENCE_NODE:  # the generator has no autostart
                node.parameters["autostart"] = True
            if node.name == "plant_sim":
                node.parameters["plant_step"] = plant_step
        try:
            for child_name, command in system_commands(nodes, params, composed=composed):
                children.append(start_child(child_name, command, Path(out) / "logs"))
                # One participant at a time (docs/ros_interface.md): the next starts once
                # this one has logged from its constructor.
                wait_for_line(Path(out) / "logs" / f"{child_name}.log",
                              STARTED_LINE.get(child_name, "active: answering"), 60.0)
            log = CONTAINER_EXECUTABLE if composed else "plant_sim"
            closing = wait_for_line(Path(out) / "logs" / f"{log}.log", " steps per wall "
                                    "second", 120.0 + 2 * duration)
            ended = re.search(r"(finished|diverged).*", closing)
            if ended is None:
                kept = Path(tempfile.mkdtemp(prefix="benchmark_failed_run_"))
                shutil.copytree(Path(out) / "logs", kept / "logs")
                raise RunFailed(f"{name}: {closing.strip()} (logs in {kept / 'logs'})")
            return closing_figures(ended.group(0))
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
