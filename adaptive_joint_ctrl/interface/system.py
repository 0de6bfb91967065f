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
              reference: Mapping[str, Any] | None = None) -> list[NodeLaunch]:
    """The reference generator, one ``joint_controller`` per joint and the plant, in the
    order they are started, with the given overrides for each kind."""
    nodes = [NodeLaunch("reference_generator", topics.REFERENCE_NODE, dict(reference or {}))]
    for joint in scenario.joint_names:
        nodes.append(NodeLaunch("joint_controller", topics.controller_node_name(joint),
                                dict(controllers or {}), managed=True))
    nodes.append(NodeLaunch("plant_sim", topics.PLANT_NODE, dict(plant or {})))
    return nodes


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


def container_overrides(nodes: Sequence[NodeLaunch]) -> dict[str, Any]:
    """The nodes' overrides as one set for ``arm_container``: a ``-p`` on a process's
    command line reaches every node in it that declares the parameter.

    Raises
    ------
    ValueError
        If two nodes need different values of one parameter (one process cannot give
        them both).
    """
    merged: dict[str, Any] = {}
    for node in nodes:
        for key, value in node.parameters.items():
            if key in merged and merged[key] != value:
                raise ValueError(f"parameter {key!r} is {merged[key]!r} for one node and "
                                 f"{value!r} for {node.name}: one container cannot give both")
            merged[key] = value
    return merged


def container_arguments(nodes: Sequence[NodeLaunch], namespace: str, params_file: str
                        ) -> list[str]:
    """``--ros-args`` of ``arm_container`` hosting ``nodes``: no ``__node`` (each node keeps
    its own name), the namespace and clock remap for all, the params file and the merged
    overrides (``container_overrides``)."""
    return ["--ros-args", *_process_arguments(namespace, params_file,
                                              container_overrides(nodes))]
