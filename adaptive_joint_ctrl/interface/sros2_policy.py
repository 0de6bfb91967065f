"""An SROS2 access-control policy for one arm, from the names of the interface
(docs/security.md).

The policy grants each node of the arm (``interface.system.arm_nodes``) exactly the
topics it publishes and subscribes to and the services it offers, named as
``interface.topics`` declares them, plus what rclpy gives every node: ``/rosout``,
``/parameter_events``, the parameter services and ``~/get_type_description``, and for a
managed node the lifecycle services and ``~/transition_event``. The sim time a node reads
is its arm's ``clock`` (every node is remapped ``/clock:=clock``): ``/clock`` in the root
namespace.

The document follows sros2's policy schema, version 0.2.0 (``sros2/policy/schemas/
policy.xsd``): ``policy/enclaves/enclave[@path]/profiles/profile[@ns, @node]`` holding
``topics[@publish|@subscribe]`` and ``services[@reply|@request]`` lists whose rule
qualifier is ``ALLOW``. Names are written as the nodes declare them (relative, ``~/``
private, or absolute), which sros2's templates resolve against the profile's ``ns`` and
``node`` as ROS does. One enclave per node (``/arm1/shoulder_controller``), or one for an
``arm_container`` process that hosts them all: an enclave is a process's identity.

No rclpy here: the policy is generated on any machine, for a Jazzy install elsewhere.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from adaptive_joint_ctrl.core.scenario import Scenario
from adaptive_joint_ctrl.interface import topics
from adaptive_joint_ctrl.interface.system import (
    CONTAINER_EXECUTABLE,
    NodeLaunch,
    arm_nodes,
    uses_gatherer,
)

POLICY_VERSION = "0.2.0"
ALLOW = "ALLOW"

# What rclpy creates on every node (rclpy/node.py, parameter_service.py,
# type_description_service.py): logging, parameter events, the parameter services and
# the type description service of ``start_type_description_service`` (default true).
ROSOUT = "/rosout"
PARAMETER_EVENTS = "/parameter_events"
PARAMETER_SERVICES = tuple(f"~/{name}" for name in (
    "describe_parameters", "get_parameter_types", "get_parameters", "list_parameters",
    "set_parameters", "set_parameters_atomically"))
TYPE_DESCRIPTION_SERVICE = "~/get_type_description"
# What rclpy's LifecycleNode adds (rcl_lifecycle's names).
LIFECYCLE_SERVICES = tuple(f"~/{name}" for name in (
    "change_state", "get_available_states", "get_available_transitions", "get_state",
    "get_transition_graph"))
TRANSITION_EVENT = "~/transition_event"

# The nodes' own std_srvs/Trigger services: every node of the arm resets its state on
# ``~/reset``; the plant steps only after ``~/start`` (unless autostart).
RESET_SERVICE = "~/reset"
START_SERVICE = "~/start"


@dataclass(frozen=True)
class NodeGrants:
    """What one node may do, names as it declares them (relative, ``~/`` or absolute).

    ``reply`` are the services it offers, ``request`` those it calls.
    """

    node: str
    publish: tuple[str, ...] = ()
    subscribe: tuple[str, ...] = ()
    reply: tuple[str, ...] = ()
    request: tuple[str, ...] = ()


def expand(name: str, namespace: str, node: str) -> str:
    """The full name sros2's templates give ``name`` in a profile of ``node`` in
    ``namespace``: the same as ROS's resolution (``topics.resolve``)."""
    return topics.resolve(name, namespace, node)


def _rclpy_node(node: str, managed: bool) -> NodeGrants:
    """What rclpy itself does on a node (a ``LifecycleNode`` if ``managed``)."""
    publish = (ROSOUT, PARAMETER_EVENTS, *((TRANSITION_EVENT,) if managed else ()))
    reply = (*PARAMETER_SERVICES, TYPE_DESCRIPTION_SERVICE,
             *(LIFECYCLE_SERVICES if managed else ()))
    return NodeGrants(node, publish=publish, reply=reply)


