"""Every name on the system's graph, given once: the nodes, the topics with their message
types and QoS, and how a namespace moves them (see docs/ros_interface.md).

No rclpy here, so that the bag tools run without a ROS install:
``adaptive_joint_ctrl.runtime.endpoints`` turns a ``Topic`` and its ``Qos`` into rclpy
publishers and subscriptions.

Names follow ROS conventions, so one arm runs in any namespace:

- topics about the arm or one of its joints are relative (``joint_states``,
  ``<joint>/joint_state``, ``<joint>/effort``, ``<joint>/reference``): under ``__ns:=/arm1``
  they become ``/arm1/joint_states`` and so on;
- a topic that belongs to one node is private (``~/``), as ros2_controllers name a
  controller's own topics: the joint controller's ``~/controller_state`` and
  ``~/joint_trajectory`` (joint_trajectory_controller's input), the plant's
  ``~/external_torque``;
- the plant publishes its sim time on the relative ``clock``: ``/clock`` in the root
  namespace, ``/arm1/clock`` under ``/arm1``. rclpy's time source listens on ``/clock``, so
  every node of a namespaced arm is remapped ``/clock:=clock`` (``CLOCK_REMAP``; the
  bring-up and the launch file do it), and two arms never share a clock;
- ``/diagnostics`` stays global, as diagnostic aggregators expect; each status is named by
  its node's full name (``/arm1/plant_sim``).

QoS. Every publisher is reliable, so the ``ros2 topic echo`` / ``ros2 topic hz`` defaults
(reliable or best-effort, volatile) match all of them.

- The control loop (``<joint>/joint_state``, ``<joint>/effort``): keep-last
  ``CONTROL_LOOP_DEPTH`` (100) on the writer, ``CONTROL_INPUT`` (10) on the loop's readers:
  the plant and the controllers only ever need the newest sample; the reason for the
  writer's small depth is at the constant.
- Per-step records (``joint_states``, ``applied_effort``, ``disturbance``, ``clock``, the
  controller states): keep-last ``TELEMETRY_DEPTH``. In lockstep the plant never has more
  than one step in flight to the controllers, so the depth only matters to passive readers
  (a bag recorder, the bring-up's collector): it lets them fall that many steps behind
  without a loss. The writers' depth is the plant's and the controllers' ``record_depth``
  parameter; a realtime bring-up sets it to the whole run (up to ``MAX_RECORD_DEPTH``),
  since a reader starved of CPU next to a ``SCHED_FIFO`` loop lost samples at 1000
  (docs/performance.md). For a slower reader the plant offers back-pressure
  (``ack_every_steps``).
- The reference stream (``<joint>/reference``): transient-local (``STREAM``). The generator
  publishes its rolling horizon as short chunks and keeps the chunks from just behind its
  clock to the end of the horizon; a controller started late receives them all (its
  reader keeps up to ``STREAM_DEPTH`` messages).
- Inputs a person publishes (``~/joint_trajectory``, ``~/external_torque``) and
  ``/diagnostics``: volatile, depth 10 (``DEFAULT``), what ``ros2 topic pub`` offers. A
  reference sent by hand therefore goes to a controller's ``~/joint_trajectory``: the
  stream's transient-local reader would refuse a volatile ``ros2 topic pub``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

# --- nodes ---------------------------------------------------------------------------

PLANT_NODE = "plant_sim"
REFERENCE_NODE = "reference_generator"
COMPUTED_TORQUE_NODE = "computed_torque_controller"
RECORDER_NODE = "bag_record"
EFFORT_MUX_NODE = "effort_command_mux"
# The JointGroupEffortController the gatherer feeds (docs/ros2_control.md).
EFFORT_CONTROLLER = "effort_controller"
COLLECTOR_NODE = "run_collector"
PACKAGE = "adaptive_joint_ctrl"


# The plant's ``state`` in /diagnostics once its run is over: its steps all done (with
# or without a safe action on the way), diverged, or ended because a controller stayed
# away longer than ``controller_loss_timeout`` (lockstep).
PLANT_FINISHED = "finished"
PLANT_FINISHED_WITH_SAFE_ACTIONS = "finished_with_safe_actions"
PLANT_DIVERGED = "diverged"
PLANT_CONTROLLER_LOST = "controller_lost"
PLANT_END_STATES = (PLANT_FINISHED, PLANT_FINISHED_WITH_SAFE_ACTIONS, PLANT_DIVERGED,
                    PLANT_CONTROLLER_LOST)


def controller_node_name(joint: str) -> str:
    """Node name of a joint's controller, as the params files and the bring-up use it."""
    return f"{joint}_controller"


