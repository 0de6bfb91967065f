"""Nodes lost mid-run, with real processes started by hand as docs/ros_interface.md says
(and one bring-up): a SIGKILLed controller in lockstep pauses sim time and, past
``controller_loss_timeout``, ends the run (never a crawl of one step per timeout); in
realtime it gets the safe action, named and counted; a SIGKILLed plant leaves its
controllers saying so; a controller SIGSTOPped for 2 s in a realtime bring-up fails the
run. Every wait is bounded; the /diagnostics are read by a node of the test."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from rclpy.node import Node

from adaptive_joint_ctrl.bringup.supervision import executable
from adaptive_joint_ctrl.interface import conversions, topics
from adaptive_joint_ctrl.output.exit_status import ExitStatus
from adaptive_joint_ctrl.runtime import scheduling
from adaptive_joint_ctrl.runtime.endpoints import subscription
from adaptive_joint_ctrl.testing import spin_until

pytestmark = pytest.mark.skipif(executable("plant_sim") is None,
                                reason="executables not installed (pip install -e .)")

# Levels as /diagnostics carries them (parse_diagnostics gives ints).
ERROR, WARN = ord(conversions.DIAG_ERROR), ord(conversions.DIAG_WARN)
# The slow motion: on a loaded 2-core machine a realtime sim1_p1 can miss so many
# deadlines at its start that it diverges (docs/performance.md).
PARAMS = Path(__file__).resolve().parents[2] / "config" / "params" / "sim1_p3.yaml"
# How soon after a SIGKILL the plant must name the reference generator gone, s: its
# stream's liveliness lease (1 s) with room for a loaded machine, half of Fast DDS's
# participant lease (20 s), which was all that told before.
LAPSE_SEEN_S = 10.0


class Diagnostics(Node):
    """The newest status of every node on /diagnostics: (level, message, values)."""

    def __init__(self, context) -> None:
        super().__init__("diagnostics_reader", context=context)
        self.status: dict[str, tuple[int, str, dict[str, str]]] = {}
        subscription(self, topics.DIAGNOSTICS, self._take)

    def _take(self, msg) -> None:
        self.status.update(conversions.parse_diagnostics(msg))

    def value(self, node: str, key: str, default: str = "") -> str:
        return self.status.get(f"/{node}", (0, "", {}))[2].get(key, default)

    def level(self, node: str) -> int:
        return self.status.get(f"/{node}", (-1, "", {}))[0]


def start(name: str, tmp_path: Path, *parameters: str) -> subprocess.Popen:
    """A node started by hand from the scenario's params file, its log in ``tmp_path``."""
    exe, node = {"plant": ("plant_sim", "plant_sim"),
                 "generator": ("reference_generator", "reference_generator"),
                 "shoulder": ("joint_controller", "shoulder_controller"),
                 "elbow": ("joint_controller", "elbow_controller")}[name]
    log = open(tmp_path / f"{name}.log", "w", encoding="utf-8")  # noqa: SIM115
    command = [executable(exe), "--ros-args", "-r", f"__node:={node}", "--params-file",
               str(PARAMS), *(arg for p in parameters for arg in ("-p", p))]
    return subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)


class Arm:
    """The four processes of ``sim1_p3``, stopped (SIGINT, then SIGKILL) on the way out;
    ``loop`` parameters go to the plant and the controllers, ``plant`` to the plant,
    ``generator`` to the reference generator."""

    def __init__(self, tmp_path: Path, *plant: str, loop: tuple[str, ...] = (),
                 generator: tuple[str, ...] = ()) -> None:
        self.tmp_path = tmp_path
        own = {"plant": plant, "generator": generator}
        self.processes = {name: start(name, tmp_path, *own.get(name, ()),
                                      *(loop if name != "generator" else ()))
                          for name in ("generator", "shoulder", "elbow", "plant")}

    def log(self, name: str) -> str:
        return (self.tmp_path / f"{name}.log").read_text(errors="replace")

    def __enter__(self) -> Arm:
        return self

    def __exit__(self, *_exc) -> None:
        for process in self.processes.values():
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        for process in self.processes.values():
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def stepping(diagnostics: Diagnostics, steps: int):
    return lambda: int(diagnostics.value("plant_sim", "steps", "0")) >= steps


