"""The ros2_control interface through real processes (``adaptive-joint-run --interface
ros2_control``): the plant, the controllers (the joint controllers, or the computed-torque
node) and the gatherer run sim4_all in lockstep, byte for byte the offline run, and
sim1_p3 in realtime; the loop between the plant and the controllers is joint_states and
effort_controller/commands alone."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from rclpy.node import Node

from adaptive_joint_ctrl.bringup.supervision import executable
from adaptive_joint_ctrl.core.controller_specs import with_controller
from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.core.simulation import simulate
from adaptive_joint_ctrl.interface import topics
from adaptive_joint_ctrl.output.run_files import write_run_outputs
from adaptive_joint_ctrl.runtime import scheduling
from adaptive_joint_ctrl.testing import reaped, spin_until

BIN = Path(sys.executable).parent
MUX = "effort_command_mux"

pytestmark = pytest.mark.skipif(executable("plant_sim") is None,
                                reason="executables not installed (pip install -e .)")


@pytest.fixture
def gatherer_installed(tmp_path, monkeypatch):
    """``effort_command_mux`` as installed, for a venv whose entry points predate it."""
    if executable(MUX) is None:
        bin_dir = tmp_path / "bin"
        bin_dir.mkdir()
        script = bin_dir / MUX
        script.write_text(f"#!{sys.executable}\nfrom adaptive_joint_ctrl.nodes."
                          f"effort_command_mux import main\nmain()\n")
        script.chmod(0o755)
        monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    assert executable(MUX) is not None


def _run(args, out, log):
    """The bring-up's process, its output into the file ``log``."""
    return subprocess.Popen([str(BIN / "adaptive-joint-run"), *args, "--interface",
                             "ros2_control", "--out", str(out), "--no-bag", "--timeout",
                             "400"], stdout=log, stderr=subprocess.STDOUT, text=True)


def _graph(node: Node, joints) -> dict[str, set[str]]:
    """Who publishes and who reads the loop's topics now, by node name."""
    names = [f"/{j}/joint_state" for j in joints] + [f"/{j}/effort" for j in joints] + [
        "/joint_states", "/effort_controller/commands"]
    return {name: {f"pub:{i.node_name}" for i in node.get_publishers_info_by_topic(name)}
            | {f"sub:{i.node_name}" for i in node.get_subscriptions_info_by_topic(name)}
            for name in names}


@pytest.mark.parametrize("controller", [None, "computed_torque"])
def test_lockstep_sim4_all_is_the_offline_run_byte_for_byte(controller, gatherer_installed,
                                                            domain_id, tmp_path, context,
                                                            executor):
    scenario = load_scenario("sim4_all", {"timing.duration_s": 2.1})
    args = ["sim4_all", "--duration", "2.1"]
    if controller is not None:
        scenario, _ = with_controller(scenario, controller)
        args += ["--controller", controller]
    # Each joint's effort comes from its controller, or all from the computed-torque node.
    source = {j: topics.COMPUTED_TORQUE_NODE if controller else topics.controller_node_name(j)
              for j in scenario.joint_names}
    watcher = Node("graph_watcher", context=context)
    executor.add_node(watcher)
    seen: dict[str, set[str]] = {}
    log_path = tmp_path / "run.log"
    with log_path.open("w") as log, reaped(_run(args, tmp_path / "run", log)) as proc:
        def record() -> bool:
            for name, ends in _graph(watcher, scenario.joint_names).items():
                seen.setdefault(name, set()).update(ends)
            return proc.poll() is not None
        assert spin_until(executor, record, 600.0), "the run did not end"
    assert proc.returncode == 0, log_path.read_text()
    written = write_run_outputs(simulate(scenario), tmp_path / "offline")
    for name in ("timeseries", "metrics"):
        path = written[name]
        assert (tmp_path / "run" / path.name).read_bytes() == path.read_bytes(), name
    plant, mux = topics.PLANT_NODE, topics.EFFORT_MUX_NODE
    assert f"pub:{plant}" in seen["/joint_states"]
    assert {f"pub:{mux}", f"sub:{plant}"} <= seen["/effort_controller/commands"]
    assert {f"sub:{name}" for name in source.values()} <= seen["/joint_states"]
    for joint, name in source.items():
        assert not seen[f"/{joint}/joint_state"], seen  # no per-joint state at all
        # A joint's effort goes to the gatherer; the plant reads none.
        assert {f"pub:{name}", f"sub:{mux}"} <= seen[f"/{joint}/effort"]
        assert f"sub:{plant}" not in seen[f"/{joint}/effort"]


def test_realtime_sim1_p3(gatherer_installed, domain_id, tmp_path):
    # Under SCHED_FIFO where permitted (the gatherer's process too): on a loaded machine
    # the loop otherwise misses so many deadlines that the run diverges.
    fifo = ["--realtime-priority", "10"] if scheduling.fifo_permitted() else []
    out, log_path = tmp_path / "run", tmp_path / "run.log"
    with log_path.open("w") as log, reaped(_run(
            ["sim1_p3", "--duration", "1.0", "--timing-mode", "realtime", *fifo], out,
            log)) as proc:
        proc.wait(timeout=600)
    output = log_path.read_text()
    assert proc.returncode == 0, output
    assert "| sim1_p3 | shoulder |" in output and "run: OK" in output
    assert "effort_command_mux" in (out / "logs" / "effort_command_mux.log").read_text()
