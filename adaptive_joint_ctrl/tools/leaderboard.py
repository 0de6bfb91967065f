"""The leaderboard: every per-joint law on every thesis scenario under seven conditions.

No rclpy here. Each cell is one offline run (``sweeps.run_point``) with the comparison's
gains (``config/comparison/controllers.yaml``): the same gains in every column, nothing
retuned for a condition. ``CONDITIONS`` are the scenario overrides of the columns:

- ``1 ms`` and ``2 ms``: the control period, ideal sensors;
- ``5 % misses``: seeded deadline misses at 1 ms (``MISS_SEED``), ``2 ms, 5 % misses``;
- ``encoder``: positions quantized to ``ENCODER_RESOLUTION_RAD`` and the backward
  difference as the velocity: a 2^17-count (17-bit) encoder on the motor shaft of the
  PUMA 560's elbow, seen through its 53.7:1 gear (Corke and Armstrong-Helouvry 1994, as
  plant_sim/puma560.py has it), ``2 pi / (2^17 * 53.7)`` = 0.89 urad; the shoulder's
  107.8:1 gear would halve it, and the coarser of the two is used on both joints;
- ``noise``: Gaussian position noise of ``NOISE_STD_RAD`` (seeded), about a count of a
  19-bit absolute encoder on the joint (``2 pi / 2^19`` = 12 urad), with the smoothing
  differentiator as the velocity (``sensors.velocity: filtered``);
- ``delay T/2``: each effort takes effect half a period after its sample, at 1 ms.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path

from adaptive_joint_ctrl.core.controllers import law_types
from adaptive_joint_ctrl.output.run_files import markdown_table
from adaptive_joint_ctrl.tools import executors, sweeps

SWEEP = "leaderboard"
MISS_SEED = 3
ELBOW_GEAR_RATIO = 53.7063
ENCODER_COUNTS = 2 ** 17
ENCODER_RESOLUTION_RAD = 2.0 * math.pi / (ENCODER_COUNTS * ELBOW_GEAR_RATIO)
NOISE_STD_RAD = 1e-5
NOISE_SEED = 5
MISSES = {"timing.miss_rate": 0.05, "timing.miss_seed": MISS_SEED}
CONDITIONS: tuple[tuple[str, dict], ...] = (
    ("1 ms", {}),
    ("2 ms", {"timing.control_period_s": 0.002}),
    ("5 % misses", dict(MISSES)),
    ("2 ms, 5 % misses", {"timing.control_period_s": 0.002, **MISSES}),
    ("encoder", {"sensors.position_resolution_rad": ENCODER_RESOLUTION_RAD,
                 "sensors.velocity": "backward_difference"}),
    ("noise", {"sensors.noise_std_rad": NOISE_STD_RAD, "sensors.seed": NOISE_SEED,
               "sensors.velocity": "filtered"}),
    ("delay T/2", {"timing.effort_delay_s": 0.0005}),
)


def per_joint_laws(specs: Sequence[sweeps.ControllerSpec]) -> list[sweeps.ControllerSpec]:
    """The controllers of ``specs`` that are per-joint laws (``law_types()``)."""
    laws = law_types()
    return [s for s in specs if s.type in laws]


def points(scenarios: Sequence[str], duration_s: float | None = None
           ) -> list[sweeps.SweepPoint]:
    """One point per scenario and condition; the condition's index is the value."""
    out = []
    for scenario in scenarios:
        for k, (label, overrides) in enumerate(CONDITIONS):
            extra = dict(overrides)
            if duration_s is not None:
                extra["timing.duration_s"] = duration_s
            out.append(sweeps.SweepPoint(SWEEP, scenario, float(k), extra, label=label))
    return out


def run(scenarios: Sequence[str], specs: Sequence[sweeps.ControllerSpec], workers: int = 1,
        progress: Callable[[int, int], None] | None = None, duration_s: float | None = None,
        executor: executors.Executor | None = None) -> list[sweeps.CaseResult]:
    """Every per-joint law of ``specs`` on every point (on ``executor`` if given)."""
    return sweeps.run_points(points(scenarios, duration_s), per_joint_laws(specs), workers,
                             progress, executor)


def cell(case: sweeps.CaseResult | None) -> str:
    """``max|e| / rms e`` (mrad, worst joint), ``TV`` and ``max|tau|`` (N m, worst joint),
    ``!`` when a joint's commanded effort passed its PUMA 560 peak torque."""
    if case is None:
        return "-"
    if not case.stable:
        return f"div at {case.diverged_at_s:.3g} s"
    metrics = case.metrics.values()
    mark = "" if case.within_peak_torques() else " !"
    return (f"{case.max_error_rad * 1e3:.3g} / {case.rms_error_rad * 1e3:.3g} / "
            f"{max(m.effort_total_variation for m in metrics):.0f} / "
            f"{max(m.max_abs_effort for m in metrics):.0f}{mark}")


