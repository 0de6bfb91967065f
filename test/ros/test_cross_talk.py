"""Two systems on one domain and one namespace: never a silent mix (issue 16). Both runs at
once each equal the offline run byte for byte or fail loudly naming the conflict; a
foreign publisher on a run's topic refuses the run. (Two arms in two namespaces on one
domain both work: test_multiprocess.py::test_two_arms_side_by_side_in_namespaces.)"""

from __future__ import annotations

import subprocess

import pytest
from rclpy.node import Node

from adaptive_joint_ctrl.bringup.supervision import executable
from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.core.simulation import simulate
from adaptive_joint_ctrl.interface import conversions, topics
from adaptive_joint_ctrl.output.exit_status import ExitStatus
from adaptive_joint_ctrl.output.run_files import write_run_outputs
from adaptive_joint_ctrl.runtime.endpoints import publisher
from adaptive_joint_ctrl.testing import reaped

pytestmark = pytest.mark.skipif(executable("adaptive-joint-run") is None,
                                reason="console scripts not installed")
CONFLICT = "another system runs in namespace /"


def run_command(out) -> list[str]:
    return [executable("adaptive-joint-run"), "sim1_p1", "--duration", "0.3", "--no-bag",
            "--out", str(out), "--timeout", "120"]


def test_two_bring_ups_in_one_namespace_each_equal_offline_or_say_why(domain_id, tmp_path):
    """The issue's case: both used to exit 0 with a 23.8 rad max error."""
    runs = {name: subprocess.Popen(run_command(tmp_path / name), stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True)
            for name in ("first", "second")}
    texts = {}
    for name, proc in runs.items():
        with reaped(proc):
            texts[name], _ = proc.communicate(timeout=240)
    offline = write_run_outputs(simulate(load_scenario("sim1_p1", {"timing.duration_s": 0.3})),
                                tmp_path / "offline")
    refused = 0
    for name, proc in runs.items():
        if proc.returncode == 0:
            for kind, suffix in (("timeseries", "csv"), ("metrics", "json")):
                assert (tmp_path / name / f"{kind}.{suffix}").read_bytes() == \
                    offline[kind].read_bytes(), (name, texts[name])
        else:
            assert proc.returncode == ExitStatus.REFUSED, texts[name]
            assert CONFLICT in texts[name], texts[name]
            assert "nodes named /" in texts[name] or "publishers on /" in texts[name]
            refused += 1
    # Started together, each sees the other's nodes before its first step.
    assert refused >= 1, texts


def test_a_foreign_publisher_on_a_run_topic_refuses_the_run(domain_id, context, executor,
                                                            tmp_path):
    rogue = Node("rogue_plant", context=context)
    pub = publisher(rogue, topics.JOINT_STATES)
    executor.add_node(rogue)
    pub.publish(conversions.joint_state_msg(0, ["shoulder", "elbow"], [0.0, 0.0], [0.0, 0.0]))
    proc = subprocess.Popen(run_command(tmp_path / "run"), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    with reaped(proc):
        while proc.poll() is None:
            executor.spin_once(timeout_sec=0.1)  # the rogue stays in the graph meanwhile
        text = proc.stdout.read()
    assert proc.returncode == ExitStatus.REFUSED, text
    # (The graph may give an endpoint before its node's name.)
    assert "2 publishers on /joint_states (" in text and "/plant_sim" in text, text
