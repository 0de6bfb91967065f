"""What the rolling reference horizon costs, per chunk and per point, outside ROS traffic.

The generator's side: sampling the cycloid at a chunk's control instants and writing the
chunk's CDR (``reference_generator._publish_chunk`` without the publish), beside building
the message object as a plain rclpy node would. The controller's side: reading the chunk
from its bytes (``cdr.ReferenceChunkReader``), parsing it
(``conversions.parse_trajectory``), and extending the held trajectory with it and pruning
what was passed (``ReferenceInput.take``'s stream path), beside deserializing it as rclpy
does for a plain subscription. Prints the best of ``--repeats``
runs of ``--chunks`` chunks; run ``--chunk-points`` 20 (the default chunk) and, for the
scale, 1000 (the whole-run message of a 1 s reference before the rolling horizon);
``--update-doc`` writes the figures as ``benchmarks/results/reference_stream.json`` and
the block of docs/performance.md that reads it::

    .venv/bin/python benchmarks/reference_stream.py --chunk-points 20
"""

from __future__ import annotations

import argparse
import time

from performance_tables import command_line, run_started, write_record
from rclpy.serialization import deserialize_message, serialize_message

from adaptive_joint_ctrl.core.reference import CycloidReference
from adaptive_joint_ctrl.interface import cdr, conversions
from adaptive_joint_ctrl.interface.conversions import JointTrajectory

PERIOD_NS = 1_000_000


def chunk_message(source: CycloidReference, first_k: int, points: int) -> JointTrajectory:
    steps = range(first_k, first_k + points)
    times = [k * PERIOD_NS for k in steps]
    return conversions.reference_msg("shoulder", times[0], times,
                                     [source.sample(k * 1e-3) for k in steps])


def best_us(run, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        started = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - started)
    return best * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--chunk-points", type=int, default=20)
    parser.add_argument("--chunks", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--update-doc", action="store_true",
                        help="write benchmarks/results/reference_stream.json and its block "
                        "of docs/performance.md")
    args = parser.parse_args()
    started, rows = run_started(), []
    source = CycloidReference(-1.0, 0.0, 1.0)
    n, size = args.chunks, args.chunk_points
    buffer = cdr.ReferenceChunkBuffer("shoulder", size)

    def write_chunk(i: int) -> bytes:
        steps = range(i * size, (i + 1) * size)
        times = [k * PERIOD_NS for k in steps]
        return buffer.fill(times[0], times, [source.sample(k * 1e-3) for k in steps])

    def generate() -> None:
        for i in range(n):
            write_chunk(i)

    # The controller takes what the generator publishes: the buffer's bytes (a plain
    # rclpy node's serialized message has another layout, which the reader hands to rclpy).
    data = [bytes(write_chunk(i)) for i in range(n)]
    plain = [serialize_message(chunk_message(source, i * size, size)) for i in range(n)]

    def build_messages() -> None:
        for i in range(n):
            chunk_message(source, i * size, size)

    reader = cdr.ReferenceChunkReader("shoulder", max_points=size)

    def take() -> None:
        held = None
        for i, raw in enumerate(data):
            new = conversions.parse_trajectory(reader.read(raw), "shoulder")
            if held is None:
                held = new
            else:
                held.extend(new)
                held.prune(i * size * PERIOD_NS)

    def read_only() -> None:
        for raw in data:
            reader.read(raw)

    def deserialize_only() -> None:
        for raw in plain:
            deserialize_message(raw, JointTrajectory)

    for label, run in (("generator: sample and write the CDR", generate),
                       ("generator, plain rclpy: sample and build the message", build_messages),
                       ("controller: read the CDR", read_only),
                       ("controller: read, parse, extend, prune", take),
                       ("controller, plain rclpy: deserialize", deserialize_only)):
        total = best_us(run, args.repeats)
        print(f"{label}: {total / n:.0f} us per chunk of {size} points, "
              f"{total / (n * size):.1f} us per point")
        rows.append({"label": label, "us_per_chunk": total / n,
                     "us_per_point": total / (n * size)})
    if args.update_doc:
        write_record("reference_stream", command_line("reference_stream.py"), started,
                     {"chunk_points": size, "chunks": n, "repeats": args.repeats,
                      "rows": rows})


if __name__ == "__main__":
    main()
