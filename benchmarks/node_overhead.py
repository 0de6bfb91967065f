"""What the nodes' own Python adds per control step over the bare transport, hot, in
this process: the part of the lockstep ratio that is ours to cut.

    .venv/bin/python benchmarks/node_overhead.py [--steps 20000] [--repeats 5]

The multi-process figures (``ros_lockstep_benchmark.py``) move with the machine by up
to 40 % between two runs a minute apart; this one leaves out the deliveries and the
wake-ups, which both sides share, and times the rest. It calls each node's subscription
callbacks directly, as its executor would, with what the transport would have
delivered (serialized, untimed, for the nodes' per-step inputs, which they take so; the
bare nodes' messages, whose deserializing is then left out of their figure), against the
bare nodes with plain rclpy messages and with the nodes' serialized wire:

- the plant: ``plant_sim`` on ``sim4_all`` against ``ros_bare_transport.BarePlant``,
  one step = every joint's effort, then the next state and the step's records
  (published, to no reader);
- a controller: ``joint_controller`` for the shoulder (thesis law, both law steps)
  against ``BareController``, one step = one state answered with an effort and a
  controller state.

Prints the best of ``--repeats`` in us per step and what the node adds (no assertions);
with ``--update-doc``, writes them as ``benchmarks/results/node_overhead.json`` and the
block of docs/performance.md that reads it. In place, loaded, the same Python costs
several times more: its caches are cold there.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import rclpy
import rclpy.experimental
from rclpy.context import Context
from rclpy.node import Node
from rclpy.serialization import serialize_message

sys.path.insert(0, str(Path(__file__).resolve().parent))
from performance_tables import command_line, run_started, write_record  # noqa: E402
from ros_bare_transport import (  # noqa: E402
    BareController,
    BarePlant,
    PlainJointStateBuffer,
    PlainWire,
    SerializedWire,
)

from adaptive_joint_ctrl.core.reference import CycloidReference  # noqa: E402
from adaptive_joint_ctrl.core.scenario import load_scenario  # noqa: E402
from adaptive_joint_ctrl.interface import cdr, conversions, topics  # noqa: E402
from adaptive_joint_ctrl.interface.params_files import node_values  # noqa: E402
from adaptive_joint_ctrl.interface.topics import PLANT_NODE, controller_node_name  # noqa: E402
from adaptive_joint_ctrl.runtime.endpoints import subscription  # noqa: E402
from adaptive_joint_ctrl.testing import overrides  # noqa: E402

# Long enough that no timed step reaches the end of the run or of the reference.
SCENARIO_S = 200.0


def best_us_per_step(step: Callable[[int], None], n_steps: int, repeats: int) -> float:
    """Best of ``repeats`` runs of ``n_steps`` calls, after one untimed warm-up run."""
    k = 0
    best = float("inf")
    for repeat in range(repeats + 1):
        started = time.perf_counter()
        for _ in range(n_steps):
            step(k)
            k += 1
        if repeat:
            best = min(best, (time.perf_counter() - started) / n_steps * 1e6)
    return best


def node_params(name: str) -> dict:
    scenario = load_scenario("sim4_all", {"timing.duration_s": SCENARIO_S})
    return dict(node_values(scenario)[name])


def plant_steps(context: Context, n_total: int
                ) -> tuple[Callable[[int], None], dict[str, Callable[[int], None]]]:
    """(node step, bare steps by wire): both joints' efforts for the awaited stamp."""
    from plant_sim.plant_sim_node import PlantSimNode

    plant = PlantSimNode(PLANT_NODE, context=context,
                         parameter_overrides=overrides(node_params(PLANT_NODE)))
    plant.started = True  # as after ~/start: the graph is not waited for here
    plant._publish_state()
    # Serialized before the timing, as the transport delivers them to the plant.
    serialized = [[cdr.EffortBuffer(j).effort(k * plant.period_ns, 1.0)
                   for j in plant.joint_names] for k in range(n_total)]

    def node_step(k: int) -> None:
        for joint, data in zip(plant.joint_names, serialized[k]):
            plant._on_serialized_effort(joint, data)

    def bare_step(wire: type) -> Callable[[int], None]:
        bare = BarePlant(Node(f"bare_plant_{wire.__name__.lower()}", context=context),
                         list(plant.joint_names), 1_000_000, wire=wire)
        buffers = [wire.effort_buffer(j) for j in plant.joint_names]
        answered: set[str] = set()

        def step(_k: int) -> None:
            stamp = bare.step * bare.period_ns
            for joint, buffer in zip(plant.joint_names, buffers):
                bare.lockstep_effort(joint, buffer.effort(stamp, 1.0), answered, sys.maxsize)
        return step

    return node_step, {"plain": bare_step(PlainWire), "serialized": bare_step(SerializedWire)}


