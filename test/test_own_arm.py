"""Bringing one's own arm: a URDF path, its scenario written by ``arm_scenarios --urdf``,
every law's gains by the inertia rule at load time (``--controller NAME``), and the
README's own-arm commands as a user types them."""

from __future__ import annotations

import copy
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from adaptive_joint_ctrl.core import gain_scaling
from adaptive_joint_ctrl.core.controller_specs import (
    controller_section,
    load_controller_specs,
    with_controller,
)
from adaptive_joint_ctrl.core.scenario import load_scenario, scenario_from_dict
from adaptive_joint_ctrl.tools import arm_scenarios
from adaptive_joint_ctrl.tools.sim_cli import UsageError, load_for_run
from plant_sim.models import build_arm_model
from plant_sim.urdf_arm import ARM_CONFIGS, arm_urdf_path, robots_dir

REPO = Path(__file__).resolve().parents[1]
# A two-joint arm of example-robot-data that the package knows nothing of; its URDF
# allows 1.0 rad/s, less than a quarter turn's cycloid of 3 s needs (1.05 rad/s).
TWO_DOF_URDF = "asr_twodof_description/urdf/TwoDofs.urdf"
SHORT_S = "0.3"


def venv_command(name: str) -> str | None:
    beside = Path(sys.executable).parent / name
    return str(beside) if beside.is_file() else shutil.which(name)


def ur5_as_a_path(tmp_path: Path) -> Path:
    """ur5_p3 with its arm given as a copy of the UR5's URDF, the known arm's armature
    and its payload at tool0 (the path's payload frame is the last joint's)."""
    urdf = tmp_path / "ur5_robot.urdf"
    shutil.copy(arm_urdf_path("ur5"), urdf)
    arm = build_arm_model("ur5")
    model = arm._model  # the Pinocchio model, for tool0's placement on the last body
    tool0 = model.frames[model.getFrameId(ARM_CONFIGS["ur5"].payload_frame)]
    assert tool0.parentJoint == model.njoints - 1
    raw = copy.deepcopy(load_scenario("ur5_p3").raw)
    raw["name"] = "ur5_path"
    raw["plant"].update({"model": str(urdf), "armature": ARM_CONFIGS["ur5"].armature,
                         "payload_offset_m": [float(v) for v in tool0.placement.translation]})
    path = tmp_path / "ur5_path.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False), encoding="utf-8")
    return path


def test_ur5_as_a_urdf_path_gets_every_law_of_controllers_ur5_yaml(tmp_path):
    """``--controller NAME`` on the UR5 as a URDF path takes, for every law of the
    comparison, the gains of the generated ``controllers_ur5.yaml`` (the thesis law's:
    ur5_p3's own), value for value."""
    path = ur5_as_a_path(tmp_path)
    known = load_scenario("ur5_p3")
    specs = load_controller_specs(model="ur5")
    assert [s.name for s in specs] == list(gain_scaling.COMPARISON_LAWS)
    for spec in specs:
        chosen, _ = load_for_run(str(path), {}, spec.name)
        assert chosen.model_kind == str(tmp_path / "ur5_robot.urdf")
        assert chosen.raw["controller"] == controller_section(spec, known), spec.name


def two_dof_urdf(tmp_path: Path, name: str = "my_arm.urdf") -> Path:
    urdf = tmp_path / name
    shutil.copy(robots_dir() / TWO_DOF_URDF, urdf)
    return urdf


