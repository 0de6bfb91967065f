"""The floor of a garbage flood on a controller's state topic: what taking one message of
plausible garbage through rclpy costs the subscriber's process, before any check of the
package's, and so the rate of such garbage that alone fills a core.

    .venv/bin/python benchmarks/garbage_floor.py [--rounds 3] [--rate 5000] [--seconds 4]

A driver process publishes, paced at ``--rate`` messages a second for ``--seconds``, a
``sensor_msgs/JointState`` of one joint that names another joint (``elbow``) on
``/shoulder/joint_state``, with the state topic's QoS (reliable, keep-last 10): the size
and the CDR encapsulation of a real state, so the state reader's length and header checks
let it through. A subscriber process of its own takes it raw, as a joint controller does,
on an ``EventsExecutor``, with one of two callbacks, interleaved round by round:

- ``empty``: counts the message and does nothing else: rclpy's and Fast DDS's own cost of
  a message, which no check of the package's can remove (rclpy 7.1.6 has no content
  filter: its ``create_subscription`` takes no ``content_filter_options``);
- ``reader``: the controller's state reader and parser (``cdr.JointStateReader``,
  ``conversions.parse_single_joint_state``), refusing it as ``wrong_joint`` after
  rclpy's deserializer.

The figure is the subscriber process's CPU time (every thread: the executor's and Fast
DDS's) from its first message to its last, less its idle rate, per message taken; and
``1e6 / that`` messages a second fill one core. A run whose subscriber took fewer than it
was sent (``taken`` < ``sent``: its queue of 10 overflowed) counts the receiving of the
dropped ones in the cost of those taken: choose a ``--rate`` it keeps up with. Prints
``key=value`` lines per run and the medians; no assertions (docs/reliability.md says what
a flood does to a run).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time

MODES = ("empty", "reader")
TOPIC = "/shoulder/joint_state"
# The subscriber ends once no message came for this long after its first, s.
QUIET_S = 1.0
# How long the subscriber measures its idle CPU rate before the flood, s.
IDLE_S = 1.0
# Bounded waits of the driver: discovery, and the subscriber's start and result, s.
MATCH_TIMEOUT_S = 30.0
RESULT_TIMEOUT_S = 60.0


def _garbage() -> bytes:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    msg = JointState(name=["elbow"], position=[0.0], velocity=[0.0], effort=[0.0])
    return serialize_message(msg)


def subscribe(mode: str) -> None:
    """The subscriber's role: one raw subscription, its idle rate, then the flood."""
    import rclpy
    import rclpy.experimental

    from adaptive_joint_ctrl.interface import cdr, conversions, topics
    from adaptive_joint_ctrl.interface.conversions import BadInput
    from adaptive_joint_ctrl.runtime.endpoints import subscription

    rclpy.init()
    node = rclpy.create_node("garbage_floor_subscriber")
    marks: list[tuple[float, float]] = []
    reader = cdr.JointStateReader(("shoulder",))

    def empty(_data: bytes) -> None:
        marks.append((time.monotonic(), time.process_time()))

    def checked(data: bytes) -> None:
        try:
            conversions.parse_single_joint_state(reader.read(data), "shoulder")
        except BadInput:
            pass
        marks.append((time.monotonic(), time.process_time()))

    subscription(node, topics.joint_state("shoulder"), empty if mode == "empty" else checked,
                 topics.CONTROL_INPUT, raw=True)
    executor = rclpy.experimental.EventsExecutor()
    executor.add_node(node)
    wall0, cpu0 = time.monotonic(), time.process_time()
    while time.monotonic() - wall0 < IDLE_S:
        executor.spin_once(timeout_sec=0.05)
    idle = (time.process_time() - cpu0) / (time.monotonic() - wall0)
    print("ready", flush=True)
    deadline = time.monotonic() + RESULT_TIMEOUT_S
    while time.monotonic() < deadline and not (
            marks and time.monotonic() - marks[-1][0] > QUIET_S):
        executor.spin_once(timeout_sec=0.05)
    taken = len(marks)
    if taken > 1:
        (t0, c0), (t1, c1) = marks[0], marks[-1]
        cpu_us = ((c1 - c0) - idle * (t1 - t0)) / (taken - 1) * 1e6
        print(f"taken={taken} cpu_us_per_msg={cpu_us:.2f} idle_cpu={idle:.4f} "
              f"wall_s={t1 - t0:.3f}", flush=True)
    else:
        print(f"taken={taken}", flush=True)
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown()


def _readline(process: subprocess.Popen, timeout_s: float) -> str:
    """The subscriber's next line, within ``timeout_s`` (its stdout is line-buffered)."""
    import select

    ready, _, _ = select.select([process.stdout], [], [], timeout_s)
    if not ready:
        raise TimeoutError(f"no line from the subscriber within {timeout_s} s")
    return process.stdout.readline().strip()


def run_once(node, publisher, mode: str, rate: float, seconds: float) -> dict[str, float]:
    """One flood against a fresh subscriber in ``mode``; its figures."""
    process = subprocess.Popen([sys.executable, __file__, "subscribe", mode],
                               stdout=subprocess.PIPE, text=True, bufsize=1)
    try:
        deadline = time.monotonic() + MATCH_TIMEOUT_S
        while publisher.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                raise TimeoutError("the subscriber's reader never matched")
            time.sleep(0.01)
        line = _readline(process, MATCH_TIMEOUT_S)
        if line != "ready":
            raise RuntimeError(f"the subscriber said {line!r}")
        data, n = _garbage(), int(rate * seconds)
        start = time.perf_counter()
        for i in range(n):
            publisher.publish(data)
            lag = start + (i + 1) / rate - time.perf_counter()
            if lag > 0:
                time.sleep(lag)
        sent_s = time.perf_counter() - start
        result = _readline(process, RESULT_TIMEOUT_S)
        process.wait(timeout=RESULT_TIMEOUT_S)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    figures = dict(pair.split("=") for pair in result.split())
    values = {key: float(value) for key, value in figures.items()}
    values.update(sent=n, sent_rate=n / sent_s)
    return values


def _summary(mode: str, values: list[float]) -> str:
    median = statistics.median(values)
    return (f"median mode={mode} cpu_us_per_msg={median:.1f} "
            f"fills_one_core_at_msgs_per_s={1e6 / median:.0f} runs={len(values)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--rate", type=float, default=5000.0, help="messages a second")
    parser.add_argument("--seconds", type=float, default=4.0, help="length of each flood")
    args = parser.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", "224")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    import rclpy
    from sensor_msgs.msg import JointState

    from adaptive_joint_ctrl.interface import topics
    from adaptive_joint_ctrl.runtime.endpoints import qos_profile

    rclpy.init()
    node = rclpy.create_node("garbage_floor_flood")
    publisher = node.create_publisher(JointState, TOPIC, qos_profile(topics.CONTROL_INPUT))
    costs: dict[str, list[float]] = {mode: [] for mode in MODES}
    try:
        for round_index in range(args.rounds):
            for mode in MODES:
                values = run_once(node, publisher, mode, args.rate, args.seconds)
                print(f"round={round_index} mode={mode} " + " ".join(
                    f"{key}={value:g}" for key, value in values.items()), flush=True)
                if "cpu_us_per_msg" in values:
                    costs[mode].append(values["cpu_us_per_msg"])
    finally:
        node.destroy_node()
        rclpy.shutdown()
    for mode, values in costs.items():
        if values:
            print(_summary(mode, values))


if __name__ == "__main__":
    if sys.argv[1:2] == ["subscribe"]:
        subscribe(sys.argv[2])
    else:
        main()
