"""The comparison on the arms, on both physics engines: every law, every arm scenario.

No rclpy here. ``adaptive-joint-compare compare --engine pinocchio mujoco`` runs each
scenario once per engine (the override ``plant.engine``), each arm with its own
controllers file (``config/comparison/controllers_<arm>.yaml``), and writes
``arms_comparison.json`` and ``arms_comparison.md``. The table has a row per scenario and
engine, a column per law; a cell is the largest ``|e|`` of any joint, mrad, and that
joint. ``*`` marks a law whose commanded effort reached a joint's effort limit
(``plant.effort_limits``, the URDF's on the URDF arms), where the plant clamps it.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path

from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.output.run_files import markdown_table
from adaptive_joint_ctrl.tools import executors, sweeps

SWEEP = "compare-arms"
ENGINES = ("pinocchio", "mujoco")
ARM_SCENARIOS = ("ur5_p3", "ur5_drop", "panda_p3", "panda_drop", "puma6_p3", "puma6_drop")


def add_arguments(compare: argparse.ArgumentParser) -> None:
    """``--engine`` of the ``compare`` subcommand."""
    compare.add_argument("--engine", nargs="+", choices=ENGINES, default=None,
                         help="run every scenario on each of these engines (plant.engine) "
                         "and write the arms' table (default scenarios: "
                         + " ".join(ARM_SCENARIOS) + "; block compare-arms)")


def points(scenarios: Sequence[str], engines: Sequence[str]) -> list[sweeps.SweepPoint]:
    """One point per scenario and engine."""
    return [sweeps.SweepPoint(SWEEP, name, 0.0, {"plant.engine": engine}, label=engine)
            for name in scenarios for engine in engines]


def run(scenarios: Sequence[str], engines: Sequence[str],
        specs: Sequence[sweeps.ControllerSpec] | None = None,
        executor: executors.Executor | None = None,
        progress: Callable[[int, int], None] | None = None) -> list[sweeps.CaseResult]:
    """Every law on every point; ``specs`` None: each arm's own controllers file."""
    cases: list[sweeps.CaseResult] = []
    for name in scenarios:
        mine = specs if specs is not None else sweeps.load_controller_specs(
            model=load_scenario(name).model_kind)
        cases += sweeps.run_points(points([name], engines), mine, 1, progress, executor)
    return cases


def limits_reached(case: sweeps.CaseResult) -> list[str]:
    """The joints whose commanded ``|effort|`` reached their effort limit in ``case``."""
    scenario = load_scenario(case.point.scenario)
    limits = dict(zip(scenario.joint_names, scenario.plant_effort_limits))
    return [joint for joint, m in case.metrics.items()
            if limits.get(joint) is not None and m.max_abs_effort >= limits[joint]]


def cell(case: sweeps.CaseResult | None) -> str:
    """``max|e| (joint)`` in mrad, ``*`` at an effort limit, ``div at`` when diverged."""
    if case is None:
        return "-"
    if not case.stable:
        return f"div at {case.diverged_at_s:.3g} s"
    joint, worst = max(case.metrics.items(), key=lambda item: item[1].max_abs_error_rad)
    mark = r"\*" if limits_reached(case) else ""
    return f"{worst.max_abs_error_rad * 1e3:.3g} ({joint}){mark}"


def _find(cases: Sequence[sweeps.CaseResult], scenario: str, engine: str, law: str
          ) -> sweeps.CaseResult | None:
    return next((c for c in cases if c.point.scenario == scenario
                 and c.point.label == engine and c.controller == law), None)


def table(cases: Sequence[sweeps.CaseResult]) -> str:
    """Rows scenario and engine, columns the laws (in the controllers files' order)."""
    mine = [c for c in cases if c.point.sweep == SWEEP]
    scenarios = list(dict.fromkeys(c.point.scenario for c in mine))
    engines = list(dict.fromkeys(c.point.label for c in mine))
    laws = list(dict.fromkeys(c.controller for c in mine))
    return markdown_table(["scenario", "engine", *laws], [
        [scenario, engine, *(cell(_find(mine, scenario, engine, law)) for law in laws)]
        for scenario in scenarios for engine in engines])


def limit_notes(cases: Sequence[sweeps.CaseResult]) -> list[str]:
    """One line per law and scenario at an effort limit: the joints, the engines."""
    reached: dict[tuple[str, str, tuple[str, ...]], list[str]] = {}
    for case in cases:
        joints = tuple(limits_reached(case)) if case.stable else ()
        if joints:
            key = (case.point.scenario, case.controller, joints)
            reached.setdefault(key, []).append(case.point.label)
    return [f"- {scenario}, {law}: {', '.join(joints)} ({', '.join(engines)})"
            for (scenario, law, joints), engines in reached.items()]


def max_engine_gap_rad(cases: Sequence[sweeps.CaseResult]) -> float:
    """Largest difference of a joint's max ``|e|`` between engines, same scenario and law."""
    gap = 0.0
    for case in cases:
        for other in cases:
            if (other.point.scenario, other.controller) != (case.point.scenario,
                                                            case.controller):
                continue
            if case.stable and other.stable:
                gap = max(gap, *(abs(m.max_abs_error_rad
                                     - other.metrics[j].max_abs_error_rad)
                                 for j, m in case.metrics.items()))
            elif case.stable != other.stable:
                gap = math.inf
    return gap


def markdown(cases: Sequence[sweeps.CaseResult]) -> str:
    """The generated block: the legend, the table, the limits reached, the engines' gap."""
    notes = limit_notes(cases)
    gap = max_engine_gap_rad(cases)
    legend = ("Cells: the largest max |e| of any joint, mrad (that joint); `\\*`: the law's "
              "commanded effort reached a joint's effort limit (`plant.effort_limits`: the "
              "URDF's on the UR5 and the Panda, none on the six-joint PUMA), where the "
              "plant clamps it; `div at`: diverged. 1 ms, each arm's "
              "`config/comparison/controllers_<arm>.yaml`.")
    parts = [legend, "", table(cases), ""]
    parts += (["At an effort limit (joints; engines):", "", *notes, ""] if notes
              else ["No law reaches an effort limit.", ""])
    parts.append(f"Largest difference of a joint's max |e| between the engines: "
                 f"{gap:.1e} rad." if math.isfinite(gap) else
                 "The engines disagree on which runs diverge.")
    return "\n".join(parts) + "\n"


def write(scenarios: Sequence[str], engines: Sequence[str], out: Path,
          specs: Sequence[sweeps.ControllerSpec] | None = None,
          executor: executors.Executor | None = None,
          progress: Callable[[int, int], None] | None = None) -> str:
    """Run the arms' comparison; write ``arms_comparison.json`` and ``.md`` in ``out``;
    return the markdown."""
    out.mkdir(parents=True, exist_ok=True)
    cases = run(scenarios, engines, specs, executor, progress)
    (out / "arms_comparison.json").write_text(
        json.dumps([c.as_dict() for c in cases], indent=1), encoding="utf-8")
    text = markdown(cases)
    (out / "arms_comparison.md").write_text(text, encoding="utf-8")
    return text


def from_args(args: argparse.Namespace, specs: Sequence[sweeps.ControllerSpec] | None,
              executor: executors.Executor | None) -> str:
    """Run ``compare --engine``; return the markdown."""
    return write(args.scenarios or ARM_SCENARIOS, args.engine, args.out, specs, executor)
