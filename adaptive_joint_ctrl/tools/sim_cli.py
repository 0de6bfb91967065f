"""``adaptive-joint-sim``: run thesis scenarios offline and write their outputs.

No rclpy here. Usage::

    adaptive-joint-sim sim1_p1 --out out/sim1_p1
    adaptive-joint-sim sim1_p1 --out out/fast --set timing.control_period_s=0.0005
    adaptive-joint-sim sim1_p1 --out out/pid --controller pid   # a comparison law instead
    adaptive-joint-sim sim1_p1 sim2_p1 --out out/pair     # several: DIR/<name>/ + metrics.md
    adaptive-joint-sim --all --out out/reproduction       # every scenario
    adaptive-joint-sim --all --scenario-dir my/scenarios --out out/mine
    adaptive-joint-sim --list

One scenario writes ``timeseries.csv``, ``metrics.json`` and ``figure.png`` into DIR
(see ``adaptive_joint_ctrl.output.run_files``), and with ``--animate`` ``arm.gif``
(``adaptive_joint_ctrl.output.animation``); several write each into ``DIR/<name>/``
and a Markdown table of all metrics into ``DIR/metrics.md``. ``--set`` takes dotted paths
into the scenario file, with YAML values (``--set plant.effort_limits.shoulder=186.4``).
``--controller NAME`` replaces the scenario's controller with the comparison's NAME for its
arm (``core/controller_specs.py``; for an arm given by a URDF path, its gains by the rule
of ``core/gain_scaling.py`` at load time).
Progress goes to stderr when it is a terminal, unless ``--quiet``. Exit status
(``adaptive_joint_ctrl.output.exit_status``, the README's table): 0 when every run did
what its scenario says (a divergence the scenario expects included), 5 when one diverged
or lost its path (``tracking_loss_rad``) unexpectedly (or stayed stable where the
unchanged file expects divergence), 2 on bad
input (unknown scenario, bad override), 1 when a run failed; with several runs, the
first of these in the table's order.
"""

from __future__ import annotations

import argparse
import copy
import math
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

import yaml

from adaptive_joint_ctrl.core.controller_specs import with_controller
from adaptive_joint_ctrl.core.scenario import (
    Scenario,
    list_scenarios,
    load_scenario,
    scenario_from_dict,
)
from adaptive_joint_ctrl.core.simulation import SimulationResult, simulate
from adaptive_joint_ctrl.output.exit_status import (
    ExitStatus,
    RunFacts,
    combined,
    error_line,
    judge_run,
)
from adaptive_joint_ctrl.output.run_files import (
    format_value,
    metrics_dict,
    metrics_table,
    write_run_outputs,
)

# Top-level keys of a scenario file: an override elsewhere is a typo, refused.
SCENARIO_KEYS = ("name", "description", "thesis_figure", "expect_divergence",
                 "tracking_loss_rad", "plant", "reference", "controller", "disturbances",
                 "timing", "sensors")

EXIT_OK, EXIT_RUN_FAILED, EXIT_BAD_INPUT = ExitStatus.OK, ExitStatus.ERROR, ExitStatus.REFUSED


class UsageError(Exception):
    """Bad command-line input: reported as one line, exit status 2."""


def parse_override(text: str) -> tuple[str, Any]:
    """``"a.b=value"`` to ``("a.b", value)``, the value parsed as YAML."""
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key or any(not part for part in key.split(".")):
        raise UsageError(f"--set {text!r}: expected KEY.PATH=VALUE")
    if key.split(".")[0] not in SCENARIO_KEYS:
        raise UsageError(f"--set {text!r}: unknown top-level key {key.split('.')[0]!r}; "
                         f"known: {', '.join(SCENARIO_KEYS)}")
    try:
        parsed = yaml.safe_load(value)
    except yaml.YAMLError as exc:
        raise UsageError(f"--set {text!r}: value is not valid YAML ({exc})") from None
    if isinstance(parsed, str):
        # YAML 1.1 reads "5e-05" (no dot) as a string; on a command line it means a number.
        try:
            return key, float(parsed)
        except ValueError:
            pass
    return key, parsed