def _names(items: Iterable[topics.Topic]) -> tuple[str, ...]:
    return tuple(t.name for t in items)


def _plant(node: str, joints: Sequence[str], ros2_control: bool) -> NodeGrants:
    """The plant; on the ros2_control interface its loop is ``joint_states`` out and the
    gatherer's command in, as joint_state_broadcaster and a JointGroupEffortController.
    It watches the generator's presence for its liveliness lease
    (plant_sim/lost_controllers.py: a killed generator is named)."""
    publish = (topics.CLOCK, topics.JOINT_STATES, topics.APPLIED_EFFORT, topics.DISTURBANCE,
               topics.DIAGNOSTICS, topics.ROBOT_DESCRIPTION, topics.PLANT_PRESENCE,
               *(() if ros2_control else map(topics.joint_state, joints)))
    subscribe = (topics.EXTERNAL_TORQUE, topics.REFERENCE_PRESENCE,
                 *((topics.effort_commands(),) if ros2_control else map(topics.effort, joints)))
    return NodeGrants(node, _names(publish), _names(subscribe),
                      reply=(RESET_SERVICE, START_SERVICE))


def _gatherer(node: str, joints: Sequence[str]) -> NodeGrants:
    return NodeGrants(node, _names((topics.effort_commands(), topics.DIAGNOSTICS)),
                      _names(map(topics.effort, joints)), reply=(RESET_SERVICE,))


def _reference_generator(node: str, joints: Sequence[str]) -> NodeGrants:
    return NodeGrants(node, _names((topics.DIAGNOSTICS, topics.REFERENCE_PRESENCE,
                                    *map(topics.reference, joints))),
                      _names((topics.CLOCK,)))


def _joint_controller(node: str, joint: str, joints: Sequence[str],
                      ros2_control: bool) -> NodeGrants:
    """A joint's controller reads every joint's state of its arm: its own, and the one
    its inertia estimate may couple it to (``inertia_estimate.coupled_joint``, a
    parameter); on the ros2_control interface all of them in ``joint_states``."""
    publish = (topics.effort(joint), topics.CONTROLLER_STATE, topics.DIAGNOSTICS)
    states = (topics.JOINT_STATES,) if ros2_control else tuple(map(topics.joint_state, joints))
    subscribe = (topics.CLOCK, topics.reference(joint), topics.JOINT_TRAJECTORY,
                 topics.PLANT_PRESENCE, topics.REFERENCE_PRESENCE, *states)
    return NodeGrants(node, _names(publish), _names(subscribe), reply=(RESET_SERVICE,))


def _computed_torque(node: str, joints: Sequence[str], ros2_control: bool) -> NodeGrants:
    """The computed-torque node serves every joint: their efforts and controller states
    out, their references and states in (on the ros2_control interface ``joint_states``);
    no trajectory by hand."""
    publish = (*map(topics.effort, joints), *map(topics.computed_torque_state, joints),
               topics.DIAGNOSTICS)
    states = (topics.JOINT_STATES,) if ros2_control else tuple(map(topics.joint_state, joints))
    subscribe = (topics.CLOCK, *map(topics.reference, joints), topics.PLANT_PRESENCE,
                 topics.REFERENCE_PRESENCE, *states)
    return NodeGrants(node, _names(publish), _names(subscribe), reply=(RESET_SERVICE,))


def _controller_joint(launch: NodeLaunch, joints: Sequence[str]) -> str:
    for joint in joints:
        if topics.controller_node_name(joint) == launch.name:
            return joint
    raise ValueError(f"{launch.name} is the controller of none of the joints {list(joints)}")


