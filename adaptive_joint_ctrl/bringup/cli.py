"""``adaptive-joint-run SCENARIO --out DIR``: the distributed system from a scenario file.

It runs ``BringUp`` (``adaptive_joint_ctrl.bringup.run``), writes ``timeseries.csv``,
``metrics.json`` and the figure, prints the metrics table and the verdict on the run,
and exits with its status (``adaptive_joint_ctrl.output.exit_status``; the README's
table). SIGINT, SIGTERM and SIGHUP stop every process (the bag is closed) and exit with
128 + the signal's number. A bad command line, scenario or ``ROS_DOMAIN_ID`` is refused
in one line with status 2. ``--controller NAME`` replaces the scenario's controller with
the comparison's NAME for its arm, as ``adaptive-joint-sim --controller`` does. See
docs/ros_interface.md.
"""

from __future__ import annotations

import argparse
import math
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from adaptive_joint_ctrl.bringup.run import (
    BringUp,
    CrossTalk,
    Interrupted,
    NodeLost,
    RecordIncomplete,
)
from adaptive_joint_ctrl.core.controller_specs import with_controller
from adaptive_joint_ctrl.core.metrics import lost_tracking_at
from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.core.scenario_schema import INTERFACES
from adaptive_joint_ctrl.output.exit_status import (
    ExitStatus,
    RunFacts,
    check_rate,
    error_line,
    judge_run,
    signal_name,
    signal_status,
)
from adaptive_joint_ctrl.output.files import output_dir_refusal
from adaptive_joint_ctrl.output.run_files import metrics_dict, metrics_table, write_run_outputs
from adaptive_joint_ctrl.runtime.node_process import StopSignals, domain_id_refusal

PROG = "adaptive-joint-run"
# The plant's counters that only another system's publishers raise in a run of the
# bring-up's own nodes (one controller per effort topic): cross-talk, whatever it caused.
CROSS_TALK_COUNTERS = {"effort_publisher_conflict": "efforts on a topic with two publishers"}


def seconds(text: str) -> float:
    """A finite duration > 0 s, for argparse."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number of seconds: {text!r}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds > 0, got "
                                         f"{text!r}")
    return value


def rate(text: str) -> float:
    """A rate in [0, 1], for argparse."""
    try:
        return check_rate(float(text), "the rate")
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error).replace("the rate ", "")) from None


def node_prefix(text: str) -> tuple[str, list[str]]:
    """``NODE=COMMAND`` (COMMAND split as a shell would), for argparse."""
    name, sep, command = text.partition("=")
    try:
        words = shlex.split(command)
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"{text!r}: {error}") from None
    if not sep or not name or not words:
        raise argparse.ArgumentTypeError(f"NODE=COMMAND, got {text!r}")
    return name, words


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose refusals are one line (no usage block)."""

    def error(self, message: str):  # noqa: D102 - argparse's
        self.exit(ExitStatus.REFUSED, f"{self.prog}: error: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog=PROG,
        description="Run a scenario on the distributed ROS 2 system (separate processes, or "
        "one arm_container process with --composed).")
    parser.add_argument("scenario", help="scenario name (config/scenarios) or YAML path")
    parser.add_argument("--out", type=Path, default=Path("out/run"), help="output directory")
    parser.add_argument("--duration", type=seconds, help="override timing.duration_s, s")
    parser.add_argument("--timing-mode", choices=("lockstep", "realtime"), default="lockstep")
    parser.add_argument("--interface", choices=INTERFACES, default=None,
                        help="the control loop's topics (default: the scenario's interface): "
                        "ros2_control runs joint_states and effort_controller/commands "
                        "through effort_command_mux, as a ros2_control arm "
                        "(docs/ros2_control.md)")
    parser.add_argument("--controller", metavar="NAME",
                        help="run the comparison's controller NAME (thesis, improved, pid, "
                        "seraji1989, ...: config/comparison) in place of the scenario's, at "
                        "the gains the comparison uses for the arm (an arm given by a "
                        "URDF path: computed from its inertia at load time, by the same "
                        "rule)")
    parser.add_argument("--no-bag", action="store_true", help="do not record a bag")
    parser.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    parser.add_argument("--timeout", type=seconds, default=300.0,
                        help="wall-time bound of the run, s")
    parser.add_argument("--namespace", default="", metavar="NS",
                        help="run the arm's nodes under this ROS namespace (e.g. arm1: "
                        "/arm1/joint_states, /arm1/clock); several arms can share a domain")
    parser.add_argument("--composed", action="store_true",
                        help="host the plant, the reference and the controllers in one "
                        "arm_container process, on one executor (default: a process each)")
    parser.add_argument("--realtime-priority", type=int, default=0, metavar="N",
                        help="SCHED_FIFO priority (1-98) of the plant and controller "
                        "processes, for --timing-mode realtime (default 0: none)")
    parser.add_argument("--max-miss-rate", type=rate, default=None, metavar="RATE",
                        help="realtime: fail the run (exit status 7) when more than this "
                        "fraction of its steps missed their deadline (default: misses "
                        "are reported only)")
    parser.add_argument("--node-prefix", type=node_prefix, action="append", default=[],
                        metavar="NODE=COMMAND",
                        help="run NODE's process under COMMAND, e.g. shoulder_controller="
                        "'ip netns exec host1' or 'ssh host1' (docs/deployment.md); "
                        "repeat per node")
    parser.add_argument("--animate", action="store_true",
                        help="also write arm.gif, an animation of the arm, beside figure.png")
    return parser


