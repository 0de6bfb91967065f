"""launch/arm.launch.py builds the nodes ``adaptive-joint-run`` starts, from the scenario's
generated params file, in the namespace and on the arm's clock.

It needs ros2/launch and launch_ros, which are not on the package index: where they are
not importable the test skips and says so (it runs where a ROS install or the upstream
sources provide them; the launch file was also checked by hand with ``ros2 launch``).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

LAUNCH_FILE = Path(__file__).resolve().parents[1] / "launch" / "arm.launch.py"
REASON = ("ros2/launch and launch_ros are not installed here (not on PyPI): "
          "launch/arm.launch.py is checked where they are")
launch = pytest.importorskip("launch", reason=REASON)
pytest.importorskip("launch_ros", reason=REASON)


def load_launch_file():
    spec = importlib.util.spec_from_file_location("arm_launch", LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def built_nodes(monkeypatch, tmp_path, **arguments):
    """What the launch file builds for ``arguments``: each node's keyword arguments."""
    from launch.launch_context import LaunchContext

    module = load_launch_file()
    share = tmp_path / "share"
    (share / "config" / "params").mkdir(parents=True)
    (share / "config" / "params" / "sim1_p1.yaml").write_text("{}\n")
    monkeypatch.setattr(module, "get_package_share_directory", lambda _package: str(share))
    monkeypatch.setattr(module, "Node", lambda **kwargs: kwargs)
    context = LaunchContext()
    for name, default, _ in module.ARGUMENTS:
        context.launch_configurations[name] = arguments.get(name, default)
    description = module.generate_launch_description()
    assert {a.name for a in description.entities[:-1]} == {n for n, _, _ in module.ARGUMENTS}
    return module._arm(context), share


def test_the_arm_in_a_namespace(monkeypatch, tmp_path):
    nodes, share = built_nodes(monkeypatch, tmp_path, namespace="arm1",
                               timing_mode="realtime")
    assert [n["name"] for n in nodes] == ["reference_generator", "shoulder_controller",
                                          "elbow_controller", "plant_sim"]
    for node in nodes:
        assert node["namespace"] == "/arm1"
        assert node["remappings"] == [("/clock", "clock")]
        assert node["parameters"][0] == str(share / "config" / "params" / "sim1_p1.yaml")
    assert nodes[-1]["parameters"][1] == {"timing_mode": "realtime"}


def test_a_recorded_arm(monkeypatch, tmp_path):
    nodes, _ = built_nodes(monkeypatch, tmp_path, record_bag="true",
                           bag_output=str(tmp_path / "bag"))
    recorder = nodes[-1]
    assert recorder["executable"] == "bag_record"
    assert recorder["arguments"][:4] == ["--output", str(tmp_path / "bag"), "--custom-data",
                                         "adaptive_joint_ctrl.scenario=sim1_p1"]
    assert "/shoulder_controller/controller_state" in recorder["arguments"]
    assert nodes[-2]["parameters"][1]["extra_subscribers"] == 1  # the plant waits for it


def test_a_bad_timing_mode_is_refused(monkeypatch, tmp_path):
    with pytest.raises(ValueError, match="timing_mode"):
        built_nodes(monkeypatch, tmp_path, timing_mode="fast")


def test_a_composed_arm(monkeypatch, tmp_path):
    import yaml

    nodes, share = built_nodes(monkeypatch, tmp_path, composed="true", namespace="arm1",
                               record_bag="true", bag_output=str(tmp_path / "bag"))
    container, recorder = nodes
    assert container["executable"] == "arm_container" and "name" not in container
    assert container["namespace"] == "/arm1"
    assert container["remappings"] == [("/clock", "clock")]
    params_file, overrides = container["parameters"]
    assert params_file == str(share / "config" / "params" / "sim1_p1.yaml")
    # Per node: a process's own parameters would reach every node that declares them.
    sections = yaml.safe_load(open(overrides, encoding="utf-8"))
    assert sections["/**/plant_sim"]["ros__parameters"] == {"timing_mode": "lockstep",
                                                          "extra_subscribers": 1}
    assert sections["/**/shoulder_controller"]["ros__parameters"] == {"extra_subscribers": 1}
    assert recorder["executable"] == "bag_record"
