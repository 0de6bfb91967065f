"""The bare transport limit of the lockstep loop: the same processes, topics, QoS and
message types as plant_sim + joint_controller, with empty callbacks (no dynamics, no law).

Roles, each its own process::

    python benchmarks/ros_bare_transport.py plant N_STEPS shoulder elbow
    python benchmarks/ros_bare_transport.py controller JOINT

The plant prints ``process_cpu_us_per_step=<int> steps_per_wall_s=<float>`` when its N
steps are done.
"""

from __future__ import annotations

import sys
import time

import rclpy
import rclpy.experimental

from adaptive_joint_ctrl import conversions
from adaptive_joint_ctrl.conversions import JointState
from adaptive_joint_ctrl.core.law import LawOutput
from adaptive_joint_ctrl.qos import clock_qos, control_input_qos, telemetry_qos

PERIOD_NS = 1_000_000


def run_plant(n_steps: int, joints: list[str]) -> None:
    node = rclpy.create_node("bare_plant")
    joint_pubs = [node.create_publisher(JointState, f"/{j}/joint_state", telemetry_qos())
                  for j in joints]
    states = node.create_publisher(JointState, "/joint_states", telemetry_qos())
    clock = node.create_publisher(conversions.Clock, "/clock", clock_qos())
    applied = node.create_publisher(JointState, "/applied_effort", telemetry_qos())
    disturbance = node.create_publisher(JointState, "/disturbance", telemetry_qos())
    got: set[str] = set()
    step = [0]
    zeros = [0.0] * len(joints)
    # The messages are filled the way the nodes fill theirs (conversions' buffers).
    joint_buffers = [conversions.JointStateBuffer((j,)) for j in joints]
    states_buffer = conversions.JointStateBuffer(joints)
    applied_buffer = conversions.JointStateBuffer(joints, ("effort",))
    disturbance_buffer = conversions.JointStateBuffer(joints, ("effort",))
    clock_buffer = conversions.ClockBuffer()

    def publish_state() -> None:
        stamp = step[0] * PERIOD_NS
        for buffer, pub in zip(joint_buffers, joint_pubs):
            pub.publish(buffer.fill(stamp, (0.0,), (0.0,), (0.0,)))
        clock.publish(clock_buffer.clock(stamp))
        states.publish(states_buffer.fill(stamp, zeros, zeros, zeros))

    def on_effort(joint: str, _msg) -> None:
        got.add(joint)
        if len(got) < len(joints):
            return
        got.clear()
        stamp = step[0] * PERIOD_NS
        step[0] += 1
        if step[0] < n_steps:
            publish_state()
        applied.publish(applied_buffer.fill(stamp, efforts=zeros))
        disturbance.publish(disturbance_buffer.fill(stamp, efforts=zeros))

    subs = [node.create_subscription(JointState, f"/{j}/effort",
                                     lambda m, j=j: on_effort(j, m), control_input_qos())
            for j in joints]
    executor = rclpy.experimental.EventsExecutor()
    executor.add_node(node)
    while not (all(s.get_publisher_count() for s in subs)
               and all(p.get_subscription_count() for p in joint_pubs)):
        executor.spin_once(timeout_sec=0.05)
    started, started_cpu = time.monotonic(), time.process_time()
    publish_state()
    while step[0] < n_steps:
        executor.spin_once(timeout_sec=0.5)
    wall = time.monotonic() - started
    cpu_us = 1e6 * (time.process_time() - started_cpu) / n_steps
    print(f"process_cpu_us_per_step={cpu_us:.0f} steps_per_wall_s={n_steps / wall:.1f}",
          flush=True)


def run_controller(joint: str) -> None:
    node = rclpy.create_node(f"bare_{joint}_controller")
    effort = node.create_publisher(JointState, f"/{joint}/effort", telemetry_qos())
    state = node.create_publisher(JointState, f"/{joint}/controller_state", telemetry_qos())
    out = LawOutput(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False)
    effort_buffer = conversions.EffortBuffer(joint)
    state_buffer = conversions.ControllerStateBuffer()

    def on_state(msg) -> None:
        stamp = conversions.time_to_ns(msg.header.stamp)
        effort.publish(effort_buffer.effort(stamp, 0.0))
        state.publish(state_buffer.state(stamp, 0.0, 0.0, out))

    node.create_subscription(JointState, f"/{joint}/joint_state", on_state,
                             control_input_qos())
    executor = rclpy.experimental.EventsExecutor()
    executor.add_node(node)
    while rclpy.ok():
        executor.spin_once(timeout_sec=0.1)


def main() -> None:
    rclpy.init()
    try:
        if sys.argv[1] == "plant":
            run_plant(int(sys.argv[2]), sys.argv[3:])
        else:
            run_controller(sys.argv[2])
    except KeyboardInterrupt:
        pass
    finally:
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