def test_an_unknown_law_on_a_urdf_path_is_refused_in_one_line_naming_the_known(tmp_path):
    urdf = two_dof_urdf(tmp_path)
    out = tmp_path / "my_arm.yaml"
    assert arm_scenarios.main(["--urdf", str(urdf), "--out", str(out)]) == 0
    with pytest.raises(UsageError) as refused:
        load_for_run(str(out), {}, "nope")
    line = str(refused.value)
    assert "\n" not in line and "'nope'" in line
    assert all(name in line for name in gain_scaling.COMPARISON_LAWS), line
    done = subprocess.run([sys.executable, "-m", "adaptive_joint_ctrl.tools.sim_cli",
                           str(out), "--controller", "nope", "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1 and "known: thesis" in done.stderr


def test_the_chosen_motion_keeps_within_the_urdf_limits(tmp_path):
    """The TwoDofs arm: a quarter turn would pass its 1.0 rad/s, so each joint moves
    0.9 of what the velocity limit allows at p = 3 s (1.35 rad); within the position and
    effort limits (check_motion)."""
    urdf = two_dof_urdf(tmp_path)
    cases = arm_scenarios.choose_motion(str(urdf), payload_kg=1.0)
    model = cases.arm()
    assert cases.start_rad == (0.0, 0.0)
    for a, b, v_max in zip(cases.start_rad, cases.goal_rad, model.velocity_limits):
        assert 2.0 * abs(b - a) / arm_scenarios.MOTION_TIME_S <= 0.9 * v_max + 1e-12
    assert cases.goal_rad == pytest.approx((1.35, 1.35))
    assert max(arm_scenarios.check_motion(cases)) <= 1.0


def test_a_payload_beyond_the_effort_limits_is_refused_in_one_line(tmp_path, capsys):
    urdf = tmp_path / "ur5_robot.urdf"
    shutil.copy(arm_urdf_path("ur5"), urdf)
    out = tmp_path / "heavy.yaml"
    status = arm_scenarios.main(["--urdf", str(urdf), "--out", str(out),
                                 "--payload-kg", "500"])
    err = capsys.readouterr().err
    assert status == 2 and not out.exists()
    assert len(err.strip().splitlines()) == 1 and "effort limit" in err
    assert "shoulder_lift_joint" in err


def test_a_written_scenario_of_a_known_urdf_has_the_rules_thesis_gains(tmp_path):
    """The scenario ``--urdf`` writes carries the thesis law's gains by the rule, and
    ``--controller thesis`` (the rule's, on a path) leaves its law unchanged."""
    urdf = two_dof_urdf(tmp_path)
    out = tmp_path / "my_arm.yaml"
    assert arm_scenarios.main(["--urdf", str(urdf), "--out", str(out), "--payload-kg",
                               "1"]) == 0
    scenario = load_scenario(str(out))
    assert scenario.model_kind == str(urdf.resolve())
    assert scenario.raw["controller"]["joints"] == gain_scaling.thesis_law_gains(scenario)
    _, changed = with_controller(scenario, "thesis")
    assert not changed


# --- the README's own section ------------------------------------------------------------

def readme_section() -> str:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    start = text.index("## Bring your own arm")
    end = text.index("\n## ", start + 1) if "\n## " in text[start + 1:] else len(text)
    return text[start:end]


def readme_block(language: str, section: str | None = None) -> str:
    found = re.search(rf"```{language}\n(.*?)```", section or readme_section(), re.S)
    assert found, f"no {language} block in the own-arm section"
    return found.group(1)


def arms_doc_section() -> str:
    """docs/arms.md's own-arm section, where the hand-written scenario is."""
    text = (REPO / "docs" / "arms.md").read_text(encoding="utf-8")
    start = text.index("### Bring your own arm")
    return text[start:text.index("\n## ", start)]


def readme_commands() -> list[list[str]]:
    """The section's shell lines, comments dropped, ``.venv/bin/`` resolved."""
    commands = []
    for line in readme_block("sh").splitlines():
        words = shlex.split(line, comments=True)
        if not words:
            continue
        program = words[0].removeprefix(".venv/bin/")
        resolved = sys.executable if program == "python" else venv_command(program)
        if resolved is None:
            pytest.skip(f"{program} not installed (pip install -e .)")
        commands.append([resolved, *words[1:]])
    return commands


def shortened(command: list[str]) -> list[str]:
    name = Path(command[0]).name
    if name == "adaptive-joint-sim":
        return [*command, "--set", f"timing.duration_s={SHORT_S}"]
    if name == "adaptive-joint-run":
        return [*command, "--duration", SHORT_S]
    return command


def run_in(tmp_path: Path, command: list[str]) -> subprocess.CompletedProcess:
    done = subprocess.run(shortened(command), cwd=tmp_path, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, (command, done.stdout[-2000:], done.stderr[-2000:])
    return done


def test_the_readme_own_arm_commands_finish_offline(tmp_path):
    """The README's commands, on a URDF of an arm the package does not know, copied to
    tmp as ``my_arm.urdf``: the scenario is written and every offline run ends ok."""
    two_dof_urdf(tmp_path)
    commands = [c for c in readme_commands() if Path(c[0]).name != "adaptive-joint-run"]
    assert len(commands) >= 2 and "--urdf" in commands[0]
    run_in(tmp_path, commands[0])
    for command in commands[1:]:
        done = run_in(tmp_path, command)
        assert done.stdout.strip().endswith("; ok"), done.stdout


def test_the_minimal_scenario_of_docs_arms_runs_with_controller_thesis(tmp_path):
    """docs/arms.md's hand-written scenario, its model path and joint names made those of
    a copy of the two-joint arm, runs to the end with ``--controller thesis``."""
    urdf = two_dof_urdf(tmp_path)
    text = urdf.read_text(encoding="utf-8")
    urdf.write_text(text.replace('name="J1"', 'name="joint_a"')
                    .replace('name="J2"', 'name="joint_b"'), encoding="utf-8")
    raw = yaml.safe_load(readme_block("yaml", arms_doc_section()))
    raw["plant"]["model"] = str(urdf)
    scenario_from_dict(raw)
    path = tmp_path / "my_arm.yaml"
    path.write_text(yaml.safe_dump(raw), encoding="utf-8")
    done = run_in(tmp_path, [sys.executable, "-m", "adaptive_joint_ctrl.tools.sim_cli",
                             str(path), "--controller", "thesis", "--out", "out/minimal",
                             "--set", f"timing.duration_s={SHORT_S}"])
    assert done.stdout.strip().endswith("; ok"), done.stdout


@pytest.mark.timeout(600)
def test_the_readme_own_arm_command_over_ros_finishes(tmp_path, domain_id):
    """The README's ``adaptive-joint-run`` line on the written scenario: one controller
    process per joint, ``run: OK``."""
    two_dof_urdf(tmp_path)
    commands = readme_commands()
    run_in(tmp_path, commands[0])
    ros = [c for c in commands if Path(c[0]).name == "adaptive-joint-run"]
    assert ros, "no adaptive-joint-run line in the README's own-arm section"
    for command in ros:
        done = run_in(tmp_path, command)
        assert done.stdout.strip().splitlines()[-1] == "run: OK", done.stdout[-2000:]
