"""Helpers for testing with pytest and rclpy executors: isolation, bounded waits, nodes.

Load the fixtures with ``pytest_plugins = ["adaptive_joint_ctrl.testing"]`` in a
``conftest.py``. Each test then gets its own ``ROS_DOMAIN_ID`` (exported, so subprocesses it
starts share it) with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, its own rclpy
``Context`` and an ``EventsExecutor`` on it. Every wait is bounded: ``spin_until`` returns
whether the condition held, and the caller asserts it.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import subprocess
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
import rclpy
import rclpy.experimental
from rclpy.context import Context
from rclpy.parameter import Parameter

from adaptive_joint_ctrl.core.scenario import Scenario
from adaptive_joint_ctrl.interface.params_files import mux_values, node_values
from adaptive_joint_ctrl.interface.system import controller_states, is_centralized, uses_gatherer
from adaptive_joint_ctrl.interface.topics import (
    CLOCK_REMAP,
    COMPUTED_TORQUE_NODE,
    EFFORT_MUX_NODE,
    PLANT_NODE,
    REFERENCE_NODE,
    controller_node_name,
)
from adaptive_joint_ctrl.runtime.node_process import release_context, release_nodes

# The tests' domain ids: 110 to 219. A user's domain is the default 0 or one of the 0 to
# 101 that ROS 2 tells Linux users to choose from, so a test suite never mixes with a
# user's system; 220 to 232 (the highest id whose ports fit) are left to the benchmarks
# (222). The start is spread by process id, so that concurrent pytest runs on one machine
# rarely meet.
FIRST_TEST_DOMAIN_ID = 110
N_DOMAIN_IDS = 110
_DOMAIN_IDS = itertools.count((os.getpid() * 37) % N_DOMAIN_IDS)


def next_domain_id() -> int:
    """A fresh ROS domain id in ``FIRST_TEST_DOMAIN_ID`` .. +``N_DOMAIN_IDS`` - 1 for this
    process."""
    return FIRST_TEST_DOMAIN_ID + next(_DOMAIN_IDS) % N_DOMAIN_IDS


def isolate_environment(domain_id: int) -> None:
    """Export ``domain_id`` and localhost-only discovery to this process and its children."""
    os.environ["ROS_DOMAIN_ID"] = str(domain_id)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


def new_context(domain_id: int) -> Context:
    """An initialised rclpy ``Context`` on ``domain_id`` without signal handlers."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id,
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    return ctx