def test_lockstep_a_killed_controller_pauses_sim_time_then_ends_the_run(
        domain_id, context, executor, tmp_path):
    """The issue's case: the plant used to step once per effort_timeout for ~39 min."""
    diagnostics = Diagnostics(context)
    executor.add_node(diagnostics)
    with Arm(tmp_path, "duration:=30.0", "effort_timeout:=0.3",
             "controller_loss_timeout:=1.5") as arm:
        assert spin_until(executor, stepping(diagnostics, 300), 60.0), arm.log("plant")
        arm.processes["shoulder"].kill()
        assert spin_until(executor, lambda: diagnostics.value(
            "plant_sim", "state") == "controller_lost", 20.0), arm.log("plant")
        level, message, values = diagnostics.status["/plant_sim"]
        assert level == ERROR, message
        assert "/shoulder_controller (shoulder" in message
        # (A loaded machine may pause the run before, for a slow answer: that counts.)
        assert int(values["effort_timeouts"]) >= 1 and values["safe_actions"] == "0"
        log = arm.log("plant")
        assert "no effort from /shoulder_controller (shoulder" in log
        assert "sim time paused" in log and "controller_loss_timeout" in log
        # Paused, not crawling: the run ended at the step it waited for.
        assert int(values["final_step"]) == int(values["steps"])


def test_a_plant_that_ends_a_run_for_a_lost_controller_exits_node_failed(
        domain_id, context, executor, tmp_path):
    """A hand-started plant whose run ended controller_lost used to exit 0 when stopped;
    its process exits 3 (NODE_FAILED, the README's table) and says why in one line."""
    diagnostics = Diagnostics(context)
    executor.add_node(diagnostics)
    # A loss timeout of 5 s: a generator that has not had the plant's clock yet (a loaded
    # machine) holds the other joint at its first window for a moment, which must not
    # end the run before the killed controller does.
    with Arm(tmp_path, "duration:=30.0", "effort_timeout:=0.3",
             "controller_loss_timeout:=5.0") as arm:
        assert spin_until(executor, stepping(diagnostics, 100), 60.0), arm.log("plant")
        arm.processes["shoulder"].kill()
        assert spin_until(executor, lambda: diagnostics.value(
            "plant_sim", "state") == "controller_lost", 20.0), arm.log("plant")
        plant = arm.processes["plant"]
        plant.send_signal(signal.SIGINT)
        assert plant.wait(timeout=20) == ExitStatus.NODE_FAILED, arm.log("plant")
        assert "exit status 3 (NODE_FAILED): the run ended: no effort from " \
               "/shoulder_controller" in arm.log("plant")
        # The nodes that did their part still exit 0.
        elbow = arm.processes["elbow"]
        elbow.send_signal(signal.SIGINT)
        assert elbow.wait(timeout=20) == 0, arm.log("elbow")


def test_a_killed_reference_generator_is_named_and_the_run_comes_to_rest(
        domain_id, context, executor, tmp_path):
    """The issue's case: a SIGKILLed generator stayed in the graph until Fast DDS's 20 s
    lease ran out, the controllers waited for its next chunk, and the plant ended
    controller_lost blaming /shoulder_controller, whose status stayed OK. The generator's
    stream offers a lease of a second: the plant names the generator within a few, the
    controllers bring the reference to rest from its last point (held at once, it made
    the law diverge within a few periods, so the run could end before the plant saw the
    lapse), and the run ends naming the generator; every process left exits non-zero."""
    diagnostics = Diagnostics(context)
    executor.add_node(diagnostics)
    # The horizon short and the run long enough that the controllers reach the end of the
    # stream well before the run's end from any step the kill can come at: they wait, the
    # lapse is seen, and they bring the reference to rest.
    with Arm(tmp_path, "duration:=6.0", "controller_loss_timeout:=15.0",
             generator=("horizon:=0.2",)) as arm:
        assert spin_until(executor, stepping(diagnostics, 300), 60.0), arm.log("plant")
        generator = arm.processes["generator"]
        generator.kill()
        killed = time.monotonic()
        # Well within the 20 s of Fast DDS's participant lease (and the loss timeout).
        assert spin_until(executor, lambda: "/reference_generator is gone" in diagnostics.value(
            "plant_sim", "lost_references"), LAPSE_SEEN_S), diagnostics.status.get("/plant_sim")
        print(f"the plant's status named the generator {time.monotonic() - killed:.2f} s "
              "after the kill")
        assert spin_until(executor, lambda: diagnostics.value(
            "plant_sim", "state") in topics.PLANT_END_STATES, 200.0), arm.log("plant")
        level, message, values = diagnostics.status["/plant_sim"]
        # Not stalled, not diverged: at rest to the run's end, the generator named.
        assert values["state"] == topics.PLANT_FINISHED, message
        assert int(values["final_step"]) == 6000, values
        assert level == ERROR and "the reference generator /reference_generator is " \
            "gone" in message and "shoulder_controller" not in message, message
        for joint in ("shoulder", "elbow"):
            node = f"{joint}_controller"
            assert spin_until(executor, lambda node=node: "/reference_generator is gone" in
                              diagnostics.status.get(f"/{node}", (0, "", {}))[1], 10.0), \
                diagnostics.status.get(f"/{node}")
            assert diagnostics.level(node) == ERROR
            assert f"{joint}'s reference comes to rest by" in arm.log(joint)
        # The exit statuses (README): the generator's signal, NODE_FAILED for the others.
        assert generator.wait(timeout=10) == -signal.SIGKILL
        for name in ("plant", "shoulder", "elbow"):
            process = arm.processes[name]
            process.send_signal(signal.SIGINT)
            assert process.wait(timeout=20) == ExitStatus.NODE_FAILED, arm.log(name)
            exit_line = [line for line in arm.log(name).splitlines()
                         if "exit status 3 (NODE_FAILED)" in line]
            assert exit_line and "/reference_generator" in exit_line[0], arm.log(name)
        # The closing line, or, for a lapse seen after the last step, the line after it.
        closing = [line for line in arm.log("plant").splitlines()
                   if "finished 6000 steps" in line and "/reference_generator is gone" in line]
        assert closing, arm.log("plant")


