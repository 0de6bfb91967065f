"""One distributed run of a scenario: ``BringUp``.

It writes the scenario's ROS params file, starts ``reference_generator``, one
``joint_controller`` per joint and ``plant_sim`` as separate OS processes, or all of them
in one ``arm_container`` process (``composed``), and ``bag_record`` unless told not to,
all in the run's namespace (``interface/system.py``), waits for discovery, activates the
managed controllers, starts the plant, collects what travels on the topics until the
plant reports the end of the run, stops every process, and rebuilds a
``SimulationResult`` from the messages. See docs/ros_interface.md.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import rclpy
import rclpy.experimental
from rclpy.context import Context

from adaptive_joint_ctrl.bags.bag_format import SCENARIO_KEY
from adaptive_joint_ctrl.bringup.collector import RunCollector, RunRecord, result_from_record
from adaptive_joint_ctrl.bringup.cross_talk import CrossTalk, shared_names
from adaptive_joint_ctrl.bringup.fastdds import (
    ANNOUNCEMENT_PERIOD_NS,
    child_environment,
    profile_for_first_participant,
)
from adaptive_joint_ctrl.bringup.services import activate_managed_node, call_trigger
from adaptive_joint_ctrl.bringup.supervision import (
    CHILD_CHECK_S,
    Child,
    executable,
    recorded_topics,
    start_child,
    stop_children,
    system_commands,
    system_nodes,
)
from adaptive_joint_ctrl.core.scenario import Scenario
from adaptive_joint_ctrl.core.simulation import SimulationResult
from adaptive_joint_ctrl.interface import topics
from adaptive_joint_ctrl.interface.params_files import plant_values, write_params_file
from adaptive_joint_ctrl.interface.system import (
    CONTAINER_EXECUTABLE,
    NodeLaunch,
    arm_nodes,
    controller_states,
    is_centralized,
)
from adaptive_joint_ctrl.interface.topics import COLLECTOR_NODE, RECORDER_NODE
from adaptive_joint_ctrl.nodes.bag_record import MATCHED_LINE
from adaptive_joint_ctrl.output.exit_status import ExitStatus, Verdict
from adaptive_joint_ctrl.runtime import scheduling
from adaptive_joint_ctrl.runtime.node_process import release_context

# After the plant has reported the end (which it does once its readers acknowledged
# everything), a collector that fell behind takes what its history holds; the bring-up
# gives up once its record has not grown for this long.
RECORD_STALL_S = 10.0
# The bound of the wait for every node's /diagnostics after the plant's end, s: two of
# their publication periods (NodeDiagnostics).
FINAL_DIAGNOSTICS_WAIT_S = 2.0
# How often the waits look for another system on the run's names, s: a graph query per
# topic of the run.
CROSS_TALK_CHECK_S = 0.5
# How long the collector's participant must have been on the domain before the first step:
# three announcement periods of the run's profile, so that a system already there (which
# answers a new participant at once, or within its own period) is in the graph by then.
DISCOVERY_WINDOW_S = 3 * ANNOUNCEMENT_PERIOD_NS / 1e9
# How long the collector's participant must have been on the domain before it publishes
# the run's status: a reader with Fast DDS's default profile (a diagnostic aggregator)
# announces itself every 3 s.
STATUS_DISCOVERY_S = 3.5


class NodeLost(RuntimeError):
    """A node of the run exited, or never did its part in time."""


class RecordIncomplete(RuntimeError):
    """The run ended, but its record lacks samples."""


class Interrupted(Exception):
    """A stop signal came (``BringUp.stop_signal``); every process was stopped."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"stopped by signal {signum}")
        self.signum = signum


# The failures of a run that end it early (the command line gives each its exit status).
RUN_FAILURES = (NodeLost, CrossTalk, RecordIncomplete, Interrupted)

# --- processes ---------------------------------------------------------------------


def run_node_names(scenario: Scenario) -> list[str]:
    """The names of the nodes the bring-up starts for ``scenario``, the recorder's too."""
    return [node.name for node in arm_nodes(scenario)] + [RECORDER_NODE]


def node_prefixes_refusal(prefixes: Mapping[str, Sequence[str]], names: Sequence[str]
                          ) -> str:
    """Why ``prefixes`` (node name to command prefix) cannot be used for a run of the
    nodes ``names``, or an empty string."""
    for name, prefix in prefixes.items():
        if name not in names:
            return f"--node-prefix: no node {name!r} in this run (its nodes: {', '.join(names)})"
        if not prefix:
            return f"--node-prefix: the prefix of {name} is empty"
    return ""


