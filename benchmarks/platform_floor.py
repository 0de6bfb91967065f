"""What this machine charges for a wake-up, below ROS: the floor under every loop figure.

    .venv/bin/python benchmarks/platform_floor.py

Prints (no assertions; see docs/performance.md):

- the round trip of one byte over two pipes between two processes (two wake-ups, no
  Python or DDS work to speak of);
- the process CPU per tick of an empty 1 kHz rclpy timer on the EventsExecutor, the
  cost of the realtime plant's tick before it does anything.
"""

from __future__ import annotations

import os
import time

ROUND_TRIPS = 20000
TIMER_S = 2.0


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

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("platform_floor_timer", context=context)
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
        executor.remove_node(node)
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    return rate, per_tick


def main() -> None:
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()}")
    wall, cpu = pipe_round_trip_us()
    print(f"pipe round trip between two processes: {wall:.1f} us wall, {cpu:.1f} us CPU "
          f"of the initiating process")
    rate, per_tick = empty_timer_cpu_us()
    print(f"empty 1 kHz rclpy timer (EventsExecutor): {rate:.0f} ticks/s, {per_tick:.0f} us "
          f"of process CPU per tick")


if __name__ == "__main__":
    main()
