"""The nodes of one arm's system, for a scenario: what ``adaptive-joint-run`` starts and what
``launch/arm.launch.py`` launches, named once here so that the two start the same system:
one process per node, or all of them in one ``arm_container`` process (composed).

Each node gets the scenario's generated params file (``interface/params_files.py``), the
namespace, the clock remap (``interface/topics.py``: ``/clock:=clock``) and the overrides its
starter adds (the bring-up: ``extra_subscribers``, ``autostart:=false`` for the managed
controllers, which it activates itself; the launch file: ``timing_mode``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from adaptive_joint_ctrl.core.scenario import Scenario
from adaptive_joint_ctrl.interface import topics
from adaptive_joint_ctrl.interface.params_files import (
    CENTRALIZED_KNOWLEDGE,
    ROS2_CONTROL,
    mux_values,
    section_key,
    state_readers_values,
)


@dataclass(frozen=True)
class NodeLaunch:
    """One node: its executable, node name, parameter overrides (on top of the params
    file), and whether it is a managed (lifecycle) node."""

    executable: str
    name: str
    parameters: dict[str, Any] = field(default_factory=dict)
    managed: bool = False


def arm_nodes(scenario: Scenario, plant: Mapping[str, Any] | None = None,
              controllers: Mapping[str, Any] | None = None,
              reference: Mapping[str, Any] | None = None,
              gatherer: Mapping[str, Any] | None = None) -> list[NodeLaunch]:
    """The reference generator, one ``joint_controller`` per joint (one
    ``computed_torque_controller`` for every joint, for a centralized law), the gatherer
    on the ros2_control interface, and the plant, in the order they are started, with
    the given overrides for each kind."""
    nodes = [NodeLaunch("reference_generator", topics.REFERENCE_NODE, dict(reference or {}))]
    if is_centralized(scenario):
        # The computed-torque node waits for no count of readers of its answers.
        central = {k: v for k, v in (controllers or {}).items() if k != "extra_subscribers"}
        nodes.append(NodeLaunch(topics.COMPUTED_TORQUE_NODE, topics.COMPUTED_TORQUE_NODE,
                                central, managed=True))
    for joint in () if is_centralized(scenario) else scenario.joint_names:
        nodes.append(NodeLaunch("joint_controller", topics.controller_node_name(joint),
                                dict(controllers or {}), managed=True))
    if uses_gatherer(scenario):
        nodes.append(NodeLaunch(topics.EFFORT_MUX_NODE, topics.EFFORT_MUX_NODE,
                                {**mux_values(scenario), **(gatherer or {})}))
    # A params file of the arm on per_joint, put on ros2_control by an override.
    nodes.append(NodeLaunch("plant_sim", topics.PLANT_NODE,
                            {**state_readers_values(scenario), **(plant or {})}))
    return nodes


def interface_overrides(interface: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """The plant's and the controllers' overrides that put an arm whose params file says
    otherwise on ``interface`` (``per_joint`` or ``ros2_control``)."""
    if interface == ROS2_CONTROL:
        return ({"interface": ROS2_CONTROL},
                {"state_interface": "joint_states"})
    return {"interface": "per_joint"}, {"state_interface": "per_joint"}


def uses_gatherer(scenario: Scenario) -> bool:
    """Whether ``scenario``'s arm runs on the ros2_control interface: its controllers'
    efforts (the joint controllers' or the computed-torque node's) reach the plant
    through ``effort_command_mux``."""
    return scenario.interface == ROS2_CONTROL


def is_centralized(scenario: Scenario) -> bool:
    """Whether one node serves every joint of ``scenario``'s law (computed torque)."""
    return scenario.controller_type in CENTRALIZED_KNOWLEDGE


def controller_states(scenario: Scenario) -> dict[str, str]:
    """Each joint's controller state topic for ``scenario``, relative to the namespace."""
    if is_centralized(scenario):
        return {j: topics.resolve(topics.computed_torque_state(j).name, "",
                                  topics.COMPUTED_TORQUE_NODE).lstrip("/")
                for j in scenario.joint_names}
    return {j: topics.controller_state_name(j).lstrip("/") for j in scenario.joint_names}


def ros_arguments(node: NodeLaunch, namespace: str, params_file: str) -> list[str]:
    """``--ros-args`` of ``node`` (after the executable): name, namespace, clock remap,
    params file and overrides."""
    return ["--ros-args", "-r", f"__node:={node.name}",
            *_process_arguments(namespace, params_file, node.parameters)]


def _process_arguments(namespace: str, params_file: str, parameters: Mapping[str, Any]
                       ) -> list[str]:
    """What every node of a process gets: namespace, clock remap, params file, ``-p``."""
    args = []
    ns = topics.normalize_namespace(namespace)
    if ns:
        args += ["-r", f"__ns:={ns}"]
    args += ["-r", "{}:={}".format(*topics.CLOCK_REMAP), "--params-file", str(params_file)]
    for key, value in parameters.items():
        args += ["-p", f"{key}:={_ros_value(value)}"]
    return args


def _ros_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


# The executable that hosts every node of an arm in one process (nodes/arm_container.py).
CONTAINER_EXECUTABLE = "arm_container"


def node_overrides(nodes: Sequence[NodeLaunch]) -> dict[str, Any]:
    """The nodes' overrides as a params file's sections, ``/**/<node>`` each.

    A process that hosts several nodes needs them so: a ``-p`` on its command line reaches
    every node in it that declares the parameter (the plant's ``autostart: false`` would
    reach the controllers too).
    """
    return {section_key(node.name): {"ros__parameters": dict(node.parameters)}
            for node in nodes if node.parameters}


def container_arguments(namespace: str, params_files: Sequence[str]) -> list[str]:
    """``--ros-args`` of ``arm_container``: no ``__node`` (each node keeps its own name),
    the namespace and clock remap for all its nodes, and the params files (a later one's
    values win, as ``node_overrides``' file needs)."""
    args = ["--ros-args", *_process_arguments(namespace, params_files[0], {})]
    for path in params_files[1:]:
        args += ["--params-file", str(path)]
    return args
