"""What this machine charges for a wake-up, below ROS: the floor under every loop figure.

    .venv/bin/python benchmarks/platform_floor.py

Prints (no assertions; with ``--update-doc`` also writes them as
``benchmarks/results/platform_floor.json`` and the block of docs/performance.md that
reads it):

- the round trip of one byte over two pipes between two processes (two wake-ups, no
  Python or DDS work to speak of);
- the process CPU per tick of an empty 1 kHz rclpy timer on the EventsExecutor, the
  cost of the realtime plant's tick before it does anything;
- the smallest loop over rclpy and Fast DDS: a node that sends one-value
  ``sensor_msgs/JointState`` samples to one or two echo processes, which send each one
  straight back (the same QoS as the control loop, nothing else published). Lockstep
  (the next sample once every echo answered): round trips per second and the one-way
  hop time. Realtime (a sample every 1 ms on a steady timer, as plant_sim): the share of
  ticks before every echo answered the last sample, the floor of the realtime plant's
  deadline-miss rate, and the round-trip latency. The 1 kHz loop with two echoes runs
  again under ``SCHED_FIFO`` 50 (this process and its echoes) where the kernel allows
  it: the floor under the nodes' ``realtime_priority``.

Its echo role, started by it: ``platform_floor.py echo NAME``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np
from performance_tables import command_line, run_started, write_record

from adaptive_joint_ctrl.runtime import scheduling

ROUND_TRIPS = 20000
TIMER_S = 2.0
LOOP_SAMPLES = 3000


def pipe_round_trip_us() -> tuple[float, float]:
    """Wall and parent-CPU microseconds per round trip."""
    to_child, from_parent = os.pipe()
    from_child, to_parent = os.pipe()
    child = os.fork()
    if child == 0:
        for _ in range(ROUND_TRIPS):
            os.read(to_child, 1)
            os.write(to_parent, b"x")
        os._exit(0)
    wall, cpu = time.perf_counter(), time.process_time()
    for _ in range(ROUND_TRIPS):
        os.write(from_parent, b"x")
        os.read(from_child, 1)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    os.waitpid(child, 0)
    return 1e6 * wall / ROUND_TRIPS, 1e6 * cpu / ROUND_TRIPS


def empty_timer_cpu_us(period_s: float = 0.001) -> tuple[float, float]:
    """Ticks per second and process CPU microseconds per tick of an empty timer."""
    import rclpy
    import rclpy.experimental
    from rclpy.clock import Clock, ClockType

    from adaptive_joint_ctrl.runtime.node_process import release_context

    context = rclpy.Context()
    rclpy.init(context=context)
    executor, nodes = None, []
    try:
        node = rclpy.create_node("platform_floor_timer", context=context)
        nodes.append(node)
        ticks = [0]
        node.create_timer(period_s, lambda: ticks.__setitem__(0, ticks[0] + 1),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        executor = rclpy.experimental.EventsExecutor(context=context)
        executor.add_node(node)
        executor.spin_once(timeout_sec=0.1)  # start-up work out of the figure
        start, cpu, first = time.monotonic(), time.process_time(), ticks[0]
        while time.monotonic() - start < TIMER_S:
            executor.spin_once(timeout_sec=0.1)
        n = ticks[0] - first
        rate = n / (time.monotonic() - start)
        per_tick = 1e6 * (time.process_time() - cpu) / max(1, n)
    finally:
        release_context(context, executor, nodes)
    return rate, per_tick


def run_echo(name: str) -> None:
    """Answer each sample on ``/<name>/ping`` with its send time and the receive time."""
    import rclpy
    import rclpy.experimental
    from sensor_msgs.msg import JointState

    from adaptive_joint_ctrl.interface.topics import CONTROL_INPUT, CONTROL_LOOP
    from adaptive_joint_ctrl.runtime.endpoints import qos_profile

    rclpy.init()
    try:
        node = rclpy.create_node(f"echo_{name}")
        pub = node.create_publisher(JointState, f"/{name}/pong", qos_profile(CONTROL_LOOP))
        reply = JointState(name=[name])

        def on_ping(msg) -> None:
            reply.position = [msg.position[0], time.monotonic()]
            pub.publish(reply)

        node.create_subscription(JointState, f"/{name}/ping", on_ping, qos_profile(CONTROL_INPUT))
        executor = rclpy.experimental.EventsExecutor()
        executor.add_node(node)
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()


def smallest_loop(n_echoes: int, period_s: float | None) -> dict[str, float]:
    """Figures of the loop with ``n_echoes`` echo processes; lockstep if ``period_s`` is
    None, else a steady timer of that period. Times in us. The echoes inherit this
    process's scheduling policy."""
    import rclpy
    import rclpy.experimental
    from rclpy.clock import Clock, ClockType
    from ros_bare_transport import wait_for_graph  # this script's folder is on the path
    from sensor_msgs.msg import JointState

    from adaptive_joint_ctrl.interface.topics import CONTROL_INPUT, CONTROL_LOOP
    from adaptive_joint_ctrl.runtime.endpoints import qos_profile
    from adaptive_joint_ctrl.runtime.node_process import release_context

    names = [f"echo{i}" for i in range(n_echoes)]
    echoes = [subprocess.Popen([sys.executable, __file__, "echo", n]) for n in names]
    context = rclpy.Context()
    rclpy.init(context=context)
    hops, round_trips = [], []
    sent = {"k": 0, "at": 0.0, "misses": 0}
    answered: set[str] = set()
    executor, nodes = None, []
    try:
        node = rclpy.create_node("smallest_loop", context=context)
        nodes.append(node)
        pubs = [node.create_publisher(JointState, f"/{n}/ping", qos_profile(CONTROL_LOOP))
                for n in names]
        ping = JointState(name=["ping"])

        def send() -> None:
            if sent["k"] and len(answered) < n_echoes:
                sent["misses"] += 1
            answered.clear()
            sent["k"] += 1
            sent["at"] = time.monotonic()
            ping.position = [sent["at"]]
            for pub in pubs:
                pub.publish(ping)

        def on_pong(name: str, msg) -> None:
            now = time.monotonic()
            sent_at, received_at = msg.position
            if sent_at != sent["at"]:
                return  # an answer to an older sample: late
            hops.append(received_at - sent_at)
            round_trips.append(now - sent_at)
            answered.add(name)
            if period_s is None and len(answered) == n_echoes:
                send()

        subs = [node.create_subscription(JointState, f"/{n}/pong",
                                         lambda m, n=n: on_pong(n, m), qos_profile(CONTROL_INPUT))
                for n in names]
        executor = rclpy.experimental.EventsExecutor(context=context)
        executor.add_node(node)
        wait_for_graph(executor, subs, pubs)
        start = time.monotonic()
        if period_s is None:
            send()
        else:
            node.create_timer(period_s, send, clock=Clock(clock_type=ClockType.STEADY_TIME))
        while sent["k"] < LOOP_SAMPLES:
            executor.spin_once(timeout_sec=0.5)
        wall = time.monotonic() - start
    finally:
        # With its participant: left alive, its readers would take the next loop's samples.
        release_context(context, executor, nodes)
        for echo in echoes:
            echo.terminate()
            echo.wait(timeout=10)
    hop, trip = 1e6 * np.array(hops), 1e6 * np.array(round_trips)
    return {"samples_per_s": sent["k"] / wall, "miss_rate": sent["misses"] / sent["k"],
            "hop_p50": float(np.percentile(hop, 50)), "hop_p99": float(np.percentile(hop, 99)),
            "trip_p50": float(np.percentile(trip, 50)),
            "trip_p99": float(np.percentile(trip, 99)), "trip_max": float(trip.max())}