def node_grants(launch: NodeLaunch, joints: Sequence[str], ros2_control: bool = False
                ) -> NodeGrants:
    """Everything ``launch``'s node may publish, subscribe to, offer and call
    (``ros2_control``: on that interface, docs/ros2_control.md).

    Raises
    ------
    ValueError
        For an executable this policy does not know: a node without grants is denied
        everything, so a new kind of node must be added here.
    """
    if launch.executable == "plant_sim":
        own = _plant(launch.name, joints, ros2_control)
    elif launch.executable == topics.EFFORT_MUX_NODE:
        own = _gatherer(launch.name, joints)
    elif launch.executable == "reference_generator":
        own = _reference_generator(launch.name, joints)
    elif launch.executable == "joint_controller":
        own = _joint_controller(launch.name, _controller_joint(launch, joints), joints,
                                ros2_control)
    elif launch.executable == topics.COMPUTED_TORQUE_NODE:
        own = _computed_torque(launch.name, joints, ros2_control)
    else:
        raise ValueError(f"no SROS2 grants for executable {launch.executable!r}")
    base = _rclpy_node(launch.name, launch.managed)
    return NodeGrants(launch.name, *(_unique(getattr(base, field) + getattr(own, field))
                                     for field in ("publish", "subscribe", "reply",
                                                   "request")))


def _unique(names: Iterable[str]) -> tuple[str, ...]:
    return tuple(sorted(set(names)))


def enclave_path(namespace: str, process: str) -> str:
    """``/arm1/shoulder_controller``: the enclave of ``process`` (a node's name, or
    ``arm_container``) of the arm in ``namespace``; what ``--ros-args --enclave`` names."""
    return f"{topics.normalize_namespace(namespace)}/{process}"


def arm_grants(scenario: Scenario) -> list[NodeGrants]:
    """The grants of every node of ``scenario``'s arm, in start-up order."""
    joints = tuple(scenario.joint_names)
    ros2_control = uses_gatherer(scenario)
    return [node_grants(launch, joints, ros2_control) for launch in arm_nodes(scenario)]


def policy_element(scenario: Scenario, namespace: str = "", composed: bool = False
                   ) -> ET.Element:
    """The policy of ``scenario``'s arm in ``namespace`` as an element tree: one enclave
    per node, or one ``arm_container`` enclave with every node's profile if
    ``composed``."""
    ns = topics.normalize_namespace(namespace)
    grants = arm_grants(scenario)
    policy = ET.Element("policy", version=POLICY_VERSION)
    enclaves = ET.SubElement(policy, "enclaves")
    groups = ([(CONTAINER_EXECUTABLE, grants)] if composed
              else [(g.node, [g]) for g in grants])
    for process, members in groups:
        enclave = ET.SubElement(enclaves, "enclave", path=enclave_path(ns, process))
        profiles = ET.SubElement(enclave, "profiles")
        for member in members:
            _add_profile(profiles, member, ns or "/")
    return policy


def _add_profile(profiles: ET.Element, grants: NodeGrants, ns: str) -> None:
    profile = ET.SubElement(profiles, "profile", ns=ns, node=grants.node)
    for kind, item, rule, names in (
            ("topics", "topic", "publish", grants.publish),
            ("topics", "topic", "subscribe", grants.subscribe),
            ("services", "service", "reply", grants.reply),
            ("services", "service", "request", grants.request)):
        if not names:
            continue  # the schema wants one expression at least in a list
        expressions = ET.SubElement(profile, kind, {rule: ALLOW})
        for name in names:
            ET.SubElement(expressions, item).text = name


def policy_xml(scenario: Scenario, namespace: str = "", composed: bool = False) -> str:
    """``policy_element`` as an XML document, indented, with its declaration."""
    tree = ET.ElementTree(policy_element(scenario, namespace, composed))
    ET.indent(tree, space="  ")
    body = ET.tostring(tree.getroot(), encoding="unicode")
    return f'<?xml version="1.0" encoding="UTF-8"?>\n{body}\n'
