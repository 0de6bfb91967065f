"""A node process's params file is parsed once, by rcl in ``rclpy.init``: nothing of the
package reads or parses it on the way to a running node. A file rcl refuses, or one that
sets nothing for the process's nodes, is refused in one line that names it; the file is
read again only then, to say why."""

from __future__ import annotations

import builtins
import io
import subprocess
from pathlib import Path

import pytest
import yaml
from rclpy.context import Context
from rclpy.node import Node

from adaptive_joint_ctrl.runtime.node_process import (
    init_node_process,
    refuse_unused_params_files,
)
from adaptive_joint_ctrl.runtime.params import params_files, unused_params_files_refusal

GOOD = "/**/plant_sim:\n  ros__parameters:\n    duration: 1.5\n    miss_seed: 3\n"
# Every PyYAML entry point that reads a document.
YAML_LOADERS = ("safe_load", "load", "full_load", "unsafe_load", "safe_load_all", "load_all",
                "compose", "compose_all", "parse", "scan")


def command_line(*files: Path) -> list[str]:
    args = ["plant_sim", "--ros-args"]
    for path in files:
        args += ["--params-file", str(path)]
    return args


@pytest.fixture()
def fresh_context(domain_id):
    """An rclpy ``Context`` that ``init_node_process`` initialises (or refuses)."""
    ctx = Context()
    yield ctx
    ctx.try_shutdown()


def test_rcl_is_the_only_parser_of_a_params_file(fresh_context, tmp_path, monkeypatch):
    path = tmp_path / "params.yaml"
    path.write_text(GOOD, encoding="utf-8")

    def no_parse(*_args, **_kwargs):
        raise AssertionError("the params file is parsed by PyYAML")

    for name in YAML_LOADERS:
        monkeypatch.setattr(yaml, name, no_parse)
    opened = []
    real_open = builtins.open

    def recording_open(file, *args, **kwargs):
        opened.append(str(file))
        return real_open(file, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", recording_open)
    monkeypatch.setattr(io, "open", recording_open)
    args = command_line(path)
    init_node_process(args, context=fresh_context)
    node = Node("plant_sim", context=fresh_context)
    try:
        refuse_unused_params_files([node], params_files(args))
        values = {name: p.value for name, p in node._parameter_overrides.items()}
    finally:
        node.destroy_node()
    assert values == {"duration": 1.5, "miss_seed": 3}
    assert str(path) not in opened


@pytest.mark.parametrize("content, reason", [
    (None, "No such file or directory"),
    ("directory", "Is a directory"),
    (bytes(range(128, 256)) * 4, "not a text file (UTF-8 YAML)"),
    (b"caf\xe9: 1\n", "not a text file (UTF-8 YAML)"),
    (b"plant_sim:\n  ros__parameters:\n    duration: [1.0\n    x: 2\n",
     "line 4, column 6: YAML syntax error"),
    (b"/**/plant_sim:\n  duration: 1.0\n", "section '/**/plant_sim' holds no ros__parameters"),
    (b"- a\n- b\n", "must map node names"),
    # PyYAML takes it; rcl's own reason is given.
    (b"/**/plant_sim:\n  ros__parameters:\n    initial_positions: [1.0, a]\n",
     "Sequence should be of same type"),
    (b"", "it is empty: it sets no parameter"),
])
def test_a_params_file_rcl_refuses_is_one_line_naming_it(fresh_context, tmp_path, capfd,
                                                          content, reason):
    path = tmp_path / "params.yaml"
    if content == "directory":
        path.mkdir()
    elif content is not None:
        path.write_bytes(content)
    with pytest.raises(ValueError) as refused:
        init_node_process(command_line(path), context=fresh_context)
    message = str(refused.value)
    assert message.startswith(f"params file {path}: ") and reason in message, message
    assert "\n" not in message
    # rcl's own "Failed to parse global arguments" is held back: the refusal is the line.
    assert capfd.readouterr().err == ""


@pytest.mark.parametrize("content, reason", [
    ("hello\n", "must map node names"),
    ("# only a comment\n", "it is empty"),
    ("other_node:\n  ros__parameters:\n    duration: 1.0\n",
     "it sets no parameter of /plant_sim (its sections: other_node)"),
    ("/**/plant_sim:\n  ros__parameters: {}\n", "it sets no parameter of /plant_sim"),
])
def test_a_params_file_that_sets_nothing_for_the_node_is_refused(fresh_context, tmp_path,
                                                                 content, reason):
    """rcl takes these, and gives the node no parameter: that is what is refused."""
    path = tmp_path / "params.yaml"
    path.write_text(content, encoding="utf-8")
    args = command_line(path)
    init_node_process(args, context=fresh_context)
    node = Node("plant_sim", context=fresh_context)
    try:
        with pytest.raises(ValueError) as refused:
            refuse_unused_params_files([node], params_files(args))
    finally:
        node.destroy_node()
    message = str(refused.value)
    assert message.startswith(f"params file {path}: ") and reason in message, message
    assert "/plant_sim" in message and "\n" not in message


def test_one_node_of_a_process_set_by_the_file_is_enough(fresh_context, tmp_path):
    """A process's nodes share its params files: a file that names one of them is used."""
    path = tmp_path / "params.yaml"
    path.write_text(GOOD, encoding="utf-8")
    args = command_line(path)
    init_node_process(args, context=fresh_context)
    nodes = [Node(name, context=fresh_context) for name in ("plant_sim", "elbow_controller")]
    try:
        assert unused_params_files_refusal(nodes, params_files(args)) == ""
        assert "elbow_controller" in unused_params_files_refusal(nodes[1:], params_files(args))
    finally:
        for node in nodes:
            node.destroy_node()


def test_an_empty_file_beside_a_good_one_is_refused(fresh_context, tmp_path):
    good, empty = tmp_path / "good.yaml", tmp_path / "empty.yaml"
    good.write_text(GOOD, encoding="utf-8")
    empty.write_bytes(b"")
    with pytest.raises(ValueError, match=f"params file {empty}: it is empty"):
        init_node_process(command_line(good, empty), context=fresh_context)


def test_a_node_process_refuses_other_nodes_sections_before_it_logs(domain_id, tmp_path):
    """The node is refused at its first declare, before its start-up log line."""
    from adaptive_joint_ctrl.bringup.supervision import executable

    path = tmp_path / "params.yaml"
    path.write_text(GOOD, encoding="utf-8")
    done = subprocess.run([executable("joint_controller"), "--ros-args", "--params-file",
                           str(path)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    assert (f"params file {path}: it sets no parameter of /joint_controller (its sections: "
            "/**/plant_sim)") in done.stderr, done.stderr
    assert done.stderr.strip().count("\n") == 0, done.stderr