def print_loop(label: str, f: dict[str, float], realtime: bool) -> dict[str, object]:
    """Print one loop's figures; returns them as a record's ``loops`` entry."""
    rate = (f"tick miss rate {f['miss_rate']:.4f}" if realtime
            else f"{f['samples_per_s']:.0f} round trips/s")
    print(f"smallest rclpy loop, {label}: {rate}; hop p50/p99 {f['hop_p50']:.0f}/"
          f"{f['hop_p99']:.0f} us; round trip p50/p99/max {f['trip_p50']:.0f}/"
          f"{f['trip_p99']:.0f}/{f['trip_max']:.0f} us")
    return {"label": label, "realtime": realtime, **f}


def main() -> None:
    if sys.argv[1:2] == ["echo"]:
        run_echo(sys.argv[2])
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--update-doc", action="store_true",
                        help="write benchmarks/results/platform_floor.json and its block of "
                        "docs/performance.md")
    args = parser.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", "221")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()}")
    started = run_started()
    wall, cpu = pipe_round_trip_us()
    print(f"pipe round trip between two processes: {wall:.1f} us wall, {cpu:.1f} us CPU "
          f"of the initiating process")
    rate, per_tick = empty_timer_cpu_us()
    print(f"empty 1 kHz rclpy timer (EventsExecutor): {rate:.0f} ticks/s, {per_tick:.0f} us "
          f"of process CPU per tick")
    loops = []
    for n_echoes in (1, 2):
        label = f"{n_echoes} echo process{'es' if n_echoes > 1 else ''}"
        loops.append(print_loop(f"lockstep, {label}", smallest_loop(n_echoes, None), False))
        loops.append(print_loop(f"1 kHz timer, {label}", smallest_loop(n_echoes, 0.001),
                                True))
    try:
        with scheduling.fifo_priority(50):
            fifo_loop = smallest_loop(2, 0.001)
        loops.append(print_loop("1 kHz timer, 2 echo processes, SCHED_FIFO 50", fifo_loop,
                                True))
    except ValueError as refused:  # the kernel's refusal, with what grants it
        print(f"smallest rclpy loop under SCHED_FIFO: skipped ({refused})")
    if args.update_doc:
        write_record("platform_floor", command_line("platform_floor.py"), started,
                     {"pipe_us": {"wall": wall, "cpu": cpu},
                      "timer": {"ticks_per_s": rate, "cpu_us_per_tick": per_tick},
                      "loops": loops})


if __name__ == "__main__":
    main()
