"""The bring-up's processes: finding the executables, starting each with its log,
stopping them all, and the commands of a scenario's nodes.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import yaml

from adaptive_joint_ctrl.core.scenario import Scenario
from adaptive_joint_ctrl.interface import topics
from adaptive_joint_ctrl.interface.system import (
    CONTAINER_EXECUTABLE,
    NodeLaunch,
    arm_nodes,
    container_arguments,
    controller_states,
    is_centralized,
    node_overrides,
    ros_arguments,
    uses_gatherer,
)
from adaptive_joint_ctrl.interface.topics import (
    MAX_RECORD_DEPTH,
    PACKAGE,
    PLANT_NODE,
    TELEMETRY_DEPTH,
    run_topics,
)

# How often a wait checks that the children still run, s.
# The plant's wait, at the end of a run, for its readers to acknowledge every
# /joint_states: a recorder that fell behind has its missing samples resent in it
# (docs/ros_interface.md). It returns as soon as they are acknowledged.
FINISH_ACK_TIMEOUT_S = 10.0
CHILD_CHECK_S = 0.05


STOP_WAIT_S = 5.0


KILL_WAIT_S = 2.0
# The composed process's per-node overrides, beside the params file (system_commands).
OVERRIDES_FILE = "overrides.yaml"


def executable(name: str) -> str | None:
    """An installed executable of the package: in ``lib/adaptive_joint_ctrl`` of each
    ``AMENT_PREFIX_PATH`` prefix first (where ``colcon build`` installs it and
    ``ros2 run`` looks: a sourced workspace wins, as for ``ros2 run``), then next to this
    Python (a venv), then on ``PATH``."""
    candidates = [Path(prefix) / "lib" / PACKAGE / name
                  for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
                  if prefix]
    candidates.append(Path(sys.executable).parent / name)
    for path in candidates:
        if path.is_file() and os.access(path, os.X_OK):
            return str(path)
    return shutil.which(name)


@dataclass
class Child:
    name: str
    process: subprocess.Popen
    log_path: Path


# Linux's prctl option that has the kernel signal a process when its parent dies.
PR_SET_PDEATHSIG = 1
# What a child gets when the bring-up dies without stopping it (SIGKILL, a crash):
# SIGTERM, which every node and the recorder handle like SIGINT, so the bag is closed.
PARENT_DEATH_SIGNAL = signal.SIGTERM


def _libc_prctl():
    """libc's ``prctl``, loaded here in the parent: the child, between fork and exec,
    only calls it (no dlopen, no allocation by the loader)."""
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6",
                           use_errno=True).prctl
    except (OSError, AttributeError):  # not Linux: no parent-death signal
        return None


_PRCTL = _libc_prctl()


def die_with_parent(parent_pid: int):
    """A ``preexec_fn`` that has the kernel send ``PARENT_DEATH_SIGNAL`` to the child when
    ``parent_pid`` dies, however it dies; None where ``prctl`` is missing.

    Only the bring-up sets it, for the children it starts: a node started by hand or by
    ``ros2 launch`` keeps the default. The signal comes when the thread that forked the
    child ends, so children are started from the bring-up's main thread. A parent that
    died before ``prctl`` took effect is caught by the ``getppid`` check.
    """
    if _PRCTL is None:
        return None

    def set_death_signal() -> None:
        _PRCTL(PR_SET_PDEATHSIG, int(PARENT_DEATH_SIGNAL), 0, 0, 0)
        if os.getppid() != parent_pid:
            os._exit(1)

    return set_death_signal


def start_child(name: str, command: list[str], log_dir: Path,
                env: dict[str, str] | None = None) -> Child:
    """Start ``command`` with its output in ``log_dir/<name>.log``, in ``env`` (default:
    this process's environment). The child gets ``PARENT_DEATH_SIGNAL`` if this process
    dies first (``die_with_parent``)."""
    log_dir.mkdir(parents=True, exist_ok=True)
    log_path = log_dir / f"{name}.log"
    log = open(log_path, "w", encoding="utf-8")  # noqa: SIM115 - the child owns it
    process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT,
                               env=os.environ.copy() if env is None else env,
                               preexec_fn=die_with_parent(os.getpid()))
    log.close()
    return Child(name, process, log_path)


def stop_order(children: Sequence[Child]) -> list[Child]:
    """The order ``stop_children`` stops ``children`` in: the loop's process (the plant,
    or the container that hosts it) first, so that nothing steps while the others stop
    (a recorder drains until its topics go quiet); then the last started first."""
    loop = [child for child in children if child.name in (PLANT_NODE, CONTAINER_EXECUTABLE)]
    return loop + [child for child in reversed(children) if child not in loop]


def stop_children(children: Sequence[Child]) -> dict[str, int | None]:
    """Stop the children one at a time, in ``stop_order``: SIGINT, then SIGTERM after
    ``STOP_WAIT_S``, then SIGKILL after ``KILL_WAIT_S``; return the exit codes.

    One at a time because Fast DDS 2.14 can deadlock destroying a participant while it
    is still processing the departure of another one (gdb: ``destroy_participant``
    waiting in ``set_listener`` while a receive thread in ``onWriterDiscovery`` waits
    for a lock); stopping every process at once made that race likely.
    """
    for child in stop_order(children):
        for sig, wait in ((signal.SIGINT, STOP_WAIT_S), (signal.SIGTERM, KILL_WAIT_S),
                          (signal.SIGKILL, KILL_WAIT_S)):
            if child.process.poll() is not None:
                break
            child.process.send_signal(sig)
            try:
                child.process.wait(timeout=wait)
            except subprocess.TimeoutExpired:
                pass
    return {child.name: child.process.poll() for child in children}


def system_nodes(scenario: Scenario, timing_mode: str, extra_subscribers: int,
                 realtime_priority: int = 0) -> list[NodeLaunch]:
    """The arm's nodes (``interface.system.arm_nodes``) with the bring-up's overrides.

    Every node starts as its params file says: the controllers configure and activate
    themselves (``autostart``), the plant of the bring-up's file steps only on
    ``~/start``. ``realtime_priority`` (``SCHED_FIFO``, 0 for none) goes to the
    processes of the loop, the controllers, the gatherer and the plant; the reference
    generator only
    keeps its stream ahead. A realtime run's record writers keep
    the whole run (``record_depth``): see ``realtime_record_depth``.
    """
    loop = {"realtime_priority": realtime_priority}
    if timing_mode == "realtime":
        loop["record_depth"] = realtime_record_depth(scenario.timing.n_steps)
    return arm_nodes(
        scenario,
        plant={"timing_mode": timing_mode, "extra_subscribers": extra_subscribers,
               "ack_timeout": FINISH_ACK_TIMEOUT_S, **loop},
        controllers={"extra_subscribers": extra_subscribers, **loop},
        gatherer={"realtime_priority": realtime_priority} if realtime_priority else {})


def system_commands(nodes: Sequence[NodeLaunch], params_file: Path, namespace: str = "",
                    composed: bool = False) -> list[tuple[str, list[str]]]:
    """``(name, command)`` of each process, from the installed executables: one per node,
    or (``composed``) one ``arm_container`` that hosts them all, which takes the nodes'
    overrides from a second params file, written next to ``params_file``
    (``overrides.yaml``)."""
    needed = {CONTAINER_EXECUTABLE} if composed else {n.executable for n in nodes}
    missing = sorted(name for name in needed if executable(name) is None)
    if missing:
        raise FileNotFoundError(f"executables {missing} are not installed: not next to "
                                f"{sys.executable}, in lib/{PACKAGE} of AMENT_PREFIX_PATH or "
                                "on PATH (pip install -e ., or colcon build and source it)")
    if composed:
        overrides = Path(params_file).with_name(OVERRIDES_FILE)
        overrides.write_text(yaml.safe_dump(node_overrides(nodes), sort_keys=False),
                             encoding="utf-8")
        return [(CONTAINER_EXECUTABLE, [executable(CONTAINER_EXECUTABLE), *container_arguments(
            namespace, [str(params_file), str(overrides)])])]
    return [(node.name, [executable(node.executable),
                         *ros_arguments(node, namespace, str(params_file))])
            for node in nodes]


def realtime_record_depth(n_steps: int) -> int:
    """The record writers' depth in a realtime run of ``n_steps``: all of it, within
    ``TELEMETRY_DEPTH`` and ``MAX_RECORD_DEPTH``.

    A realtime loop does not wait for the collector or a recorder. Starved of CPU next to
    a ``SCHED_FIFO`` loop, they fell more than the default 1000 steps behind, their
    transport dropped samples, and the writer no longer held them to resend: 2 of 4
    bring-ups lost 33 to 96 steps at 1000, none of 4 at 4000 (docs/performance.md).
    """
    return min(MAX_RECORD_DEPTH, max(TELEMETRY_DEPTH, n_steps + 1))


def recorded_topics(scenario: Scenario, namespace: str = "") -> list[str]:
    """The full names of every topic of one arm's run of ``scenario``
    (``interface.topics.run_topics``, with the computed-torque node's controller states
    for a centralized law; on the ros2_control interface the command instead of the
    per-joint states), and the arm's ``robot_description``, from which and
    ``joint_states`` the recorder writes ``/tf``."""
    names = [*run_topics(scenario.joint_names, namespace),
             topics.resolve(topics.ROBOT_DESCRIPTION.name, namespace)]
    dropped: set[str] = set()
    added: list[str] = []
    if uses_gatherer(scenario):
        dropped.update(topics.resolve(topics.joint_state(j).name, namespace)
                       for j in scenario.joint_names)
        added.append(topics.resolve(topics.effort_commands().name, namespace))
    if is_centralized(scenario):
        dropped.update(topics.controller_state_name(j, namespace) for j in scenario.joint_names)
        added += [topics.resolve(state, namespace)
                  for state in controller_states(scenario).values()]
    return [name for name in names if name not in dropped] + added