# --- QoS -------------------------------------------------------------------------------

# 1 s of 1 kHz steps: a reader this far behind the loop still loses nothing. Deeper
# histories measurably slow every publish (docs/performance.md).
TELEMETRY_DEPTH = 1000
# The most a record writer keeps when a run asks for more (record_depth parameters): a
# minute at 1 kHz. Fast DDS allocates the history as samples arrive (a plant's resident
# size at start-up was the same at 60 000 as at 1000), so a short run costs only what it
# holds.
MAX_RECORD_DEPTH = 60_000
# Measured: at a depth of 1000 the 1 kHz loop missed a deadline every ~683 steps, at the
# same steps in every run; at 10 and at 100 it did not (docs/performance.md). Our reading:
# a reliable volatile writer frees the samples every reader has acknowledged, readers
# acknowledge when a heartbeat asks, and Fast DDS piggybacks one after a send buffer's
# worth of bytes, so ~683 samples were freed at once. The loop needs only the newest
# sample; 100 rather than 10 lets a starved recorder have 100 ms of samples resent.
CONTROL_LOOP_DEPTH = 100
# Messages of the reference stream a reader keeps, and the most the generator may keep:
# its horizon divided into chunks, plus two behind its clock.
STREAM_DEPTH = 1000


@dataclass(frozen=True)
class Qos:
    """A keep-last profile, reliable unless ``best_effort``: its depth, and whether it is
    transient-local; ``depth_note`` says where a writer's depth is set otherwise."""

    depth: int
    transient_local: bool = False
    depth_note: str = ""
    best_effort: bool = False

    def describe(self) -> str:
        """For the docs: ``reliable, keep-last 10, volatile``."""
        durability = "transient-local" if self.transient_local else "volatile"
        depth = self.depth_note or f"keep-last {self.depth}"
        return f"{'best-effort' if self.best_effort else 'reliable'}, {depth}, {durability}"


CONTROL_LOOP = Qos(CONTROL_LOOP_DEPTH)
CONTROL_INPUT = Qos(10)
TELEMETRY = Qos(TELEMETRY_DEPTH, depth_note=f"keep-last {TELEMETRY_DEPTH} (`record_depth`)")
STREAM = Qos(STREAM_DEPTH, transient_local=True, depth_note=(
    "keep-last: the generator its horizon's chunks (52), a reader 1000"))
DEFAULT = Qos(10)
# A controller's reader of its plant's clock: only the newest sample matters, and a
# best-effort reader never holds the writer back, even in a stopped process (rclpy's own
# /clock reader is best-effort too).
CLOCK_INPUT = Qos(1, best_effort=True)


# --- topics ----------------------------------------------------------------------------

JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
TRAJECTORY_TYPE = "trajectory_msgs/msg/JointTrajectory"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"
DIAGNOSTICS_TYPE = "diagnostic_msgs/msg/DiagnosticArray"
FLOAT64_ARRAY_TYPE = "std_msgs/msg/Float64MultiArray"
EMPTY_TYPE = "std_msgs/msg/Empty"
STRING_TYPE = "std_msgs/msg/String"


@dataclass(frozen=True)
class Topic:
    """A topic as its node declares it, with what its publisher offers.

    ``name`` is relative (``joint_states``), private (``~/controller_state``: under the
    node's own name) or absolute (``/diagnostics``); ``resolve`` gives the full name.
    """

    name: str
    type_name: str
    qos: Qos
    publisher: str
    content: str


JOINT_STATES = Topic(
    "joint_states", JOINT_STATE_TYPE, TELEMETRY, PLANT_NODE,
    "all joints: position, velocity, effort = torque applied over the previous period; "
    "`header.stamp = t_k`")
APPLIED_EFFORT = Topic(
    "applied_effort", JOINT_STATE_TYPE, TELEMETRY, PLANT_NODE,
    "`effort` = actuator torque after the plant's limit over `[t_k, t_k+1)`, stamp `t_k`")
