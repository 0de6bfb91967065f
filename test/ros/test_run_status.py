"""The bring-up's verdict on /diagnostics (issue 16: a run that went wrong is not OK at the
run level either): one status under the collector's full name, OK with the summary line
for a good run, ERROR for one that failed."""

from __future__ import annotations

import subprocess

import pytest
from rclpy.node import Node

from adaptive_joint_ctrl.bringup.supervision import executable
from adaptive_joint_ctrl.interface import conversions, topics
from adaptive_joint_ctrl.output.exit_status import ExitStatus
from adaptive_joint_ctrl.runtime.endpoints import subscription
from adaptive_joint_ctrl.testing import reaped, spin_until

pytestmark = pytest.mark.skipif(executable("adaptive-joint-run") is None,
                                reason="console scripts not installed")
RUN_STATUS = topics.node_full_name(topics.COLLECTOR_NODE)


def run_and_listen(executor, context, arguments: list[str]):
    """The run's exit status and the run statuses heard on /diagnostics meanwhile."""
    heard: list[tuple[int, str, dict[str, str]]] = []

    def on_diagnostics(msg) -> None:
        for name, (level, message, values) in conversions.parse_diagnostics(msg).items():
            if name == RUN_STATUS:
                heard.append((level, message, values))

    listener = Node("run_status_listener", context=context)
    subscription(listener, topics.DIAGNOSTICS, on_diagnostics)
    executor.add_node(listener)
    proc = subprocess.Popen([executable("adaptive-joint-run"), *arguments],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    with reaped(proc):
        assert spin_until(executor, lambda: proc.poll() is not None, 240.0), "no end"
        output = proc.stdout.read()
    # Acknowledged by this reader before the run's process ended: here, or about to be.
    spin_until(executor, lambda: bool(heard), 10.0)
    return proc.returncode, output, heard


def test_a_good_run_says_ok_with_its_summary(domain_id, context, executor, tmp_path):
    status, output, heard = run_and_listen(executor, context, [
        "sim1_p1", "--duration", "0.3", "--no-bag", "--out", str(tmp_path)])
    assert status == ExitStatus.OK, output
    assert len(heard) == 1, heard
    level, message, values = heard[0]
    assert level == ord(conversions.DIAG_OK)
    assert message.startswith("run: OK")
    assert values["scenario"] == "sim1_p1" and values["exit_status"] == "0"


def test_a_failed_run_says_error_with_the_reason(domain_id, context, executor, tmp_path):
    # The elbow's controller never starts: `false` runs instead, and exits 1.
    status, output, heard = run_and_listen(executor, context, [
        "sim1_p1", "--duration", "0.3", "--no-bag", "--out", str(tmp_path),
        "--node-prefix", "elbow_controller=false"])
    assert status == ExitStatus.NODE_FAILED, output
    assert len(heard) == 1, heard
    level, message, values = heard[0]
    assert level == ord(conversions.DIAG_ERROR)
    assert message.startswith("run: FAILED") and "elbow_controller" in message, message
    assert values["scenario"] == "sim1_p1"