def spin_until(executor: Any, condition: Callable[[], bool], timeout_s: float) -> bool:
    """Spin until ``condition()`` holds or ``timeout_s`` passes; return whether it held."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.05)
    return True


@contextlib.contextmanager
def reaped(process: subprocess.Popen, timeout_s: float = 10.0) -> Iterator[subprocess.Popen]:
    """Yield ``process``; if it is still running on the way out (a failed assertion, a
    timeout), kill it and collect it, so no test leaves a node behind."""
    try:
        yield process
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate(timeout=timeout_s)


def overrides(values: dict[str, Any]) -> list[Parameter]:
    """Parameter overrides for a node from a name-to-value mapping."""
    return [Parameter(name, value=value) for name, value in values.items()]


def node_arguments(namespace: str = "") -> list[str]:
    """``cli_args`` that put a node in ``namespace`` with its arm's clock, as the bring-up
    does for a process."""
    args = ["--ros-args", "-r", "{}:={}".format(*CLOCK_REMAP)]
    return args + (["-r", f"__ns:={namespace}"] if namespace else [])


def scenario_nodes(scenario: Scenario, context: Context,
                   changes: dict[str, dict[str, Any]] | None = None,
                   extra_readers: int = 0, namespace: str = "") -> dict[str, Any]:
    """Plant, reference generator and one controller per joint for ``scenario`` (one
computed-torque node for a centralized law; and the gatherer ``effort_command_mux`` on
its ``interface: ros2_control``).

    Parameters come from the scenario as in its ROS params file, with
    ``extra_subscribers = extra_readers`` for the plant and the controllers (a test's
    collector or recorder), updated by per-node ``changes``; the nodes are keyed by node
    name, to be added to one executor. ``namespace`` puts them in one, with its clock.
    """
    from adaptive_joint_ctrl.nodes.joint_controller import JointControllerNode
    from adaptive_joint_ctrl.nodes.reference_generator import ReferenceGeneratorNode
    from plant_sim.plant_sim_node import PlantSimNode

    params = node_values(scenario)
    controllers = [] if is_centralized(scenario) else scenario.joint_names
    for name in (PLANT_NODE, *map(controller_node_name, controllers)):
        params[name]["extra_subscribers"] = extra_readers
    for node, values in (changes or {}).items():
        params[node].update(values)
    options = {"context": context, "cli_args": node_arguments(namespace)}
    nodes = {REFERENCE_NODE: ReferenceGeneratorNode(
        REFERENCE_NODE, parameter_overrides=overrides(params[REFERENCE_NODE]), **options)}
    if is_centralized(scenario):
        from adaptive_joint_ctrl.nodes.computed_torque_controller import (
            ComputedTorqueControllerNode,
        )

        nodes[COMPUTED_TORQUE_NODE] = ComputedTorqueControllerNode(
            COMPUTED_TORQUE_NODE, parameter_overrides=overrides(params[COMPUTED_TORQUE_NODE]),
            **options)
    for joint in controllers:
        name = controller_node_name(joint)
        nodes[name] = JointControllerNode(name, parameter_overrides=overrides(params[name]),
                                          **options)
    if uses_gatherer(scenario):
        from adaptive_joint_ctrl.nodes.effort_command_mux import EffortCommandMuxNode

        nodes[EFFORT_MUX_NODE] = EffortCommandMuxNode(
            EFFORT_MUX_NODE, parameter_overrides=overrides(
                {**mux_values(scenario), **(changes or {}).get(EFFORT_MUX_NODE, {})}),
            **options)
    nodes[PLANT_NODE] = PlantSimNode(PLANT_NODE,
                                     parameter_overrides=overrides(params[PLANT_NODE]),
                                     **options)
    return nodes


def run_in_one_executor(scenario: Scenario, context: Context, executor: Any,
                        changes: dict[str, dict[str, Any]] | None = None,
                        timeout_s: float = 120.0) -> tuple[dict[str, Any], Any, Any]:
    """Every node of ``scenario`` (``scenario_nodes`` with ``changes`` and one extra
    reader) and a ``RunCollector`` on ``executor``, spun until the record is complete.

    The collector comes first, so that its readers of the references exist before the
    generator's first chunks: created after the nodes, it once matched the stream only
    when the run had passed the chunks the generator keeps.

    Returns ``(nodes, collector, result)``.
    """
    from adaptive_joint_ctrl.bringup.collector import RunCollector, result_from_record

    collector = RunCollector(scenario.joint_names, scenario.timing.control_period_ns,
                             controller_states=controller_states(scenario), context=context)
    nodes = scenario_nodes(scenario, context, changes, extra_readers=1)
    for node in (collector, *nodes.values()):
        executor.add_node(node)
    executor.spin_until_future_complete(collector.done, timeout_sec=timeout_s)
    assert collector.done.done(), "the run did not finish in time"
    return nodes, collector, result_from_record(collector.record, scenario)


def replay_controller_from_bag(bag: Any, scenario: Scenario, joint: str, context: Context,
                               executor: Any) -> list[Any]:
    """The regression replay of one controller (docs/bags.md): a fresh ``joint``
    controller with ``scenario``'s parameters, fed the bag's state and reference by a
    ``BagPlayer`` that waits for each answer. Returns its efforts, one per step, once the
    player is done with no reply missed."""
    from rclpy.node import Node
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from adaptive_joint_ctrl.nodes.bag_replay import BagPlayer, load_recording
    from adaptive_joint_ctrl.nodes.joint_controller import JointControllerNode

    name = controller_node_name(joint)
    controller = JointControllerNode(name, context=context, parameter_overrides=overrides(
        node_values(scenario)[name]))
    recording = load_recording(bag, [f"/{joint}/joint_state", f"/{joint}/reference"])
    player = BagPlayer(recording, fast=True,
                       replies={f"/{joint}/joint_state": f"/{joint}/effort"},
                       reply_timeout_s=10.0, context=context)
    listener = Node("effort_listener", context=context)
    efforts: list[JointState] = []
    listener.create_subscription(
        JointState, f"/{joint}/effort", efforts.append,
        QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE))
    nodes = (controller, player, listener)
    for node in nodes:
        executor.add_node(node)
    try:
        executor.spin_until_future_complete(player.done, timeout_sec=120.0)
        assert player.done.done() and player.missed_replies == 0
        n_steps = scenario.timing.n_steps
        assert spin_until(executor, lambda: len(efforts) >= n_steps, 10.0), len(efforts)
    finally:
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
    return efforts


@pytest.fixture
def domain_id(monkeypatch: pytest.MonkeyPatch) -> int:
    """A fresh domain id, exported with localhost-only discovery for this test."""
    value = next_domain_id()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(value))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return value


@pytest.fixture
def context(domain_id: int) -> Iterator[Context]:
    """An rclpy ``Context`` of this test's own, shut down and destroyed afterwards (with
    its DDS participant, once the ``executor`` fixture has destroyed its nodes)."""
    ctx = new_context(domain_id)
    try:
        yield ctx
    finally:
        release_context(ctx)


@pytest.fixture
def executor(context: Context) -> Iterator[Any]:
    """An ``EventsExecutor`` on the test's context; the nodes still on it at the end are
    destroyed with it."""
    ex = rclpy.experimental.EventsExecutor(context=context)
    try:
        yield ex
    finally:
        release_nodes(ex, list(ex.get_nodes()))