DISTURBANCE = Topic(
    "disturbance", JOINT_STATE_TYPE, TELEMETRY, PLANT_NODE,
    "`effort` = external torque applied over `[t_k, t_k+1)` (schedule plus run-time input)")
CLOCK = Topic("clock", CLOCK_TYPE, TELEMETRY, PLANT_NODE, "sim time `t_k`")
# Never written. Its publisher offers a liveliness lease (runtime/lease_watch.py), so a
# killed node is seen gone within about a second. The lease sits on a topic of its own
# because a leased writer and its leased readers renew the lease on every sample they
# pass, which would cost each step of the loop's own topics.
PRESENCE = Qos(1)


def presence(node: str) -> Topic:
    """``<node>/alive``: what tells ``node`` killed from paused or finished."""
    return Topic(f"{node}/alive", EMPTY_TYPE, PRESENCE, node,
                 "never written: its publisher's liveliness lease says the node is alive")


PLANT_PRESENCE = presence(PLANT_NODE)
REFERENCE_PRESENCE = presence(REFERENCE_NODE)
# As robot_state_publisher offers it: a late reader (RViz, a recorder) still gets it.
DESCRIPTION = Qos(1, transient_local=True)
ROBOT_DESCRIPTION = Topic(
    "robot_description", STRING_TYPE, DESCRIPTION, PLANT_NODE,
    "the arm's URDF (`data`), once: what robot_state_publisher and RViz read")
EXTERNAL_TORQUE = Topic(
    "~/external_torque", JOINT_STATE_TYPE, DEFAULT, "you (input of plant_sim)",
    "`name` a subset of the joints, `effort` in N m, held until replaced")
CONTROLLER_STATE = Topic(
    "~/controller_state", JOINT_STATE_TYPE, TELEMETRY, "joint_controller",
    "the law's state at each step, a labelled vector (docs/architecture.md)")
JOINT_TRAJECTORY = Topic(
    "~/joint_trajectory", TRAJECTORY_TYPE, DEFAULT, "you (input of joint_controller)",
    "a trajectory with joint_trajectory_controller's semantics (docs/ros_interface.md)")
DIAGNOSTICS = Topic(
    "/diagnostics", DIAGNOSTICS_TYPE, DEFAULT, "every node",
    "counters, latency, deadline misses; status name = the node's full name")

# rclpy's time source subscribes to this name; a node of a namespaced arm is remapped to
# its arm's clock: ``--ros-args -r /clock:=clock`` (the replacement resolves in the node's
# namespace, and in the root namespace the rule changes nothing).
SIM_TIME_TOPIC = "/clock"
CLOCK_REMAP = (SIM_TIME_TOPIC, CLOCK.name)


def joint_state(joint: str) -> Topic:
    """``<joint>/joint_state``: one joint's state, the controllers' input."""
    return Topic(f"{joint}/joint_state", JOINT_STATE_TYPE, CONTROL_LOOP, PLANT_NODE,
                 "`name=[joint]`, position, velocity, effort applied over the previous "
                 "period; `header.stamp = t_k`")


def effort(joint: str) -> Topic:
    """``<joint>/effort``: a controller's answer to the state stamped ``t_k``."""
    return Topic(f"{joint}/effort", JOINT_STATE_TYPE, CONTROL_LOOP, "joint_controller",
                 "`name=[joint]`, `effort=[tau]`, `header.stamp` = the stamp of the state it "
                 "answers")


def effort_commands(controller: str = EFFORT_CONTROLLER) -> Topic:
    """``<controller>/commands``: one step's efforts in the controller's joint order, the
    input of a ros2_control ``JointGroupEffortController``."""
    return Topic(f"{controller}/commands", FLOAT64_ARRAY_TYPE, CONTROL_LOOP, EFFORT_MUX_NODE,
                 "`data` = the efforts (N m) of one state stamp, in the configured joint "
                 "order; no stamp: one command per state, in stamp order")


def reference(joint: str) -> Topic:
    """``<joint>/reference``: the reference generator's rolling horizon for one joint."""
    return Topic(f"{joint}/reference", TRAJECTORY_TYPE, STREAM, REFERENCE_NODE,
                 "`joint_names=[joint]`: the rolling horizon in chunks of points (position, "
                 "velocity, acceleration) at the control instants, up to `horizon` ahead of "
                 "the plant's clock; each chunk stamped with its first point")