def apply_overrides(raw: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """A deep copy of a scenario mapping with dotted overrides applied.

    A path part that indexes a list must be an integer in range (``disturbances.0.t_s``);
    missing mapping keys are created (``plant.effort_limits.shoulder``).
    """
    raw = copy.deepcopy(raw)
    for dotted, value in overrides.items():
        node: Any = raw
        parts = dotted.split(".")
        for depth, part in enumerate(parts):
            last = depth == len(parts) - 1
            where = ".".join(parts[:depth]) or "the scenario"
            if isinstance(node, list):
                if not (part.isdigit() and int(part) < len(node)):
                    raise UsageError(f"--set {dotted}: {where} is a list of {len(node)}; "
                                     f"{part!r} is not an index in it")
                key: Any = int(part)
            elif isinstance(node, dict):
                key = part
                if not last and node.get(key) is None:
                    node[key] = {}
            else:
                raise UsageError(f"--set {dotted}: {where} is a value, not a mapping")
            if last:
                node[key] = value
            else:
                node = node[key]
    return raw


def load_with_overrides(name: str, overrides: dict[str, Any]) -> Scenario:
    """Load a scenario, turning every way it can be wrong into a ``UsageError``."""
    return load_for_run(name, overrides)[0]


def load_for_run(name: str, overrides: dict[str, Any], controller: str | None = None
                 ) -> tuple[Scenario, bool]:
    """Load a scenario with its overrides and, if given, the comparison's ``controller``
    in place of its own; return it and whether its law or settings changed. Every way it
    can be wrong becomes a ``UsageError``."""
    try:
        scenario = load_scenario(name)
        if overrides:
            scenario = scenario_from_dict(apply_overrides(dict(scenario.raw), overrides))
        law_changed = False
        if controller is not None:
            scenario, law_changed = with_controller(scenario, controller)
        return scenario, bool(overrides) or law_changed
    except FileNotFoundError as exc:
        raise UsageError(error_line(exc)) from None
    except (ValueError, TypeError, KeyError, AttributeError, yaml.YAMLError) as exc:
        detail = f"{type(exc).__name__}: {exc}" if isinstance(exc, (TypeError, KeyError,
                                                                    AttributeError)) else exc
        raise UsageError(f"scenario {name!r}: {detail}") from None


def progress_printer(label: str, stream: TextIO) -> Callable[[int, int], None]:
    """A ``simulate`` progress callback that rewrites one percentage line on ``stream``."""
    def report(step: int, n_steps: int) -> None:
        stream.write(f"\r{label}: {100.0 * step / max(n_steps, 1):5.1f} %")
        stream.flush()
    return report


def run_one(scenario: Scenario, out_dir: Path, show_progress: bool,
            settle_tolerance_rad: float | None, animate: bool = False
            ) -> tuple[SimulationResult, dict[str, Any]]:
    """Simulate ``scenario`` and write its three files into ``out_dir`` (and ``arm.gif``
    with ``animate``)."""
    progress = progress_printer(scenario.name, sys.stderr) if show_progress else None
    result = simulate(scenario, progress=progress)
    if show_progress:
        sys.stderr.write(f"\r{scenario.name}: 100.0 %\n")
    loss = scenario.tracking_loss_rad
    write_run_outputs(result, out_dir, settle_tolerance_rad, loss)
    if animate:
        from adaptive_joint_ctrl.output.animation import write_arm_animation
        write_arm_animation(result, scenario, out_dir)
    return result, metrics_dict(result, settle_tolerance_rad, loss)


def summary_line(scenario: Scenario, metrics: dict[str, Any], overridden: bool = False,
                 controller: str | None = None) -> str:
    """One stdout line per run: errors per joint and whether it diverged as expected.

    With ``overridden`` (``--set``, or ``--controller`` with another law) the file's
    ``expect_divergence`` may not apply, and a stable run is only noted, not flagged.
    """
    errors = ", ".join(f"{joint} max|e| {format_value(m['max_abs_error_rad'], 1e3)} mrad"
                       for joint, m in metrics["joints"].items())
    diverged = metrics["diverged_at_s"]
    lost = metrics["lost_tracking_at_s"]
    if diverged is None and lost is not None:
        status = (f"lost tracking at {lost:.4g} s (|e| > {metrics['tracking_loss_rad']:g} "
                  "rad)" + (", as expected" if scenario.expect_divergence else ": LOST"))
    elif diverged is None:
        status = "ok"
        if scenario.expect_divergence:
            status = ("ok (the file expects divergence with its own law and settings)"
                      if overridden else "UNEXPECTEDLY STABLE")
    else:
        status = ("diverged as expected" if scenario.expect_divergence else "DIVERGED")
        status += f" at {diverged:.4g} s"
    law = f" (controller {controller})" if controller else ""
    return f"{scenario.name}{law}: {errors}; {status}"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="adaptive-joint-sim",
        description="Run thesis scenarios offline; write timeseries.csv, metrics.json and "
                    "figure.png.")
    parser.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                        help="scenario name (see --list) or path to a YAML file")
    parser.add_argument("--out", type=Path, help="output directory")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY.PATH=VALUE", help="override a scenario value (repeatable)")
    parser.add_argument("--controller", metavar="NAME",
                        help="run the comparison's controller NAME (thesis, improved, pid, "
                        "seraji1989, ...: config/comparison) in place of the scenario's, at "
                        "the gains the comparison uses for the arm (an arm given by a "
                        "URDF path: computed from its inertia at load time, by the same "
                        "rule)")
    parser.add_argument("--all", action="store_true", help="run every scenario")
    parser.add_argument("--scenario-dir", type=Path, default=None, metavar="DIR",
                        help="with --all or --list: the scenarios of DIR/*.yaml instead of "
                             "the package's")
    parser.add_argument("--list", action="store_true", help="list scenarios and exit")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")
    parser.add_argument("--settle-tolerance", type=float, default=None, metavar="RAD",
                        help="band for the settling time, rad (default 1e-3)")
    parser.add_argument("--animate", action="store_true",
                        help="also write arm.gif, an animation of the arm, beside figure.png")
    return parser


