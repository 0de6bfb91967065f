"""config/params/*.yaml are generated from the scenarios and must stay up to date; the
parameter checks refuse what the descriptors promise to refuse; a params file or a -p
that sets nothing, or a name the node does not know, is refused in one line (real
processes); rate limiting works."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import pytest
import yaml
from rclpy.node import Node

from adaptive_joint_ctrl.core.controllers import law_types
from adaptive_joint_ctrl.core.scenario import list_scenarios, load_scenario
from adaptive_joint_ctrl.interface.parameters import ParameterSpec, law_params, refusal
from adaptive_joint_ctrl.interface.params_files import (
    PARAMS_DIR,
    params_file_text,
    scenario_params,
    stale_params_files,
)
from adaptive_joint_ctrl.runtime.diagnostics import Counters, RateLimiter


def test_every_scenario_has_an_up_to_date_params_file():
    assert stale_params_files() == [], (
        "run: .venv/bin/python -m adaptive_joint_ctrl.interface.params_files --write")


def test_params_file_reproduces_the_scenario_values():
    scenario = load_scenario("ch5_est_p3")
    sections = yaml.safe_load(params_file_text(scenario))
    shoulder = sections["/**/shoulder_controller"]["ros__parameters"]
    assert shoulder["inertia_estimate.coupled_joint"] == "elbow"
    assert shoulder["inertia_estimate.cos_coefficient"] == 5.85248
    assert shoulder["c3"] == 0.1 and isinstance(shoulder["p2"], float)
    assert shoulder["autostart"] is True
    plant = sections["/**/plant_sim"]["ros__parameters"]
    assert plant["initial_positions"] == [-math.pi / 2, 0.0]
    assert sections["/**/reference_generator"]["ros__parameters"]["use_sim_time"] is True
    # Keys that match the node in any namespace: /arm1/plant_sim as well as /plant_sim.
    assert set(sections) == {"/**/plant_sim", "/**/reference_generator",
                             "/**/shoulder_controller", "/**/elbow_controller"}
    assert len(list(PARAMS_DIR.glob("*.yaml"))) >= len(list_scenarios())


def test_every_registered_law_type_gets_its_parameters():
    for name, law_type in law_types().items():
        names = {p.name for p in law_params(name)}
        assert {spec.name for spec in law_type.parameters} <= names
        assert "inertia_estimate.constant" in names


def test_refusal_reasons():
    number = ParameterSpec("p", 1.0, "", 0.0, 10.0)
    assert number.refusal(5.0) == ""
    assert "finite" in number.refusal(math.nan)
    assert ">=" in number.refusal(-1.0)
    assert "<=" in number.refusal(11.0)
    assert "number" in number.refusal("x")
    assert "number" in number.refusal(True)
    choice = ParameterSpec("c", "a", "", choices=("a", "b"))
    assert choice.refusal("b") == "" and "one of" in choice.refusal("z")
    integer = ParameterSpec("i", 1, "", 0, 5)
    assert "integer" in integer.refusal(1.5)
    # A node checks itself only what its descriptor cannot state: rclpy checks the rest.
    assert refusal(number, -1.0) == "" and "one of" in refusal(choice, "z")


@pytest.mark.parametrize("value, reason", [(-1.0, "range"), (math.nan, "range"),
                                           (11.0, "range"), (True, "type"), ("x", "type")])
def test_the_descriptor_refuses_what_the_spec_refuses(context, value, reason):
    """The range and type of a spec are one rule, enforced at start-up by rclpy from the
    descriptor the spec gives."""
    from rclpy.parameter import Parameter

    from adaptive_joint_ctrl.runtime.params import declare

    number = ParameterSpec("p", 1.0, "", 0.0, 10.0)
    assert number.refusal(value)
    node = Node("spec_check", context=context,
                parameter_overrides=[Parameter("p", value=value)])
    try:
        with pytest.raises(ValueError, match="parameter p"):
            declare(node, [number])
    finally:
        node.destroy_node()


def test_rate_limiter_and_counters():
    now = [0.0]
    limiter = RateLimiter(1.0, clock=lambda: now[0])
    assert limiter.allow("k") == (True, 0)
    assert limiter.allow("k") == (False, 0)
    assert limiter.allow("other") == (True, 0)
    now[0] = 1.5
    assert limiter.allow("k") == (True, 1)
    counters = Counters(("steps",), ("non_finite",))
    counters.add("steps", 3)
    assert not counters.any_bad()
    counters.add("non_finite")
    assert counters.any_bad() and counters.as_dict() == {"steps": 3, "non_finite": 1}


def test_the_generated_tables_of_the_docs_are_up_to_date():
    """docs/ros_interface.md's topic and parameter tables come from interface/topics.py
    and interface/parameters.py, the specs the nodes declare."""
    from adaptive_joint_ctrl.interface import doc_tables

    assert not doc_tables.is_stale(), (
        "run: .venv/bin/python -m adaptive_joint_ctrl.interface.doc_tables --write")
    text = doc_tables.DOC_PATH.read_text(encoding="utf-8")
    for params in (doc_tables.specs.plant_params(), doc_tables.specs.controller_params()):
        for param in params:
            assert f"| `{param.name}` |" in text, param.name


def test_a_stale_docs_table_is_seen(tmp_path):
    from adaptive_joint_ctrl.interface import doc_tables

    page = tmp_path / "page.md"
    current = doc_tables.DOC_PATH.read_text(encoding="utf-8")
    page.write_text(current.replace("| `effort_timeout` |", "| `effort_timeout_s` |"),
                    encoding="utf-8")
    assert doc_tables.is_stale(page)
    page.write_text(current, encoding="utf-8")
    assert not doc_tables.is_stale(page)



def test_autostart_is_what_the_params_file_says():
    """The bring-up overrides no node's autostart: its params file states the plant's
    (it steps on ~/start), and the controllers activate themselves as the file says."""
    from adaptive_joint_ctrl.bringup.supervision import system_nodes
    from adaptive_joint_ctrl.interface.topics import PLANT_NODE

    scenario = load_scenario("sim1_p1")
    for node in system_nodes(scenario, "lockstep", 1):
        assert "autostart" not in node.parameters, node
    sections = scenario_params(scenario, {PLANT_NODE: {"autostart": False}})
    assert sections["/**/plant_sim"]["ros__parameters"]["autostart"] is False
    assert sections["/**/shoulder_controller"]["ros__parameters"]["autostart"] is True


def run_node(executable_name: str, *ros_args: str) -> subprocess.CompletedProcess:
    """A node's process with ``--ros-args ros_args``, bounded (a node that takes what it
    should refuse runs until killed: the timeout fails the test)."""
    from adaptive_joint_ctrl.bringup.supervision import executable

    command = [executable(executable_name), "--ros-args", *ros_args]
    return subprocess.run(command, capture_output=True, text=True, timeout=60)


def scenario_file_with(tmp_path: Path, node: str, extra: dict) -> Path:
    """sim1_p1's params file with ``extra`` added to ``node``'s section."""
    sections = yaml.safe_load(params_file_text(load_scenario("sim1_p1")))
    sections[f"/**/{node}"]["ros__parameters"].update(extra)
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(sections), encoding="utf-8")
    return path


@pytest.mark.parametrize("content, reason", [
    (b"", "it is empty"),
    (b"hello\n", "must map node names"),
    (b"/**/plant_sim:\n  duration: 1.0\n", "holds no ros__parameters"),
    (bytes(range(128, 256)) * 4, "not a text file"),
])
def test_a_params_file_that_sets_nothing_is_refused_naming_it(domain_id, tmp_path, content,
                                                               reason):
    path = tmp_path / "params.yaml"
    path.write_bytes(content)
    done = run_node("plant_sim", "--params-file", str(path))
    assert done.returncode == 2, done.stderr
    assert f"params file {path}: " in done.stderr and reason in done.stderr, done.stderr
    assert done.stderr.strip().count("\n") == 0, done.stderr


@pytest.mark.parametrize("executable_name, node, key, near", [
    ("joint_controller", "shoulder_controller", "p_2", "p2"),
    ("plant_sim", "plant_sim", "durationx", "duration"),
])
def test_a_misspelled_key_of_the_nodes_section_is_refused(domain_id, tmp_path,
                                                          executable_name, node, key, near):
    path = scenario_file_with(tmp_path, node, {key: 1.0})
    done = run_node(executable_name, "-r", f"__node:={node}", "--params-file", str(path))
    assert done.returncode == 2, done.stderr
    assert f"unknown parameters {key!r} (did you mean {near!r}?)" in done.stderr, done.stderr
    assert "Traceback" not in done.stderr


def test_a_joint_the_arm_does_not_have_is_refused(domain_id):
    done = run_node("joint_controller", "-p", "joint:=sholder")
    assert done.returncode == 2, done.stderr
    assert "joint 'sholder' is not a joint of the arm (did you mean 'shoulder'?)" in \
        done.stderr, done.stderr
    assert "['shoulder', 'elbow']" in done.stderr, done.stderr


def test_a_controllers_limits_are_the_fields_of_joint_limits():
    """limits.* are declared once, on core.guard.JointLimits: the node's specs, the
    params file and the docs rows come from its fields."""
    from dataclasses import fields

    from adaptive_joint_ctrl.core.guard import JointLimits
    from adaptive_joint_ctrl.interface.parameters import controller_params

    limits = {p.name: p for p in controller_params() if p.name.startswith("limits.")}
    assert list(limits) == [f"limits.{item.name}" for item in fields(JointLimits)]
    defaults = JointLimits()
    for name, spec in limits.items():
        assert spec.read_only and spec.default == getattr(defaults, name[len("limits."):])
    assert (limits["limits.velocity"].min_value, limits["limits.upper"].max_value) == (0.0, 1e3)