# --- the run -------------------------------------------------------------------------

# In lockstep the loop under SCHED_FIFO starves the collector and the recorder, which run
# at the default priority: they lose samples although their history holds the whole run
# (docs/performance.md).
LOCKSTEP_PRIORITY_REFUSAL = (
    "a realtime priority is for --timing-mode realtime: in lockstep the loop under "
    "SCHED_FIFO leaves the collector and the bag recorder too little CPU, and they lose "
    "samples")

COMPOSED_CENTRALIZED_REFUSAL = (
    "--composed hosts one joint_controller per joint; controller type {} runs in one "
    "computed_torque_controller process: leave out --composed")


class BringUp:
    """One distributed run; ``run`` returns the result or raises ``RuntimeError``.

    ``composed`` hosts the arm's nodes in one ``arm_container`` process instead of one
    process each; the collector and the recorder stay processes of their own.

    ``realtime_priority`` (realtime mode only, else ``ValueError``) is the plant's and the
    controllers' ``SCHED_FIFO`` priority. ``stop_signal()`` returns the number of a stop
    signal that came, else None: every wait polls it and then raises ``Interrupted``
    (a signal handler that raised instead would raise inside the executor's callbacks).
    ``node_prefixes`` maps a node's name (composed: ``arm_container``) to the command
    that its process's command line is run under, as launch_ros's ``prefix``: ``ip netns
    exec NS`` (another network namespace), ``ssh HOST`` (docs/deployment.md); a node
    without one runs on this host.
    """

    def __init__(self, scenario: Scenario, out_dir: Path, timing_mode: str = "lockstep",
                 record_bag: bool = True, storage: str = "mcap", timeout_s: float = 300.0,
                 log=print, realtime_priority: int = 0,
                 stop_signal: Callable[[], int | None] = lambda: None,
                 namespace: str = "",
                 node_prefixes: Mapping[str, Sequence[str]] | None = None,
                 composed: bool = False) -> None:
        self.scenario = scenario
        self.composed = composed
        self.stop_signal = stop_signal
        self.namespace = topics.normalize_namespace(namespace)
        self.out_dir = Path(out_dir)
        self.timing_mode = timing_mode
        self.record_bag = record_bag
        self.storage = storage
        self.timeout_s = timeout_s
        self.log = log
        if realtime_priority and timing_mode != "realtime":
            raise ValueError(LOCKSTEP_PRIORITY_REFUSAL)
        if composed and is_centralized(scenario):
            raise ValueError(COMPOSED_CENTRALIZED_REFUSAL.format(scenario.controller_type))
        if not 0 <= realtime_priority <= scheduling.MAX_PRIORITY:
            raise ValueError(f"--realtime-priority must be 0 to {scheduling.MAX_PRIORITY}")
        self.realtime_priority = realtime_priority
        self.node_prefixes = {name: list(prefix) for name, prefix in
                              (node_prefixes or {}).items()}
        # Composed, the arm's nodes share one process: its prefix is the container's.
        processes = ([CONTAINER_EXECUTABLE, RECORDER_NODE] if composed
                     else run_node_names(scenario))
        refused = node_prefixes_refusal(self.node_prefixes, processes)
        if refused:
            raise ValueError(refused)
        plant_values(scenario)  # refuses a scenario the nodes cannot run
        self.children: list[Child] = []
        self._child_env: dict[str, str] | None = None
        self.exit_codes: dict[str, int | None] = {}
        self.record: RunRecord | None = None
        self._collector: RunCollector | None = None
        self._own_nodes: set[str] = set()
        self._cross_talk_at = 0.0
        self._collector_born = 0.0
        self.verdict: Verdict | None = None

    def scheduling_note(self) -> str:
        """What a realtime run under SCHED_FIFO with a bag risks; empty otherwise."""
        if not (self.realtime_priority and self.record_bag):
            return ""
        return (f"note: the loop runs under SCHED_FIFO {self.realtime_priority}; the bag "
                "recorder and the collector do not, and lose samples when it leaves them "
                "too little CPU (docs/ros_interface.md; --no-bag helps)")

    def run(self, judge: Callable[[SimulationResult], Verdict] | None = None
            ) -> SimulationResult:
        """Run the scenario's nodes and return the run's record as a result.

        ``judge`` gives the verdict on the result (``self.verdict``), published with a
        failure's message as the run's status on ``/diagnostics``
        (``RunCollector.publish_run_status``) before the collector goes; a run that
        failed (``RUN_FAILURES``) is published as ERROR and the exception re-raised.
        """
        self.out_dir.mkdir(parents=True, exist_ok=True)
        note = self.scheduling_note()
        if note:
            self.log(note)
        # The plant of a bring-up steps on ~/start, once the run is checked: its params
        # file says so.
        params_file = write_params_file(self.scenario, self.out_dir / "params.yaml",
                                        {topics.PLANT_NODE: {"autostart": False}})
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
                                         controller_states=controller_states(self.scenario),
                                         namespace=self.namespace, context=context)
            self._collector_born = time.monotonic()
            nodes.append(collector)
            executor = rclpy.experimental.EventsExecutor(context=context)
            executor.add_node(collector)
            try:
                try:
                    self._run_processes(executor, collector, params_file)
                finally:
                    self.exit_codes = stop_children(self.children)
            except RUN_FAILURES as error:
                self._publish_status(collector, False, f"run: FAILED: {error}")
                raise
            self.record = collector.record
            result = result_from_record(collector.record, self.scenario)
            if judge is not None:
                self.verdict = judge(result)
                self._publish_status(collector, self.verdict.status == ExitStatus.OK,
                                     self.verdict.summary(),
                                     {"exit_status": str(int(self.verdict.status))})
            return result
        finally:
            release_context(context, executor, nodes)

    def _publish_status(self, collector: RunCollector, ok: bool, message: str,
                        values: Mapping[str, str] | None = None) -> None:
        # A run that failed at once: a diagnostics reader already on the domain has matched
        # the collector's writer only once it announced itself.
        early = STATUS_DISCOVERY_S - (time.monotonic() - self._collector_born)
        if early > 0:
            time.sleep(early)
        try:
            collector.publish_run_status(ok, message, {"scenario": self.scenario.name,
                                                       **(values or {})})
        except Exception as error:  # noqa: BLE001 - the verdict stands without it
            self.log(f"note: the run's status was not published on /diagnostics ({error})")

    def _run_processes(self, executor, collector: RunCollector, params_file: Path) -> None:
        bag_exe = executable("bag_record") if self.record_bag else None
        if self.record_bag and bag_exe is None:
            self.log("bag_record is not installed: this run is not recorded")
        extra = 1 + (1 if bag_exe else 0)
        nodes = system_nodes(self.scenario, self.timing_mode, extra, self.realtime_priority)
        commands = system_commands(nodes, params_file, self.namespace, self.composed)
        node_names = [node.name for node in nodes]
        self._collector = collector
        self._own_nodes = {*node_names, COLLECTOR_NODE}
        if bag_exe:
            self._own_nodes.add(RECORDER_NODE)
        # All at once: a participant started after another is seen one announcement
        # period of Fast DDS later, so starting them one by one costs a period a node.
        # The recorder with them: it subscribes to each topic once that has a publisher.
        recorder = [(RECORDER_NODE, self._recorder_command(bag_exe))] if bag_exe else []
        for name, command in [*commands, *recorder]:
            prefix = self.node_prefixes.get(name, [])
            self.children.append(start_child(name, [*prefix, *command], self.out_dir / "logs",
                                             self._child_env))

        ns = self.namespace or "/"

        def absent() -> list[str]:
            present = {name for name, namespace in collector.get_node_names_and_namespaces()
                       if namespace == ns}
            return sorted(set(node_names) - present)
        self._spin_until(executor, lambda: not absent(), 60.0, "every node in the graph",
                         lambda: f"(missing: {absent()})")
        # Active controllers offer their efforts and states: then every topic can match.
        # They activate themselves (autostart); this waits for it, and takes a controller
        # started without autostart through its transitions.
        self._activate_controllers(executor, collector, nodes)
        self._spin_until(executor, collector.all_matched, 60.0, "discovery of every node",
                         lambda: f"unmatched: {collector.unmatched()}")
        if bag_exe:
            self._wait_for_recorder(executor, collector)
        self._spin_until(executor, collector.start_client.service_is_ready, 30.0,
                         "the plant's ~/start service")
        # Every node of the run is in the graph: another system on its names is there too
        # by now, and the run is refused before its first step.
        self._spin_until(executor, lambda: time.monotonic() - self._collector_born
                         >= DISCOVERY_WINDOW_S, 30.0, "the discovery window")
        self._check_cross_talk(force=True)
        if call_trigger(executor, collector.start_client, attempts=5) is None:
            raise NodeLost("the plant did not answer ~/start (5 calls)")
        self._spin_until(executor, lambda: collector.record.plant_state != "",
                         self.timeout_s, "the plant's report of the end of the run")
        self._wait_for_record(executor, collector)
        self._wait_for_final_diagnostics(executor, collector, node_names)
        # A system seen only once the run went (a loaded machine answers discovery late)
        # may have fed it: its verdict, a divergence say, is not the law's.
        self._check_cross_talk(force=True)

    def _activate_controllers(self, executor, collector: RunCollector,
                              nodes: list[NodeLaunch]) -> None:
        for node in nodes:
            if not node.managed:
                continue
            try:
                activate_managed_node(executor, collector, node.name, check=lambda n=node:
                                      self._check_children(f"{n.name}'s activation"))
            except RuntimeError as error:
                if isinstance(error, RUN_FAILURES):
                    raise
                # A node that refused its configuration has exited by now: say so first.
                self._check_children(f"{node.name}'s activation")
                raise NodeLost(f"{error}; see {self.out_dir / 'logs'}") from None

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
            elif (signum := self.stop_signal()) is not None:
                raise Interrupted(signum)
            elif time.monotonic() - grew_at > RECORD_STALL_S:
                raise RecordIncomplete(
                    f"the run's record stopped growing {RECORD_STALL_S} s before it was "
                    f"complete (missing: {collector.record.missing(collector.period_ns)}; "
                    f"{collector.bad_messages} messages rejected)")
            executor.spin_once(timeout_sec=0.05)

    def _recorder_command(self, bag_exe: str) -> list[str]:
        sim_time = "true" if self.timing_mode == "lockstep" else "false"
        ns = ["-r", f"__ns:={self.namespace}"] if self.namespace else []
        # The scenario's name in the bag lets bag_analyze label it and mark its events;
        # the run's topics only, so that another arm on the domain is not recorded.
        return [bag_exe, "--output", str(self.out_dir / "bag"), "--storage", self.storage,
                "--custom-data", f"{SCENARIO_KEY}={self.scenario.name}",
                "--topics", *recorded_topics(self.scenario, self.namespace),
                "--ros-args", *ns, "-r", "{}:={}".format(*topics.CLOCK_REMAP),
                "-p", f"use_sim_time:={sim_time}"]

    def _wait_for_recorder(self, executor, collector: RunCollector) -> None:
        """Until the recorder subscribes to every topic of the run and each of its readers
        has matched a publisher."""
        run_topics = recorded_topics(self.scenario, self.namespace)
        ns = self.namespace or "/"

        def unsubscribed() -> list[str]:
            return [t for t in run_topics if not any(
                info.node_name == RECORDER_NODE and info.node_namespace == ns
                for info in collector.get_subscriptions_info_by_topic(t))]
        self._spin_until(executor, lambda: not unsubscribed(), 30.0,
                         "bag_record's subscriptions", lambda: f"(missing: {unsubscribed()})")
        log = self.children[-1].log_path

        def unmatched() -> list[str]:
            text = log.read_text(encoding="utf-8", errors="replace")
            return [t for t in run_topics if MATCHED_LINE.format(topic=t) not in text]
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
                    raise NodeLost(f"timed out after {timeout_s} s waiting for {what} "
                                       f"{detail()}")
            executor.spin_once(timeout_sec=CHILD_CHECK_S)

    def cross_talk(self) -> list[str]:
        """What of another system shares the run's names (``cross_talk.shared_names``)."""
        return shared_names(self._collector, self._own_nodes,
                            recorded_topics(self.scenario, self.namespace), self.namespace)

    def _check_cross_talk(self, force: bool = False) -> None:
        now = time.monotonic()
        if self._collector is None or (not force and now - self._cross_talk_at
                                       < CROSS_TALK_CHECK_S):
            return
        self._cross_talk_at = now
        found = self.cross_talk()
        if found:
            raise CrossTalk.of(found, self.namespace)

    def _check_children(self, what: str) -> None:
        signum = self.stop_signal()
        if signum is not None:
            raise Interrupted(signum)
        self._check_cross_talk()
        dead = [c.name for c in self.children if c.process.poll() is not None]
        if dead:
            raise NodeLost(f"{dead} exited while waiting for {what}; see "
                               f"{self.out_dir / 'logs'}")