def _select(args: argparse.Namespace) -> list[str]:
    if args.all and args.scenarios:
        raise UsageError("give scenario names or --all, not both")
    names = _all_names(args.scenario_dir) if args.all else list(args.scenarios)
    if not names:
        raise UsageError("no scenario given (name one, or use --all or --list)")
    if args.out is None:
        raise UsageError("--out DIR is required")
    tol = args.settle_tolerance
    if tol is not None and not (math.isfinite(tol) and tol > 0.0):
        raise UsageError(f"--settle-tolerance must be > 0 rad, got {tol}")
    return names


def _run(args: argparse.Namespace) -> int:
    names = _select(args)
    overrides = dict(parse_override(text) for text in args.overrides)
    # Load everything first, so that a bad name or override fails before any long run.
    loaded = [load_for_run(name, overrides, args.controller) for name in names]
    scenarios = [scenario for scenario, _ in loaded]
    changed = {scenario.name: overridden for scenario, overridden in loaded}
    show_progress = not args.quiet and sys.stderr.isatty()
    single = len(scenarios) == 1 and not args.all
    collected = []
    status = EXIT_OK
    for scenario in scenarios:
        out_dir = args.out if single else args.out / scenario.name
        try:
            _, metrics = run_one(scenario, out_dir, show_progress, args.settle_tolerance,
                                 args.animate)
        except (ValueError, OSError) as exc:
            print(f"adaptive-joint-sim: {scenario.name} failed: {exc}", file=sys.stderr)
            status = combined(status, EXIT_RUN_FAILED)
            continue
        collected.append(metrics)
        print(summary_line(scenario, metrics, overridden=changed[scenario.name],
                           controller=args.controller))
        verdict = judge_run(RunFacts(diverged_at_s=metrics["diverged_at_s"],
                                     lost_tracking_at_s=metrics["lost_tracking_at_s"],
                                     tracking_loss_rad=scenario.tracking_loss_rad,
                                     expect_divergence=bool(scenario.expect_divergence),
                                     overridden=changed[scenario.name]))
        status = combined(status, verdict.status)
    if not single:
        table = args.out / "metrics.md"
        table.parent.mkdir(parents=True, exist_ok=True)
        table.write_text("# Metrics of every run\n\n" + metrics_table(collected),
                         encoding="utf-8")
    return status


def _all_names(scenario_dir: Path | None) -> list[str]:
    """Every scenario: the package's names, or the YAML paths in ``scenario_dir``."""
    if scenario_dir is None:
        return list_scenarios()
    if not scenario_dir.is_dir():
        raise UsageError(f"--scenario-dir {scenario_dir}: not a directory")
    paths = sorted(str(p) for p in scenario_dir.glob("*.yaml"))
    if not paths:
        raise UsageError(f"--scenario-dir {scenario_dir}: no *.yaml files")
    return paths


def _list(scenario_dir: Path | None) -> int:
    for name in _all_names(scenario_dir):
        try:
            scenario = load_scenario(name)
        except (ValueError, TypeError, KeyError) as exc:
            print(f"{name:22s} (invalid: {exc})")
            continue
        figure = f"figure {scenario.thesis_figure}" if scenario.thesis_figure else "variant"
        note = "  [expected to diverge]" if scenario.expect_divergence else ""
        summary = scenario.description.splitlines()[0][:56]
        print(f"{scenario.name:22s} {figure:11s} {summary}{note}")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``adaptive-joint-sim``; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        return _list(args.scenario_dir) if args.list else _run(args)
    except UsageError as exc:
        print(f"adaptive-joint-sim: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:
        # The reader (e.g. `| head`) went away: stop quietly, as Unix tools do.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