def computed_torque_state(joint: str) -> Topic:
    """``~/<joint>/controller_state`` of the computed-torque node, which serves every
    joint."""
    return Topic(f"~/{joint}/controller_state", JOINT_STATE_TYPE, TELEMETRY,
                 COMPUTED_TORQUE_NODE, "as a joint controller's `~/controller_state`")


# The names of bags recorded with absolute names: the controller state was
# ``/<joint>/controller_state`` and the external torque ``/external_torque``. The bag tools
# still read such bags.
def legacy_controller_state(joint: str) -> str:
    return f"/{joint}/controller_state"


# --- names under a namespace ---------------------------------------------------------

def normalize_namespace(namespace: str) -> str:
    """``arm1``, ``/arm1/`` -> ``/arm1``; the root namespace is ``""``.

    Raises
    ------
    ValueError
        For a name ROS would refuse (characters other than letters, digits, ``_``, ``/``;
        a token starting with a digit; an empty token).
    """
    stripped = namespace.strip().strip("/")
    if not stripped:
        return ""
    for token in stripped.split("/"):
        if not token or not all(c.isalnum() or c == "_" for c in token) or token[0].isdigit():
            raise ValueError(f"namespace {namespace!r} is not a valid ROS namespace: tokens "
                             "of letters, digits and _, not starting with a digit")
    return "/" + stripped


def resolve(name: str, namespace: str = "", node: str = "") -> str:
    """The full name of ``name`` declared by ``node`` in ``namespace``.

    ``resolve("joint_states", "/arm1") == "/arm1/joint_states"``;
    ``resolve("~/controller_state", "/arm1", "shoulder_controller") ==
    "/arm1/shoulder_controller/controller_state"``; absolute names stay as they are.
    """
    ns = normalize_namespace(namespace)
    if name.startswith("/"):
        return name
    if name.startswith("~/"):
        if not node:
            raise ValueError(f"{name} is private: resolving it needs the node's name")
        return f"{ns}/{node}/{name[2:]}"
    return f"{ns}/{name}"


def node_full_name(node: str, namespace: str = "") -> str:
    """``/arm1/plant_sim``: how a node names itself in ``/diagnostics``."""
    return f"{normalize_namespace(namespace)}/{node}"


def controller_state_name(joint: str, namespace: str = "") -> str:
    """Full name of a joint controller's state topic."""
    return resolve(CONTROLLER_STATE.name, namespace, controller_node_name(joint))


def run_topics(joint_names: Sequence[str], namespace: str = "") -> dict[str, Topic]:
    """Every topic one arm's run publishes, by full name: what a recorder records and the
    bag tools read. The arm's controllers are one ``joint_controller`` per joint."""
    ns = normalize_namespace(namespace)
    topics = {resolve(t.name, ns, PLANT_NODE): t
              for t in (JOINT_STATES, CLOCK, APPLIED_EFFORT, DISTURBANCE, DIAGNOSTICS)}
    for joint in joint_names:
        for topic in (joint_state(joint), effort(joint), reference(joint)):
            topics[resolve(topic.name, ns)] = topic
        topics[controller_state_name(joint, ns)] = CONTROLLER_STATE
    return topics


def topic_table(joint: str = "<joint>") -> list[tuple[str, Topic]]:
    """The topics of docs/ros_interface.md, in reading order, with the names a node in the
    root namespace resolves them to (``<joint>`` for any joint)."""
    controller = controller_node_name(joint)
    rows = [JOINT_STATES, joint_state(joint), effort(joint), reference(joint),
            JOINT_TRAJECTORY, CONTROLLER_STATE, CLOCK, APPLIED_EFFORT, DISTURBANCE,
            EXTERNAL_TORQUE, ROBOT_DESCRIPTION, PLANT_PRESENCE, REFERENCE_PRESENCE,
            DIAGNOSTICS]
    owners = {JOINT_TRAJECTORY.name: controller, CONTROLLER_STATE.name: controller,
              EXTERNAL_TORQUE.name: PLANT_NODE}
    return [(resolve(t.name, "", owners.get(t.name, "")), t) for t in rows]