def repeated_prefix_refusal(prefixes: Sequence[tuple[str, list[str]]]) -> str:
    names = [name for name, _ in prefixes]
    twice = sorted({name for name in names if names.count(name) > 1})
    return f"--node-prefix given twice for {', '.join(twice)}" if twice else ""


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    refused = (domain_id_refusal() or output_dir_refusal(args.out)
               or repeated_prefix_refusal(args.node_prefix))
    if refused:
        parser.error(refused)
    overrides = {} if args.duration is None else {"timing.duration_s": args.duration}
    if args.interface is not None:
        overrides["interface"] = args.interface
    try:
        scenario = load_scenario(args.scenario, overrides)
        args.law_changed = False
        if args.controller is not None:
            scenario, args.law_changed = with_controller(scenario, args.controller)
        # The first stop signal ends the run's waits; the run then stops every process
        # (later signals change nothing).
        stop = StopSignals()
        stop.install()
        bringup = BringUp(scenario, args.out, args.timing_mode, not args.no_bag,
                          args.storage, args.timeout, realtime_priority=args.realtime_priority,
                          stop_signal=lambda: stop.signum, namespace=args.namespace,
                          node_prefixes=dict(args.node_prefix), composed=args.composed)
    except (ValueError, FileNotFoundError) as refused_input:
        parser.error(error_line(refused_input))
    started = time.monotonic()
    try:
        result = bringup.run(judge=lambda result: judge_run(run_facts(bringup, result, args)))
    except Interrupted as interrupted:
        print(f"{PROG}: stopped by {signal_name(interrupted.signum)}; every process "
              "stopped", file=sys.stderr)
        return signal_status(interrupted.signum)
    except CrossTalk as error:
        print(f"{PROG}: refused: {error}", file=sys.stderr)
        return _failed(ExitStatus.REFUSED)
    except NodeLost as error:
        print(f"{PROG}: {error}", file=sys.stderr)
        return _failed(ExitStatus.NODE_FAILED)
    except RecordIncomplete as error:
        print(f"{PROG}: {error}", file=sys.stderr)
        return _failed(ExitStatus.SAMPLES_MISSING)
    except FileNotFoundError as error:
        print(f"{PROG}: {error}", file=sys.stderr)
        return ExitStatus.REFUSED
    except OSError as error:
        print(f"{PROG}: the run's files in {args.out} could not be written: {error}",
              file=sys.stderr)
        return _failed(ExitStatus.ERROR)
    wall = time.monotonic() - started
    loss = bringup.scenario.tracking_loss_rad
    print(metrics_table([metrics_dict(result, tracking_loss_rad=loss)]), end="")
    verdict = bringup.verdict
    try:
        paths = write_run_outputs(result, args.out, tracking_loss_rad=loss)
        if args.animate:
            from adaptive_joint_ctrl.output.animation import write_arm_animation
            paths["animation"] = write_arm_animation(result, scenario, args.out)
    except OSError as error:
        # The verdict stands: the run happened; only its files are incomplete.
        print(f"{len(result.t)} steps in {wall:.1f} s wall ({args.timing_mode})")
        print(verdict.summary())
        print(f"{PROG}: outputs not written into {args.out}: {error}; the files already "
              f"there are unchanged (exit status {int(ExitStatus.ERROR)} ERROR)",
              file=sys.stderr)
        return ExitStatus.ERROR
    print(f"{len(result.t)} steps in {wall:.1f} s wall ({args.timing_mode}); "
          f"outputs: {', '.join(str(p) for p in paths.values())}")
    print(verdict.summary())
    return verdict.status


def _failed(status: ExitStatus) -> int:
    print(f"run: FAILED (exit status {int(status)} {status.name})", file=sys.stderr)
    return status


def run_facts(bringup: BringUp, result, args: argparse.Namespace) -> RunFacts:
    """What the finished bring-up did, from the plant's last ``/diagnostics`` and the
    children's exit statuses."""
    plant = bringup.record.plant_diagnostics if bringup.record is not None else {}

    def count(key: str) -> int:
        try:
            return int(plant.get(key, "0"))
        except ValueError:
            return 0
    failed = {name: f"exit status {code}" for name, code in bringup.exit_codes.items()
              if code != 0}
    if count("effort_timeouts"):
        # A controller that gave no effort within effort_timeout: lost for a while.
        what = ("the plant paused sim time" if args.timing_mode == "lockstep" else
                "the plant applied its safe action")
        failed[plant.get("lost_controllers") or "a controller"] = (
            f"no effort within effort_timeout, {count('effort_timeouts')} times: {what}; the "
            f"plant's state {plant.get('state', '?')}")
    loss = bringup.scenario.tracking_loss_rad
    conflicts = {key: count(key) for key in CROSS_TALK_COUNTERS if count(key)}
    cross_talk = ", ".join(f"the plant counted {n} {CROSS_TALK_COUNTERS[key]}"
                           for key, n in conflicts.items())
    return RunFacts(
        diverged_at_s=result.diverged_at_s, cross_talk=cross_talk,
        lost_tracking_at_s=lost_tracking_at(result.t, result.error, loss) if len(result.t)
        else None, tracking_loss_rad=loss,
        expect_divergence=bool(bringup.scenario.expect_divergence),
        overridden=bool(getattr(args, "law_changed", False)),
        timing_mode=args.timing_mode, n_steps=len(result.t),
        safe_actions=count("safe_actions"), deadline_misses=count("deadline_misses"),
        injected_misses=count("injected_misses"), max_miss_rate=args.max_miss_rate,
        failed_nodes=failed)


if __name__ == "__main__":
    sys.exit(main())