def controller_steps(context: Context, n_total: int
                     ) -> tuple[Callable[[int], None], dict[str, Callable[[int], None]]]:
    """(node step, bare steps by wire): the shoulder's controller answering the state at step k,
    with its reference horizon held and a reader of its effort matched."""
    from adaptive_joint_ctrl.nodes.joint_controller import JointControllerNode

    name = controller_node_name("shoulder")
    # sim4_all's shoulder reference (config/scenarios/sim4_all.yaml).
    source = CycloidReference(-1.5707963267948966, 0.0, 1.0)
    steps = range(int(SCENARIO_S * 1000) + 1)
    reference = conversions.reference_msg("shoulder", 0, [k * 1_000_000 for k in steps],
                                          [source.sample(k * 0.001) for k in steps])
    reader = Node("effort_reader", context=context)
    subscription(reader, topics.effort("shoulder"), lambda _m: None, topics.CONTROL_INPUT)
    executor = rclpy.experimental.EventsExecutor(context=context)
    executor.add_node(reader)
    node = JointControllerNode(name, context=context,
                               parameter_overrides=overrides(node_params(name)))
    node.reference.take(reference, from_stream=False)
    executor.add_node(node)
    deadline = time.monotonic() + 30.0
    while node._readers_timer is not None:  # its readers matched
        if time.monotonic() > deadline:
            raise RuntimeError("the controllers' effort reader did not match within 30 s")
        executor.spin_once(timeout_sec=0.05)
    for each in (reader, node):
        executor.remove_node(each)  # no events queue up while the steps are timed

    def fill(buffer: Any, k: int) -> Any:
        return buffer.fill(k * 1_000_000, (-1.57 + 1e-6 * k,), (0.01,), (0.0,))

    def bare_step(wire: type) -> Callable[[int], None]:
        bare = BareController(Node(f"bare_controller_{wire.__name__.lower()}",
                                   context=context), "shoulder", wire=wire)
        state = wire.joint_state_buffer(("shoulder",))
        return lambda k: bare.on_state(fill(state, k))

    plain = PlainJointStateBuffer(("shoulder",))
    serialized = [serialize_message(fill(plain, k)) for k in range(n_total)]
    return (lambda k: node._on_serialized_state(serialized[k]),
            {"plain": bare_step(PlainWire), "serialized": bare_step(SerializedWire)})

def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--update-doc", action="store_true",
                        help="write benchmarks/results/node_overhead.json and its block of "
                        "docs/performance.md")
    args = parser.parse_args()
    if args.steps * (args.repeats + 1) >= SCENARIO_S * 1000:
        parser.error(f"--steps x (--repeats + 1) must stay below the run's "
                     f"{SCENARIO_S * 1000:.0f} steps")
    os.environ.setdefault("ROS_DOMAIN_ID", "223")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    started, steps_figures = run_started(), []
    context = Context()
    rclpy.init(context=context)
    try:
        for label, steps in (("plant step, hot: plant_sim", plant_steps),
                             ("controller step, hot: joint_controller", controller_steps)):
            node_step, bare_steps = steps(context, args.steps * (args.repeats + 1))
            node_us = best_us_per_step(node_step, args.steps, args.repeats)
            bare_us = {wire: best_us_per_step(step, args.steps, args.repeats)
                       for wire, step in bare_steps.items()}
            print(f"{label} {node_us:.1f} us, bare transport {bare_us['plain']:.1f} us, "
                  f"serialized {bare_us['serialized']:.1f} us; the node adds "
                  f"{node_us - bare_us['plain']:.1f} us per step "
                  f"({node_us - bare_us['serialized']:.1f} over the serialized)", flush=True)
            steps_figures.append({"label": label, "node_us": node_us,
                                  "bare_us": bare_us["plain"],
                                  "serialized_us": bare_us["serialized"]})
    finally:
        rclpy.try_shutdown(context=context)
    if args.update_doc:
        write_record("node_overhead", command_line("node_overhead.py"), started,
                     {"calls_per_repeat": args.steps, "repeats": args.repeats,
                      "steps": steps_figures})


if __name__ == "__main__":
    main()
