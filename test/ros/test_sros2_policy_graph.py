"""The SROS2 policy grants what a running arm does (docs/security.md): every topic,
subscription, service and client the nodes of ``sim1_p1`` have on the graph after a run
is in their node's profile, and a profile grants nothing the node did not use but the
other joints' states a controller may couple to; the same for the six-joint arm and for
the computed-torque node on either interface."""

from __future__ import annotations

import pytest

from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.interface import topics
from adaptive_joint_ctrl.interface.sros2_policy import arm_grants, expand
from adaptive_joint_ctrl.testing import scenario_nodes, spin_until

KINDS = ("publish", "subscribe", "reply", "request")


def graph_of(node, name: str, namespace: str) -> dict[str, set[str]]:
    """What the graph says ``name`` in ``namespace`` publishes, subscribes to, offers and
    calls (full names)."""
    ns = namespace or "/"
    queries = (node.get_publisher_names_and_types_by_node,
               node.get_subscriber_names_and_types_by_node,
               node.get_service_names_and_types_by_node,
               node.get_client_names_and_types_by_node)
    return {kind: {topic for topic, _types in query(name, ns)}
            for kind, query in zip(KINDS, queries)}


def granted(grants, namespace: str) -> dict[str, set[str]]:
    return {kind: {expand(n, namespace, grants.node) for n in getattr(grants, kind)}
            for kind in KINDS}


def coupling_allowance(grants, namespace: str, joints) -> set[str]:
    """The joint states a controller may read without its scenario coupling it."""
    own = [j for j in joints if topics.controller_node_name(j) == grants.node]
    if not own or topics.JOINT_STATES.name in grants.subscribe:  # every joint in one
        return set()
    return {expand(topics.joint_state(j).name, namespace, grants.node)
            for j in joints if j != own[0]}


CT = {"controller": {"type": "computed_torque"}}


@pytest.mark.parametrize(("scenario_name", "namespace", "interface", "changes"),
                         [("sim1_p1", "", "per_joint", {}), ("sim1_p1", "/arm1", "per_joint", {}),
                          ("puma6_p1", "/arm2", "per_joint", {}),
                          ("sim1_p1", "/arm3", "ros2_control", {}),
                          ("sim1_p1", "/arm4", "per_joint", CT),
                          ("sim1_p1", "/arm5", "ros2_control", CT)])
def test_policy_grants_exactly_what_a_running_arm_uses(context, executor, scenario_name,
                                                       namespace, interface, changes):
    scenario = load_scenario(scenario_name, {"timing.duration_s": 0.2,
                                             "interface": interface, **changes})
    nodes = scenario_nodes(scenario, context, namespace=namespace)
    for node in nodes.values():
        executor.add_node(node)
    plant = nodes[topics.PLANT_NODE]
    assert spin_until(executor, lambda: plant.finished, 90.0), "the run did not finish"
    efforts = {topics.resolve(topics.effort(j).name, namespace) for j in scenario.joint_names}
    assert spin_until(executor, lambda: efforts <= {
        t for t, _ in plant.get_topic_names_and_types()}, 10.0), "efforts not on the graph"

    policy = {g.node: g for g in arm_grants(scenario)}
    assert set(policy) == set(nodes)
    for name, grants in policy.items():
        seen, allowed = graph_of(plant, name, namespace), granted(grants, namespace)
        for kind in KINDS:
            assert seen[kind] <= allowed[kind], (
                f"{name}: {kind} {sorted(seen[kind] - allowed[kind])} not in its profile")
        unused = {kind: allowed[kind] - seen[kind] for kind in KINDS}
        unused["subscribe"] -= coupling_allowance(grants, namespace, scenario.joint_names)
        assert not any(unused.values()), f"{name}'s profile grants unused {unused}"

    every_grant = {n for g in policy.values() for kind in ("publish", "subscribe")
                   for n in granted(g, namespace)[kind]}
    graph_topics = {t for t, _ in plant.get_topic_names_and_types()}
    assert graph_topics <= every_grant, sorted(graph_topics - every_grant)
