"""The ``realtime_priority`` parameter every node process declares (SCHED_FIFO).

A node process started with it has every thread, its DDS threads too, under
SCHED_FIFO; a value out of range stops it at start-up; the bring-up refuses it for
lockstep. In-process, the parameter is checked with the policy call replaced: the test
runner itself must never run under SCHED_FIFO.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from rclpy.parameter import Parameter

from adaptive_joint_ctrl.bringup.cli import main as bringup_main
from adaptive_joint_ctrl.bringup.run import LOCKSTEP_PRIORITY_REFUSAL, BringUp
from adaptive_joint_ctrl.bringup.supervision import executable
from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.nodes.joint_controller import JointControllerNode
from adaptive_joint_ctrl.runtime import node_process, scheduling
from adaptive_joint_ctrl.testing import reaped

BIN = Path(sys.executable).parent
installed = pytest.mark.skipif(executable("joint_controller") is None,
                               reason="executables not installed (pip install -e .)")


def controller(context, priority: int | None) -> JointControllerNode:
    values = [Parameter("joint", value="shoulder")]
    if priority is not None:
        values.append(Parameter("realtime_priority", value=priority))
    return JointControllerNode(context=context, parameter_overrides=values)


@pytest.mark.parametrize("priority,calls", [(None, []), (0, []), (25, [25])])
def test_the_parameter_reaches_the_policy_call(priority, calls, context, monkeypatch):
    made = []
    monkeypatch.setattr(scheduling, "set_fifo_priority", lambda p: made.append(p) or 3)
    node = controller(context, priority)
    try:
        assert node_process.apply_realtime_priority([node]) == (priority or 0)
        assert made == calls
        desc = node.describe_parameter("realtime_priority")
        assert desc.read_only
        assert (desc.integer_range[0].from_value, desc.integer_range[0].to_value) == (0, 98)
        assert node.diagnostics.status_fields()[2]["realtime_priority"] == str(priority or 0)
    finally:
        node.destroy_node()


def test_a_refusal_by_the_kernel_stops_the_start_up(context, monkeypatch):
    def refuse(priority):
        raise ValueError(scheduling.refusal_text(priority, PermissionError(1, "denied")))

    monkeypatch.setattr(scheduling, "set_fifo_priority", refuse)
    node = controller(context, 60)
    try:
        with pytest.raises(ValueError, match="CAP_SYS_NICE"):
            node_process.apply_realtime_priority([node])
    finally:
        node.destroy_node()


@installed
@pytest.mark.skipif(not scheduling.fifo_permitted(), reason="SCHED_FIFO is not permitted here")
def test_a_controller_process_runs_every_thread_under_fifo(domain_id):
    proc = subprocess.Popen([str(BIN / "joint_controller"), "--ros-args", "-p",
                             "joint:=shoulder", "-p", "realtime_priority:=10"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    with reaped(proc):
        lines = [proc.stdout.readline() for _ in range(3)]  # two start-up lines first
        assert "SCHED_FIFO priority 10" in lines[2], lines
        policies = scheduling.thread_policies(proc.pid)
        proc.send_signal(signal.SIGINT)
        output, _ = proc.communicate(timeout=20)
    assert proc.returncode == 0, output
    assert len(policies) > 3  # the executor's and Fast DDS's threads
    assert set(policies.values()) == {(os.SCHED_FIFO, 10)}


@installed
def test_a_priority_out_of_range_stops_the_node_at_start_up(domain_id):
    proc = subprocess.run([str(BIN / "plant_sim"), "--ros-args", "-p",
                           "realtime_priority:=99"], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "refused configuration: parameter realtime_priority" in proc.stdout + proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr


def test_the_bringup_refuses_a_priority_in_lockstep(tmp_path, capsys):
    with pytest.raises(ValueError, match="too little CPU"):
        BringUp(load_scenario("sim1_p1"), tmp_path, realtime_priority=50)
    with pytest.raises(SystemExit):
        bringup_main(["sim1_p1", "--realtime-priority", "50", "--out", str(tmp_path)])
    assert LOCKSTEP_PRIORITY_REFUSAL in capsys.readouterr().err


def test_a_realtime_bringup_with_a_bag_says_what_it_risks(tmp_path):
    scenario = load_scenario("sim1_p3")
    with_bag = BringUp(scenario, tmp_path, timing_mode="realtime", realtime_priority=50)
    assert "lose samples" in with_bag.scheduling_note()
    assert BringUp(scenario, tmp_path, timing_mode="realtime", realtime_priority=50,
                   record_bag=False).scheduling_note() == ""
    assert BringUp(scenario, tmp_path, timing_mode="realtime").scheduling_note() == ""


@installed
@pytest.mark.skipif(not scheduling.fifo_permitted(), reason="SCHED_FIFO is not permitted here")
def test_a_realtime_bringup_runs_its_loop_under_fifo(domain_id, tmp_path):
    scenario = load_scenario("sim1_p3", {"timing.duration_s": 0.5})
    bringup = BringUp(scenario, tmp_path, timing_mode="realtime", record_bag=False,
                      timeout_s=120.0, log=print, realtime_priority=50)
    result = bringup.run()
    assert len(result.t) == scenario.timing.n_steps
    assert all(code == 0 for code in bringup.exit_codes.values()), bringup.exit_codes
    record = bringup.record
    assert record.plant_diagnostics["realtime_priority"] == "50"
    assert "deadline_misses" in record.plant_diagnostics  # counted, whatever the count
    priorities = {node: values.get("realtime_priority")
                  for node, values in record.node_diagnostics.items()}
    assert priorities["shoulder_controller"] == priorities["elbow_controller"] == "50"
    assert priorities["reference_generator"] == "0"  # off the loop: default scheduler