def test_a_lapsed_publisher_that_leaves_the_graph_later_stays_gone(context):
    """A killed generator's writer, lapsed, leaves the graph once its participant's lease
    runs out (20 s): the watch saw that as "a live publisher again", and a run longer than
    that ended without naming the generator. Gone stays gone until a publisher is alive."""
    from types import SimpleNamespace

    from adaptive_joint_ctrl.runtime.lease_watch import LeaseWatch

    node = Node("watcher", context=context)
    changes = []
    watch = LeaseWatch(node, topics.REFERENCE_PRESENCE, lambda: changes.append(watch.lost))
    seen = []
    # Alive; lapsed; the lapsed writer removed from the graph; a new publisher alive.
    for alive, lapsed in ((1, 0), (0, 1), (0, 0), (1, 0)):
        watch._on_liveliness(SimpleNamespace(alive_count=alive, not_alive_count=lapsed))
        seen.append(watch.lost)
    assert seen == [False, True, True, False]
    assert changes == [True, False]
    node.destroy_node()


def test_realtime_a_killed_controller_gets_the_safe_action_and_a_killed_plant_is_seen(
        domain_id, context, executor, tmp_path):
    diagnostics = Diagnostics(context)
    executor.add_node(diagnostics)
    # Under SCHED_FIFO where permitted: on a loaded machine a realtime loop otherwise
    # misses so many deadlines that the run can diverge before the kill.
    fifo = ("realtime_priority:=10",) if scheduling.fifo_permitted() else ()
    with Arm(tmp_path, "timing_mode:=realtime", "duration:=30.0", "effort_timeout:=0.2",
             loop=fifo) as arm:
        assert spin_until(executor, stepping(diagnostics, 300), 60.0), arm.log("plant")
        arm.processes["shoulder"].kill()
        assert spin_until(executor, lambda: int(diagnostics.value(
            "plant_sim", "safe_actions", "0")) > 100, 20.0), arm.log("plant")
        level, message, values = diagnostics.status["/plant_sim"]
        assert level == ERROR, message
        assert values["effort_timeouts"] == "1"
        assert "/shoulder_controller" in values["lost_controllers"]
        assert "no effort from /shoulder_controller (shoulder" in arm.log("plant")
        # The plant killed: its controllers say so after state_timeout (2 s).
        arm.processes["plant"].kill()
        assert spin_until(executor, lambda: diagnostics.level(
            "elbow_controller") == WARN and "no state on /elbow/joint_state"
            in diagnostics.status["/elbow_controller"][1], 20.0), arm.log("elbow")
        assert "no state on /elbow/joint_state" in arm.log("elbow")
        # Said to be gone, not "finished, paused or stopped": its clock's lease lapsed.
        assert spin_until(executor, lambda: "/plant_sim is gone (its liveliness lease "
                          "lapsed)" in diagnostics.status["/elbow_controller"][1], 10.0), \
            diagnostics.status["/elbow_controller"]


def test_a_controller_stopped_2_s_in_a_realtime_bring_up_fails_the_run(domain_id, tmp_path):
    """The issue's case: a silent hold, then divergence at 2.48 s, and exit 0."""
    from test_process_faults import stop_shoulder_controller_for_2_s

    out = tmp_path / "run"
    # Under SCHED_FIFO where permitted: on a loaded machine the loop otherwise misses so
    # many deadlines that the run can diverge before the stop.
    fifo = ["--realtime-priority", "10"] if scheduling.fifo_permitted() else []
    run = subprocess.Popen([executable("adaptive-joint-run"), "sim1_p3", "--duration", "3",
                            "--timing-mode", "realtime", "--no-bag", "--out", str(out), *fifo],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           start_new_session=True)
    try:
        log = out / "logs" / "plant_sim.log"
        stop_shoulder_controller_for_2_s(run, log)
        stdout, stderr = run.communicate(timeout=120)
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
            run.wait()
    text = stdout.decode() + stderr.decode()
    assert run.returncode == ExitStatus.NODE_FAILED, text
    assert "/shoulder_controller (shoulder" in text and "safe action" in text