def _find(cases: Sequence[sweeps.CaseResult], scenario: str, law: str, label: str
          ) -> sweeps.CaseResult | None:
    return next((c for c in cases if c.point.scenario == scenario and c.controller == law
                 and c.point.label == label), None)


def table(cases: Sequence[sweeps.CaseResult], laws: Sequence[str]) -> str:
    """The leaderboard: rows scenario and law, columns the conditions."""
    mine = [c for c in cases if c.point.sweep == SWEEP]
    scenarios = list(dict.fromkeys(c.point.scenario for c in mine))
    labels = [label for label, _ in CONDITIONS]
    return markdown_table(["scenario", "law", *labels], [
        [scenario, law, *(cell(_find(mine, scenario, law, label)) for label in labels)]
        for scenario in scenarios for law in laws])


def winners(cases: Sequence[sweeps.CaseResult], laws: Sequence[str]) -> str:
    """Per condition, on how many scenarios each law has the smallest worst-joint max|e|
    (ties to each), of those where some law ran to the end."""
    mine = [c for c in cases if c.point.sweep == SWEEP]
    scenarios = list(dict.fromkeys(c.point.scenario for c in mine))
    labels = [label for label, _ in CONDITIONS]
    lines = ["| law | " + " | ".join(labels) + " |", "|" + "---|" * (len(labels) + 1)]
    counts = {law: [0] * len(labels) for law in laws}
    for k, label in enumerate(labels):
        for scenario in scenarios:
            errors = {law: case.max_error_rad for law in laws
                      if (case := _find(mine, scenario, law, label)) is not None}
            best = min(errors.values(), default=math.inf)
            for law, error in errors.items():
                if math.isfinite(best) and error == best:
                    counts[law][k] += 1
    for law in laws:
        lines.append(f"| {law} | " + " | ".join(str(n) for n in counts[law]) + " |")
    return "\n".join(lines)


def markdown(cases: Sequence[sweeps.CaseResult], laws: Sequence[str]) -> str:
    """The generated block: the legend, the table, and the count of best scenarios."""
    legend = ("Cells: max |e| / RMS e in mrad (the worst joint), effort total variation / "
              "max |effort| in N m (the worst joint); ` !`: a joint's commanded effort "
              "passed its PUMA 560 peak torque (186.4 / 89.4 N m); `div at`: diverged. "
              f"Encoder: {ENCODER_RESOLUTION_RAD:.3g} rad, backward-difference velocity; "
              f"noise: {NOISE_STD_RAD:g} rad (seed {NOISE_SEED}), filtered velocity; "
              f"misses: seed {MISS_SEED}.")
    return (legend + "\n\n" + table(cases, laws) + "\n\n"
            "Scenarios on which each law has the smallest max |e| of all per-joint laws:\n\n"
            + winners(cases, laws) + "\n")


def write(scenarios: Sequence[str], specs: Sequence[sweeps.ControllerSpec], out: Path,
          workers: int = 1, progress: Callable[[int, int], None] | None = None,
          duration_s: float | None = None, from_json: Path | None = None,
          executor: executors.Executor | None = None) -> str:
    """Run (or, ``from_json``, reload) the leaderboard; write ``leaderboard.json`` and
    ``leaderboard.md`` in ``out``; return the markdown."""
    out.mkdir(parents=True, exist_ok=True)
    if from_json is not None:
        rows = json.loads(from_json.read_text(encoding="utf-8"))
        cases = [sweeps.case_from_dict(row) for row in rows]
    else:
        cases = run(scenarios, specs, workers, progress, duration_s, executor)
    (out / "leaderboard.json").write_text(json.dumps([c.as_dict() for c in cases], indent=1),
                                          encoding="utf-8")
    text = markdown(cases, [s.name for s in per_joint_laws(specs)])
    (out / "leaderboard.md").write_text(text, encoding="utf-8")
    return text


def add_parser(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    """The ``leaderboard`` subcommand of adaptive-joint-compare."""
    board = sub.add_parser("leaderboard", parents=[common], help="every per-joint law on "
                           "every thesis scenario under seven conditions")
    board.add_argument("--reduced", action="store_true", help="sim1_p1, 1 s: the CI grid")
    board.add_argument("--from-json", type=Path, default=None,
                       help="redraw from a previous leaderboard.json")


def from_args(args: argparse.Namespace, specs: Sequence[sweeps.ControllerSpec],
              executor: executors.Executor | None,
              progress: Callable[[int, int], None] | None = None) -> tuple[str, str]:
    """Run the subcommand; return the generated block's name and text."""
    scenarios = ["sim1_p1"] if args.reduced else sweeps.thesis_scenarios()
    text = write(scenarios, specs, args.out, args.workers, progress,
                 1.0 if args.reduced else None, args.from_json, executor)
    return ("reduced-leaderboard" if args.reduced else "leaderboard"), text
