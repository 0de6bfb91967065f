"""``adaptive-joint-run SCENARIO --out DIR``: the distributed system from a scenario file.

It runs ``BringUp`` (``adaptive_joint_ctrl.bringup.run``), writes ``timeseries.csv``,
``metrics.json`` and the figure, and prints the metrics table. See
docs/ros_interface.md.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from adaptive_joint_ctrl.bringup.run import BringUp
from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.output.run_files import metrics_dict, metrics_table, write_run_outputs


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="adaptive-joint-run",
        description="Run a scenario on the distributed ROS 2 system (separate processes).")
    parser.add_argument("scenario", help="scenario name (config/scenarios) or YAML path")
    parser.add_argument("--out", type=Path, default=Path("out/run"), help="output directory")
    parser.add_argument("--duration", type=float, help="override timing.duration_s, s")
    parser.add_argument("--timing-mode", choices=("lockstep", "realtime"), default="lockstep")
    parser.add_argument("--no-bag", action="store_true", help="do not record a bag")
    parser.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    parser.add_argument("--timeout", type=float, default=300.0,
                        help="wall-time bound of the run, s")
    parser.add_argument("--realtime-priority", type=int, default=0, metavar="N",
                        help="SCHED_FIFO priority (1-98) of the plant and controller "
                        "processes, for --timing-mode realtime (default 0: none)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    overrides = {} if args.duration is None else {"timing.duration_s": args.duration}
    scenario = load_scenario(args.scenario, overrides)
    try:
        bringup = BringUp(scenario, args.out, args.timing_mode, not args.no_bag,
                          args.storage, args.timeout, realtime_priority=args.realtime_priority)
    except ValueError as refused:
        parser.error(str(refused))
    started = time.monotonic()
    try:
        result = bringup.run()
    except (RuntimeError, FileNotFoundError) as error:
        print(f"adaptive-joint-run: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("adaptive-joint-run: interrupted; every process stopped", file=sys.stderr)
        return 130
    wall = time.monotonic() - started
    paths = write_run_outputs(result, args.out)
    print(metrics_table([metrics_dict(result)]), end="")
    print(f"{len(result.t)} steps in {wall:.1f} s wall ({args.timing_mode}); "
          f"outputs: {', '.join(str(p) for p in paths.values())}")
    unclean = {k: v for k, v in bringup.exit_codes.items() if v not in (0,)}
    if unclean:
        print(f"processes that did not exit cleanly: {unclean}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
