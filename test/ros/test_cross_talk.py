"""Two systems on one domain and one namespace: never a silent mix (issue 16). Both runs at
once each equal the offline run byte for byte or fail loudly naming the conflict; a
second plant started by hand refuses the run. (Two arms in two namespaces on one
domain both work: test_multiprocess.py::test_two_arms_side_by_side_in_namespaces.)"""

from __future__ import annotations

import subprocess

import pytest

from adaptive_joint_ctrl.bringup.supervision import executable
from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.core.simulation import simulate
from adaptive_joint_ctrl.output.exit_status import ExitStatus
from adaptive_joint_ctrl.output.run_files import write_run_outputs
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


def test_a_second_plant_on_the_domain_refuses_the_run(domain_id, tmp_path):
    """A plant started by hand in the root namespace (its /joint_states and /clock
    publishers, its name): the bring-up refuses to run beside it."""
    from adaptive_joint_ctrl.bringup.fastdds import child_environment

    # The bring-up's Fast DDS profile: the plant announces itself every 0.3 s, so the
    # bring-up sees it before its own first step (Fast DDS's default period is 3 s).
    (tmp_path / "plant").mkdir()
    plant = subprocess.Popen([executable("plant_sim")], stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True,
                             env=child_environment(tmp_path / "plant"))
    with reaped(plant):
        assert "waiting for controllers" in plant.stdout.readline()
        done = subprocess.run(run_command(tmp_path / "run"), capture_output=True, text=True,
                              timeout=240)
        plant.terminate()
    text = done.stdout + done.stderr
    assert done.returncode == ExitStatus.REFUSED, text
    assert CONFLICT in text and ("2 nodes named /plant_sim" in text
                                 or "2 publishers on /joint_states" in text), text
