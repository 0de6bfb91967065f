"""``adaptive-joint-run SCENARIO --out DIR``: the distributed system from a scenario file.

It writes the scenario's ROS params file into ``DIR``, starts ``reference_generator``,
one ``joint_controller`` per joint and ``plant_sim`` as separate OS processes (and
``bag_record`` unless ``--no-bag``), waits for discovery, starts the plant, collects what
travels on the topics until the plant reports the end of the run, stops every process
(SIGINT, bounded wait, SIGTERM, SIGKILL), rebuilds a ``SimulationResult`` from the
messages, writes ``timeseries.csv``, ``metrics.json`` and the figure, and prints the
metrics table. See docs/ros_interface.md.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
import rclpy.experimental
from rclpy.context import Context
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.task import Future
from std_srvs.srv import Trigger

from adaptive_joint_ctrl.bags.bag_io import SCENARIO_KEY, step_times_s
from adaptive_joint_ctrl.core.scenario import Scenario, load_scenario
from adaptive_joint_ctrl.core.simulation import SimulationResult
from adaptive_joint_ctrl.interface import conversions
from adaptive_joint_ctrl.interface.conversions import (
    BadInput,
    DiagnosticArray,
    JointState,
    JointTrajectory,
)
from adaptive_joint_ctrl.interface.parameters import (
    PLANT_NODE,
    REFERENCE_NODE,
    controller_node_name,
)
from adaptive_joint_ctrl.interface.params_files import write_params_file
from adaptive_joint_ctrl.interface.topics import (
    MAX_RECORD_DEPTH,
    TELEMETRY_DEPTH,
    default_qos,
    reference_qos,
    telemetry_qos,
)
from adaptive_joint_ctrl.nodes.bag_record import MATCHED_LINE
from adaptive_joint_ctrl.nodes.bag_record import NODE_NAME as RECORDER_NODE
from adaptive_joint_ctrl.runtime import scheduling
from adaptive_joint_ctrl.runtime.diagnostics import release_context

GAIN_FIELDS = ("r", "k_i", "k_p", "k_d", "k_f")
# The plant's wait, at the end of a run, for its readers to acknowledge every
# /joint_states: a recorder that fell behind has its missing samples resent in it
# (docs/ros_interface.md). It returns as soon as they are acknowledged.
FINISH_ACK_TIMEOUT_S = 10.0
# After the plant has reported the end (which it does once its readers acknowledged
# everything), a collector that fell behind takes what its history holds; the bring-up
# gives up once its record has not grown for this long.
RECORD_STALL_S = 10.0
# The bound of the wait for every node's /diagnostics after the plant's end, s: two of
# their publication periods (NodeDiagnostics).
FINAL_DIAGNOSTICS_WAIT_S = 2.0
# How often a wait checks that the children still run, s.
CHILD_CHECK_S = 0.05
STOP_WAIT_S = 5.0
KILL_WAIT_S = 2.0
# The children's writers ask their readers for acknowledgements this often, ns
# (child_environment).
HEARTBEAT_PERIOD_NS = 100_000_000
# The variable that names Fast DDS's XML profile file, and the file it reads from the
# working directory when the variable is unset.
PROFILES_VARIABLE = "FASTRTPS_DEFAULT_PROFILES_FILE"
USER_PROFILES_FILE = "DEFAULT_FASTRTPS_PROFILES.xml"
# The children's participants announce themselves this often, ns (child_environment).
ANNOUNCEMENT_PERIOD_NS = 300_000_000


@dataclass
class RunRecord:
    """Everything one run put on the topics, keyed by stamp (ns)."""

    joint_names: tuple[str, ...]
    states: dict[int, conversions.ArmStateMsg] = field(default_factory=dict)
    applied: dict[int, dict[str, float]] = field(default_factory=dict)
    disturbance: dict[int, dict[str, float]] = field(default_factory=dict)
    efforts: dict[str, dict[int, float]] = field(default_factory=dict)
    controller: dict[str, dict[int, dict[str, float]]] = field(default_factory=dict)
    references: dict[str, conversions.ReferenceHorizon] = field(default_factory=dict)
    plant_state: str = ""
    plant_final_step: int = -1
    plant_diagnostics: dict[str, str] = field(default_factory=dict)
    node_diagnostics: dict[str, dict[str, str]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for joint in self.joint_names:
            self.efforts.setdefault(joint, {})
            self.controller.setdefault(joint, {})

    def complete(self, period_ns: int) -> bool:
        """The plant reported the end and every step's messages are here: the plant's
        own, and a controller state for every joint and step but those the plant went
        through without an answer (its ``safe_actions`` in lockstep, ``deadline_misses``
        in realtime: a state lost while discovery completed is never answered)."""
        # Counting first: this runs per message while a collector takes its backlog.
        if self.plant_state and min(len(self.states), len(self.applied),
                                    len(self.disturbance)) < self.plant_final_step:
            return False
        return not self.missing(period_ns)

    def size(self) -> int:
        """Messages held: it grows while a collector takes what it was sent."""
        return (len(self.states) + len(self.applied) + len(self.disturbance)
                + sum(map(len, self.efforts.values())) + sum(map(len, self.controller.values())))

    def missing(self, period_ns: int) -> str:
        """What ``complete`` still waits for, in words; empty once complete."""
        if self.plant_state not in ("finished", "diverged"):
            return "the plant's report of the end of the run"
        stamps = [k * period_ns for k in range(self.plant_final_step)]
        gaps = {topic: [s for s in stamps if s not in record] for topic, record in (
            ("/joint_states", self.states), ("/applied_effort", self.applied),
            ("/disturbance", self.disturbance))}
        unanswered = {j: [s for s in stamps if s not in self.controller[j]]
                      for j in self.joint_names}
        bridged = sum(int(self.plant_diagnostics.get(key, "0"))
                      for key in ("safe_actions", "deadline_misses"))
        if sum(map(len, unanswered.values())) > bridged:
            gaps.update({f"/{j}/controller_state": v for j, v in unanswered.items()})
        return "; ".join(f"{len(v)} of {len(stamps)} steps on {topic} (first at "
                         f"{v[0] / 1e9:.3f} s)" for topic, v in gaps.items() if v)


def result_from_record(record: RunRecord, scenario: Scenario) -> SimulationResult:
    """Rebuild the time series from the messages: one row per step the plant applied.

    The effort, r and gains of a step that the plant bridged with its safe action (no
    controller answer) are NaN; the applied effort is what the plant applied.
    """
    names = record.joint_names
    stamps = sorted(record.applied)
    n_rows, n = len(stamps), len(names)
    columns = {c: np.full((n_rows, n), np.nan) for c in (
        "theta_r", "theta", "thetadot_r", "thetadot", "effort", "applied_effort",
        "external_torque", *GAIN_FIELDS)}
    for row, stamp in enumerate(stamps):
        state = record.states[stamp]
        for j, joint in enumerate(names):
            ref = record.references[joint].lookup(stamp) if joint in record.references else None
            if ref is not None:
                columns["theta_r"][row, j] = ref.position
                columns["thetadot_r"][row, j] = ref.velocity
            columns["theta"][row, j] = state.positions[j]
            columns["thetadot"][row, j] = state.velocities[j]
            columns["effort"][row, j] = record.efforts[joint].get(stamp, np.nan)
            columns["applied_effort"][row, j] = record.applied[stamp][joint]
            columns["external_torque"][row, j] = record.disturbance[stamp][joint]
            values = record.controller[joint].get(stamp, {})
            for name in GAIN_FIELDS:
                columns[name][row, j] = values.get(name, np.nan)
    period_s = scenario.timing.control_period_s
    diverged = record.plant_final_step * period_s if record.plant_state == "diverged" else None
    return SimulationResult(
        scenario=scenario.name, joint_names=names,
        t=step_times_s(stamps),
        event_times=scenario.schedule().event_times(), diverged_at_s=diverged, **columns)


class RunCollector(Node):
    """Subscribes to every topic of a run and fills a ``RunRecord``.

    ``done`` completes when the plant has reported the end of the run and every step's
    messages have arrived.

    ``n_steps`` (the run's steps, if known) sizes the per-step subscriptions' history: a
    collector that falls behind then loses nothing, however far. It keeps every sample
    in its record anyway. That matters in realtime under ``SCHED_FIFO``, where the loop's
    processes always run first: there the collector fell more than the telemetry depth
    (1 s) behind and lost hundreds of steps of every topic in 4 runs of 5.

    The per-step topics (``/joint_states``, ``/applied_effort``, ``/disturbance``,
    ``/<joint>/effort``, ``/<joint>/controller_state``: seven messages a step with two
    joints) are taken serialized while the run goes on, and decoded once the plant has
    reported its end: turning one into a Python message and parsing it cost ~40 us of
    CPU, which the loop's processes need on a 2-core machine (docs/performance.md).
    """

    def __init__(self, joint_names: Sequence[str], period_ns: int,
                 plant_node: str = PLANT_NODE, n_steps: int = 0, **kwargs: Any) -> None:
        super().__init__("run_collector", **kwargs)
        self.record = RunRecord(tuple(joint_names))
        self.period_ns = period_ns
        self.done = Future()
        self._plant_name = plant_node
        self.bad_messages = 0
        # Nodes whose /diagnostics came after the plant's end: their counters cover the run.
        self.reported_since_end: set[str] = set()
        # (handler, serialized JointState) in arrival order, until decoded.
        self.undecoded: list[tuple[Callable[[JointState], None], bytes]] = []
        qos = telemetry_qos()
        qos.depth = max(qos.depth, n_steps + 1)
        self.subs = [
            self._per_step("/joint_states", self._on_states, qos),
            self._per_step("/applied_effort",
                           lambda m: self._on_efforts(m, self.record.applied), qos),
            self._per_step("/disturbance",
                           lambda m: self._on_efforts(m, self.record.disturbance), qos),
            self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics,
                                     default_qos()),
        ]
        for joint in joint_names:
            self.subs += [
                self._per_step(f"/{joint}/effort", lambda m, j=joint: self._on_effort(j, m),
                               qos),
                self._per_step(f"/{joint}/controller_state",
                               lambda m, j=joint: self._on_controller(j, m), qos),
                self.create_subscription(JointTrajectory, f"/{joint}/reference",
                                         lambda m, j=joint: self._on_reference(j, m),
                                         reference_qos()),
            ]
        self.start_client = self.create_client(Trigger, f"/{plant_node}/start")

    def _per_step(self, topic: str, handler: Callable[[JointState], None], qos: Any) -> Any:
        return self.create_subscription(JointState, topic,
                                        lambda data: self._take(handler, data), qos, raw=True)

    def unmatched(self) -> list[str]:
        """Topics of the run (all but ``/diagnostics``) without a matched publisher."""
        return [sub.topic_name for sub in self.subs
                if sub.topic_name != "/diagnostics" and sub.get_publisher_count() == 0]

    def all_matched(self) -> bool:
        return not self.unmatched()

    def _take(self, handler: Callable[[JointState], None], data: bytes) -> None:
        self.undecoded.append((handler, data))
        if self.record.plant_state:
            self._check_done()

    def decode(self) -> None:
        """Decode and record the serialized messages taken so far."""
        taken, self.undecoded = self.undecoded, []
        for handler, data in taken:
            try:
                message = deserialize_message(data, JointState)
            except Exception:  # noqa: BLE001 - whatever rclpy raises on bad bytes
                self.bad_messages += 1
                continue
            handler(message)

    def _check_done(self) -> None:
        if self.done.done() or not self.record.plant_state:
            return
        self.decode()
        if self.record.complete(self.period_ns):
            self.done.set_result(True)

    def _on_states(self, msg: JointState) -> None:
        try:
            state = conversions.parse_joint_states(msg, self.record.joint_names)
        except BadInput:
            self.bad_messages += 1
            return
        self.record.states[state.stamp_ns] = state

    def _on_efforts(self, msg: JointState, target: dict) -> None:
        try:
            stamp, values = conversions.parse_joint_efforts(msg, self.record.joint_names)
        except BadInput:
            self.bad_messages += 1
            return
        target[stamp] = values

    def _on_effort(self, joint: str, msg: JointState) -> None:
        try:
            stamp, value = conversions.parse_effort(msg, joint)
        except BadInput:
            self.bad_messages += 1
            return
        self.record.efforts[joint][stamp] = value

    def _on_controller(self, joint: str, msg: JointState) -> None:
        try:
            stamp, values = conversions.parse_controller_state(msg)
        except BadInput:
            self.bad_messages += 1
            return
        self.record.controller[joint][stamp] = values

    def _on_reference(self, joint: str, msg: JointTrajectory) -> None:
        try:
            self.record.references[joint] = conversions.parse_reference(msg, joint)
        except BadInput:
            self.bad_messages += 1

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for name, (_level, _message, values) in conversions.parse_diagnostics(msg).items():
            self.record.node_diagnostics[name] = values
            if self.record.plant_state:
                self.reported_since_end.add(name.lstrip("/"))
            if name.lstrip("/") == self._plant_name:
                self.record.plant_diagnostics = values
                if values.get("state") in ("finished", "diverged"):
                    self.record.plant_state = values["state"]
                    self.record.plant_final_step = int(values["final_step"])
        self._check_done()


# --- processes ---------------------------------------------------------------------

def executable(name: str) -> str | None:
    """An installed console script: next to this Python first, then on PATH."""
    local = Path(sys.executable).parent / name
    if local.is_file():
        return str(local)
    return shutil.which(name)


@dataclass
class Child:
    name: str
    process: subprocess.Popen
    log_path: Path


def start_child(name: str, command: list[str], log_dir: Path,
                env: dict[str, str] | None = None) -> Child:
    """Start ``command`` with its output in ``log_dir/<name>.log``, in ``env`` (default:
    this process's environment)."""
    log_dir.mkdir(parents=True, exist_ok=True)
    log_path = log_dir / f"{name}.log"
    log = open(log_path, "w", encoding="utf-8")  # noqa: SIM115 - the child owns it
    process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT,
                               env=os.environ.copy() if env is None else env)
    log.close()
    return Child(name, process, log_path)


def _duration_xml(tag: str, ns: int) -> str:
    sec, nanosec = divmod(ns, 1_000_000_000)
    return f"<{tag}><sec>{sec}</sec><nanosec>{nanosec}</nanosec></{tag}>"


def fastdds_profile_xml(heartbeat_period_ns: int = HEARTBEAT_PERIOD_NS,
                        announcement_period_ns: int = ANNOUNCEMENT_PERIOD_NS) -> str:
    """A Fast DDS XML profile whose writers ask for acknowledgements every
    ``heartbeat_period_ns`` and whose participants announce themselves every
    ``announcement_period_ns`` (Fast DDS's defaults: 3 s both)."""
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<!-- Written by adaptive-joint-run for its processes (docs/ros_interface.md). -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="adaptive_joint_run_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            {_duration_xml("leaseAnnouncement", announcement_period_ns)}
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
    <data_writer profile_name="adaptive_joint_run_writer" is_default_profile="true">
      <times>
        {_duration_xml("heartbeatPeriod", heartbeat_period_ns)}
      </times>
    </data_writer>
  </profiles>
</dds>
"""


def child_environment(out_dir: Path) -> dict[str, str]:
    """The children's environment: this process's, plus ``FASTRTPS_DEFAULT_PROFILES_FILE``
    pointing at ``out_dir/fastdds.xml`` (``fastdds_profile_xml``) unless the user set one,
    has a ``DEFAULT_FASTRTPS_PROFILES.xml`` in the working directory, or chose another RMW.

    Why: the plant waits at the end of a run until its readers acknowledged every
    ``/joint_states`` (so a recorder holds the whole run), and a reader acknowledges
    when the writer asks. At Fast DDS's default of every 3 s that wait took ~2.6 s of
    each run; at 0.1 s it takes ~0.1 s.
    """
    env = os.environ.copy()
    rmw = env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    # Without the variable, Fast DDS reads this file of the working directory instead.
    own_file = Path(USER_PROFILES_FILE).is_file()
    if PROFILES_VARIABLE in env or own_file or not rmw.startswith("rmw_fastrtps"):
        return env
    profile = out_dir / "fastdds.xml"
    profile.write_text(fastdds_profile_xml(), encoding="utf-8")
    env[PROFILES_VARIABLE] = str(profile)
    return env


@contextlib.contextmanager
def profile_for_first_participant(env: dict[str, str]) -> Iterator[None]:
    """Within: this process's ``FASTRTPS_DEFAULT_PROFILES_FILE`` is ``env``'s.

    Fast DDS reads that file once per process, when it creates the first participant:
    so the bring-up's collector uses the children's profile when the bring-up is the
    process's first (``adaptive-joint-run``), and nothing changes in a process that had
    one before (a test). Its participant announcing itself every 0.3 s as well brought
    the nodes into its graph in ~1 s instead of ~3.6 s.
    """
    before = os.environ.get(PROFILES_VARIABLE)
    if PROFILES_VARIABLE in env:
        os.environ[PROFILES_VARIABLE] = env[PROFILES_VARIABLE]
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(PROFILES_VARIABLE, None)
        else:
            os.environ[PROFILES_VARIABLE] = before


def stop_children(children: Sequence[Child]) -> dict[str, int | None]:
    """Stop the children one at a time, the last started first: SIGINT, then SIGTERM
    after ``STOP_WAIT_S``, then SIGKILL after ``KILL_WAIT_S``; return the exit codes.

    One at a time because Fast DDS 2.14 can deadlock destroying a participant while it
    is still processing the departure of another one (gdb: ``destroy_participant``
    waiting in ``set_listener`` while a receive thread in ``onWriterDiscovery`` waits
    for a lock); stopping every process at once made that race likely.
    """
    for child in reversed(children):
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


def call_trigger(executor, client, attempts: int = 5, attempt_timeout_s: float = 2.0
                 ) -> Trigger.Response | None:
    """Call a ``std_srvs/Trigger`` service whose effect is idempotent; ``None`` if no
    attempt was answered.

    A server can send its response before it has matched the client's response reader
    (each side of discovery completes on its own), and that response is lost, so one
    unanswered call is retried rather than waited on.
    """
    for _ in range(attempts):
        future = client.call_async(Trigger.Request())
        executor.spin_until_future_complete(future, timeout_sec=attempt_timeout_s)
        if future.done():
            return future.result()
        client.remove_pending_request(future)
    return None


def node_command(exe: str, node_name: str, params_file: Path,
                 extra: Sequence[str] = ()) -> list[str]:
    return [exe, "--ros-args", "-r", f"__node:={node_name}", "--params-file",
            str(params_file), *extra]


def system_commands(scenario: Scenario, params_file: Path, timing_mode: str,
                    extra_subscribers: int, realtime_priority: int = 0
                    ) -> list[tuple[str, list[str]]]:
    """``(name, command)`` of the reference generator, controllers and plant.

    ``realtime_priority`` (``SCHED_FIFO``, 0 for none) goes to the processes of the loop,
    the controllers and the plant; the reference generator only latches its horizons.
    A realtime run's record
    writers keep the whole run (``record_depth``): see ``realtime_record_depth``.
    """
    missing = [n for n in ("reference_generator", "joint_controller", "plant_sim")
               if executable(n) is None]
    if missing:
        raise FileNotFoundError(f"executables {missing} are not installed (pip install -e .)")
    commands = [(REFERENCE_NODE, node_command(executable("reference_generator"),
                                              REFERENCE_NODE, params_file))]
    loop_params = ["-p", f"realtime_priority:={realtime_priority}"]
    if timing_mode == "realtime":
        loop_params += ["-p",
                        f"record_depth:={realtime_record_depth(scenario.timing.n_steps)}"]
    for joint in scenario.joint_names:
        name = controller_node_name(joint)
        commands.append((name, node_command(
            executable("joint_controller"), name, params_file,
            ["-p", f"extra_subscribers:={extra_subscribers}",
             *loop_params])))
    commands.append((PLANT_NODE, node_command(
        executable("plant_sim"), PLANT_NODE, params_file,
        ["-p", f"timing_mode:={timing_mode}", "-p", "autostart:=false",
         "-p", f"extra_subscribers:={extra_subscribers}",
         "-p", f"ack_timeout:={FINISH_ACK_TIMEOUT_S}", *loop_params])))
    return commands


def realtime_record_depth(n_steps: int) -> int:
    """The record writers' depth in a realtime run of ``n_steps``: all of it, within
    ``TELEMETRY_DEPTH`` and ``MAX_RECORD_DEPTH``.

    A realtime loop does not wait for the collector or a recorder. Starved of CPU next to
    a ``SCHED_FIFO`` loop, they fell more than the default 1000 steps behind, their
    transport dropped samples, and the writer no longer held them to resend: 2 of 4
    bring-ups lost 33 to 96 steps at 1000, none of 4 at 4000 (docs/performance.md).
    """
    return min(MAX_RECORD_DEPTH, max(TELEMETRY_DEPTH, n_steps + 1))


def recorded_topics(joint_names: Sequence[str]) -> list[str]:
    topics = ["/joint_states", "/clock", "/applied_effort", "/disturbance", "/diagnostics"]
    for joint in joint_names:
        topics += [f"/{joint}/joint_state", f"/{joint}/effort", f"/{joint}/controller_state",
                   f"/{joint}/reference"]
    return topics


# --- the run -------------------------------------------------------------------------

# Measured: in three lockstep sim4_all runs under SCHED_FIFO the collector, at the default
# priority, lost 41 to 718 of the 3000 steps of each topic, a different count per topic,
# although its history holds the whole run (docs/performance.md).
LOCKSTEP_PRIORITY_REFUSAL = (
    "a realtime priority is for --timing-mode realtime: in lockstep the loop under "
    "SCHED_FIFO leaves the collector and the bag recorder too little CPU, and they lose "
    "samples")


class BringUp:
    """One distributed run; ``run`` returns the result or raises ``RuntimeError``.

    ``realtime_priority`` (realtime mode only, else ``ValueError``) is the plant's and the
    controllers' ``SCHED_FIFO`` priority.
    """

    def __init__(self, scenario: Scenario, out_dir: Path, timing_mode: str = "lockstep",
                 record_bag: bool = True, storage: str = "mcap", timeout_s: float = 300.0,
                 log=print, realtime_priority: int = 0) -> None:
        self.scenario = scenario
        self.out_dir = Path(out_dir)
        self.timing_mode = timing_mode
        self.record_bag = record_bag
        self.storage = storage
        self.timeout_s = timeout_s
        self.log = log
        if realtime_priority and timing_mode != "realtime":
            raise ValueError(LOCKSTEP_PRIORITY_REFUSAL)
        if not 0 <= realtime_priority <= scheduling.MAX_PRIORITY:
            raise ValueError(f"--realtime-priority must be 0 to {scheduling.MAX_PRIORITY}")
        self.realtime_priority = realtime_priority
        self.children: list[Child] = []
        self._child_env: dict[str, str] | None = None
        self.exit_codes: dict[str, int | None] = {}
        self.record: RunRecord | None = None

    def scheduling_note(self) -> str:
        """What a realtime run under SCHED_FIFO with a bag risks; empty otherwise."""
        if not (self.realtime_priority and self.record_bag):
            return ""
        return (f"note: the loop runs under SCHED_FIFO {self.realtime_priority}; the bag "
                "recorder and the collector do not, and lose samples when it leaves them "
                "too little CPU (docs/ros_interface.md; --no-bag helps)")

    def run(self) -> SimulationResult:
        self.out_dir.mkdir(parents=True, exist_ok=True)
        note = self.scheduling_note()
        if note:
            self.log(note)
        params_file = write_params_file(self.scenario, self.out_dir / "params.yaml")
        self._child_env = child_environment(self.out_dir)
        context = Context()
        rclpy.init(context=context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        executor, nodes = None, []
        try:
            # rmw_fastrtps creates a context's participant with its first node.
            with profile_for_first_participant(self._child_env):
                collector = RunCollector(self.scenario.joint_names,
                                         self.scenario.timing.control_period_ns,
                                         n_steps=self.scenario.timing.n_steps,
                                         context=context)
            nodes.append(collector)
            executor = rclpy.experimental.EventsExecutor(context=context)
            executor.add_node(collector)
            try:
                self._run_processes(executor, collector, params_file)
            finally:
                self.exit_codes = stop_children(self.children)
            self.record = collector.record
            return result_from_record(collector.record, self.scenario)
        finally:
            release_context(context, executor, nodes)

    def _run_processes(self, executor, collector: RunCollector, params_file: Path) -> None:
        bag_exe = executable("bag_record") if self.record_bag else None
        if self.record_bag and bag_exe is None:
            self.log("bag_record is not installed: this run is not recorded")
        extra = 1 + (1 if bag_exe else 0)
        commands = system_commands(self.scenario, params_file, self.timing_mode, extra,
                                   self.realtime_priority)
        # All at once: each new participant was seen ~3 s after the one before, one
        # announcement period of Fast DDS, so starting them one by one cost ~3 s a node.
        for name, command in commands:
            self.children.append(start_child(name, command, self.out_dir / "logs",
                                             self._child_env))
        if bag_exe:
            # With the nodes too: it subscribes to each topic once that has a publisher.
            self.children.append(start_child(RECORDER_NODE, self._recorder_command(bag_exe),
                                             self.out_dir / "logs", self._child_env))

        def absent() -> list[str]:
            return sorted({name for name, _ in commands} - set(collector.get_node_names()))
        self._spin_until(executor, lambda: not absent(), 60.0, "every node in the graph",
                         lambda: f"(missing: {absent()})")
        self._spin_until(executor, collector.all_matched, 60.0, "discovery of every node",
                         lambda: f"unmatched: {collector.unmatched()}")
        if bag_exe:
            self._wait_for_recorder(executor, collector)
        self._spin_until(executor, collector.start_client.service_is_ready, 30.0,
                         "the plant's ~/start service")
        if call_trigger(executor, collector.start_client, attempts=5) is None:
            raise RuntimeError("the plant did not answer ~/start (5 calls)")
        self._spin_until(executor, lambda: collector.record.plant_state != "",
                         self.timeout_s, "the plant's report of the end of the run")
        self._wait_for_record(executor, collector)
        self._wait_for_final_diagnostics(executor, collector, [n for n, _ in commands])

    def _wait_for_final_diagnostics(self, executor, collector: RunCollector,
                                    names: list[str]) -> None:
        """Wait, at most ``FINAL_DIAGNOSTICS_WAIT_S``, for every node's ``/diagnostics``
        after the plant's end, so that the record's node counters cover the whole run.
        A node started with the others may not have reported at all in a short run."""
        deadline = time.monotonic() + FINAL_DIAGNOSTICS_WAIT_S
        while (not collector.reported_since_end.issuperset(names)
               and time.monotonic() < deadline):
            executor.spin_once(timeout_sec=CHILD_CHECK_S)
        missing = sorted(set(names) - collector.reported_since_end)
        if missing:
            self.log(f"note: no /diagnostics from {missing} after the end of the run; "
                     "their counters in the record are older, or absent")

    def _wait_for_record(self, executor, collector: RunCollector) -> None:
        """Spin until the record is complete, or fail once it stopped growing."""
        size, grew_at = -1, time.monotonic()
        while not collector.done.done():
            if collector.record.size() != size:
                size, grew_at = collector.record.size(), time.monotonic()
            elif time.monotonic() - grew_at > RECORD_STALL_S:
                raise RuntimeError(
                    f"the run's record stopped growing {RECORD_STALL_S} s before it was "
                    f"complete (missing: {collector.record.missing(collector.period_ns)}; "
                    f"{collector.bad_messages} messages rejected)")
            executor.spin_once(timeout_sec=0.05)

    def _recorder_command(self, bag_exe: str) -> list[str]:
        sim_time = "true" if self.timing_mode == "lockstep" else "false"
        # The scenario's name in the bag lets bag_analyze label it and mark its events.
        return [bag_exe, "--output", str(self.out_dir / "bag"), "--storage", self.storage,
                "--custom-data", f"{SCENARIO_KEY}={self.scenario.name}",
                "--ros-args", "-p", f"use_sim_time:={sim_time}"]

    def _wait_for_recorder(self, executor, collector: RunCollector) -> None:
        """Until the recorder subscribes to every topic of the run and each of its readers
        has matched a publisher."""
        topics = recorded_topics(self.scenario.joint_names)

        def unsubscribed() -> list[str]:
            return [t for t in topics if not any(
                info.node_name == RECORDER_NODE
                for info in collector.get_subscriptions_info_by_topic(t))]
        self._spin_until(executor, lambda: not unsubscribed(), 30.0,
                         "bag_record's subscriptions", lambda: f"(missing: {unsubscribed()})")
        log = self.children[-1].log_path

        def unmatched() -> list[str]:
            text = log.read_text(encoding="utf-8", errors="replace")
            return [t for t in topics if MATCHED_LINE.format(topic=t) not in text]
        # The publishers see the recorder's readers (above) before the readers may see
        # them; what is published in between would be lost (bag_record.MATCHED_LINE).
        self._spin_until(executor, lambda: not unmatched(), 30.0,
                         "bag_record's readers to match their publishers",
                         lambda: f"unmatched: {unmatched()}")

    def _spin_until(self, executor, condition, timeout_s: float, what: str,
                    detail=lambda: "") -> None:
        deadline = time.monotonic() + timeout_s
        checked_at = -CHILD_CHECK_S
        while not condition():
            now = time.monotonic()
            # Not per event: a run's 7 messages a step would each cost a waitpid per child.
            if now - checked_at >= CHILD_CHECK_S:
                checked_at = now
                self._check_children(what)
                if now > deadline:
                    raise RuntimeError(f"timed out after {timeout_s} s waiting for {what} "
                                       f"{detail()}")
            executor.spin_once(timeout_sec=CHILD_CHECK_S)

    def _check_children(self, what: str) -> None:
        dead = [c.name for c in self.children if c.process.poll() is not None]
        if dead:
            raise RuntimeError(f"{dead} exited while waiting for {what}; see "
                               f"{self.out_dir / 'logs'}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="adaptive-joint-run",
        description="Run a scenario on the distributed ROS 2 system (separate processes).")
    parser.add_argument("scenario", help="scenario name (config/scenarios) or YAML path")
    parser.add_argument("--out", type=Path, default=Path("out/run"), help="output directory")
    parser.add_argument("--duration", type=float, help="override timing.duration_s, s")
    parser.add_argument("--timing-mode", choices=("lockstep", "realtime"), default="lockstep")
    parser.add_argument("--no-bag", action="store_true", help="do not record a bag")
    parser.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    parser.add_argument("--timeout", type=float, default=300.0,
                        help="wall-time bound of the run, s")
    parser.add_argument("--realtime-priority", type=int, default=0, metavar="N",
                        help="SCHED_FIFO priority (1-98) of the plant and controller "
                        "processes, for --timing-mode realtime (default 0: none)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    overrides = {} if args.duration is None else {"timing.duration_s": args.duration}
    scenario = load_scenario(args.scenario, overrides)
    try:
        bringup = BringUp(scenario, args.out, args.timing_mode, not args.no_bag,
                          args.storage, args.timeout, realtime_priority=args.realtime_priority)
    except ValueError as refused:
        parser.error(str(refused))
    started = time.monotonic()
    try:
        result = bringup.run()
    except (RuntimeError, FileNotFoundError) as error:
        print(f"adaptive-joint-run: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("adaptive-joint-run: interrupted; every process stopped", file=sys.stderr)
        return 130
    wall = time.monotonic() - started
    from adaptive_joint_ctrl.output.run_files import metrics_dict, write_run_outputs
    from adaptive_joint_ctrl.tools.sim_cli import metrics_table
    paths = write_run_outputs(result, args.out)
    print(metrics_table([metrics_dict(result)]), end="")
    print(f"{len(result.t)} steps in {wall:.1f} s wall ({args.timing_mode}); "
          f"outputs: {', '.join(str(p) for p in paths.values())}")
    unclean = {k: v for k, v in bringup.exit_codes.items() if v not in (0,)}
    if unclean:
        print(f"processes that did not exit cleanly: {unclean}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
