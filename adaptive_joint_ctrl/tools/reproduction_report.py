"""Regenerate the numbers and figures of ``docs/reproduction.md``.

No rclpy here. Every table of the document sits between ``<!-- BEGIN generated: NAME -->``
and ``<!-- END generated: NAME -->`` markers; this script recomputes them and rewrites
only those blocks, and writes the figures ``docs/figures/repro_*.png``. The prose around
the blocks is written by hand from these numbers. Usage::

    .venv/bin/python -m adaptive_joint_ctrl.tools.reproduction_report            # rewrite
    .venv/bin/python -m adaptive_joint_ctrl.tools.reproduction_report --check    # compare

It takes about two minutes on one core (the 0.05 ms runs dominate).

The stability diagnostic ``lambda dt`` is explained in the document: the law's
proportional terms act on ``edot`` as a velocity gain
``K_v = K_d + m_hat p3 (2 k0 |r| + f3' a_r^2)`` (``f3' = f3`` for a constant shaping, ``2 k
|r|`` for ``k |r|``; the integral terms' own-sample increments are of order ``dt`` and left
out), and with the torque held over a period the velocity error of the arm maps as
``(I - dt M^-1 K_v)``, so the sampled loop is unstable once
``lambda_max(M^-1 K_v) dt > 2``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import re
import shlex
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from adaptive_joint_ctrl.core.law import (
    AdaptiveJointLaw,
    AdaptiveLawConfig,
    inertia_estimate_from_params,
)
from adaptive_joint_ctrl.core.scenario import Scenario, list_scenarios, load_scenario
from adaptive_joint_ctrl.core.simulation import SimulationResult, simulate
from adaptive_joint_ctrl.output.plotting import plot_overlay, plot_run, plot_series
from adaptive_joint_ctrl.tools.sim_cli import load_with_overrides
from plant_sim.models import DEFAULT_MODEL

REPO = Path(__file__).resolve().parents[2]
DOC = REPO / "docs" / "reproduction.md"
FIGURES = REPO / "docs" / "figures"
CMD = ".venv/bin/python -m adaptive_joint_ctrl.tools.reproduction_report"

# Peak joint torques of the PUMA 560's joints 2 and 3 (N m), for the effort-limit variants.
PUMA_PEAK_TORQUE_N_M = {"shoulder": 186.4, "elbow": 89.4}
SWEEP_PERIODS_S = (0.00025, 0.0005, 0.001, 0.002, 0.005)
P05_PERIODS_S = (0.001, 0.0005, 0.00025, 0.0001, 0.00005, 0.000025)
P05_SWEEP_DURATION_S = 1.0  # the motion and its settling; every runaway starts before 0.1 s
RULES = ("euler_backward", "euler_forward", "trapezoidal")
SUBSTEP_CHECK = ("sim1_p1", "sim1_p3", "sim3_drop", "sim4_all")
# The torque pulse that shows how close to its edge figure 5.1 runs at 1 ms, N m.
MICRO_TORQUE_N_M = 1e-6


@dataclasses.dataclass
class Case:
    """One run: its label, the overrides that made it, the scenario and its result."""

    label: str
    overrides: dict[str, Any]
    scenario: Scenario
    result: SimulationResult

    @property
    def margin(self) -> np.ndarray:
        """``lambda_max(M^-1 K_v) dt`` per step, shape (N,)."""
        return sampled_data_margin(self.scenario, self.result)


def run_case(name: str, overrides: Mapping[str, Any] | None = None,
             label: str | None = None) -> Case:
    """Simulate ``name`` with dotted ``overrides``."""
    overrides = dict(overrides or {})
    scenario = load_with_overrides(name, overrides)
    return Case(label or name, overrides, scenario, simulate(scenario))


def _law_configs(scenario: Scenario) -> list[AdaptiveLawConfig]:
    controller = scenario.build_controller()
    laws = getattr(controller, "laws", [])
    if not laws or not all(isinstance(law, AdaptiveJointLaw) for law in laws):
        raise ValueError(f"{scenario.name}: the margin is defined for the thesis law only")
    return [law.config for law in laws]


def velocity_gain(config: AdaptiveLawConfig, r: float, k_d: float, acc_ref: float,
                  inertia: float) -> float:
    """``d tau / d edot`` of the law at one sample (see the module docstring), N m s/rad."""
    gain = k_d
    if config.accelerator_ki:
        gain += inertia * config.p3 * 2.0 * config.k0 * abs(r)
    if config.accelerator_kf:
        f3 = config.f3
        slope = f3.value if f3.kind == "constant" else 2.0 * f3.value * abs(r)
        gain += inertia * config.p3 * slope * acc_ref * acc_ref
    return gain


def sampled_data_margin(scenario: Scenario, result: SimulationResult) -> np.ndarray:
    """``lambda_max(M(q_k)^-1 diag(K_v,k)) dt`` at every step of ``result``, shape (N,)."""
    configs = _law_configs(scenario)
    names = scenario.joint_names
    estimates = [inertia_estimate_from_params(scenario.controller_params[n].get(
        "inertia_estimate")) for n in names]
    schedule = scenario.schedule()
    dt = scenario.timing.control_period_s
    out = np.zeros(len(result.t))
    for k, t in enumerate(result.t):
        q = tuple(result.theta[k])
        previous = result.theta[max(k - 1, 0)]
        gains = []
        for j, config in enumerate(configs):
            est = estimates[j]
            inertia = 1.0 if est is None else est(
                float(previous[names.index(est.coupled_joint)]) if est.coupled_joint else 0.0)
            acc = scenario.references[j].sample(float(t)).acceleration
            gains.append(velocity_gain(config, float(result.r[k, j]),
                                       float(result.k_d[k, j]), acc, inertia))
        mass = np.array(scenario.model.mass_matrix(q, schedule.conditions_at(float(t))))
        eigen = np.linalg.eigvals(np.linalg.solve(mass, np.diag(gains)))
        out[k] = float(np.max(eigen.real)) * dt
    return out


# ---------------------------------------------------------------- formatting helpers


def _g(value: float | None, digits: int = 3) -> str:
    if value is None or not math.isfinite(value):
        return "-"
    return f"{value:.{digits}g}"


def _mrad(value: float | None) -> str:
    return _g(None if value is None else value * 1e3)


def sign_changes(values: np.ndarray) -> int:
    """How often ``values`` changes sign (exact zeros skipped)."""
    signs = np.sign(values[values != 0.0])
    return int(np.count_nonzero(np.diff(signs)))


def _status(case: Case) -> str:
    diverged = case.result.diverged_at_s
    return "stable" if diverged is None else f"**diverges at {diverged:.3g} s**"


def _overrides_text(overrides: Mapping[str, Any]) -> str:
    if not overrides:
        return ""
    return " ".join(f"`--set {k}={v}`" for k, v in overrides.items())


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def _margin_cells(case: Case) -> tuple[str, str]:
    """Peak ``lambda dt`` and where it is above 2.

    A stable run gives its peak and the total time above 2; a diverged run gives "runaway"
    and the start of the excursion above 2 that ends in the runaway.
    """
    margin = case.margin
    above = margin > 2.0
    dt = case.scenario.timing.control_period_s
    if case.result.diverged_at_s is None:
        time_above = float(np.count_nonzero(above)) * dt
        return _g(float(np.max(margin))), ("never" if time_above == 0.0
                                           else f"{_g(time_above, 2)} s in all")
    if not above.any():
        return "runaway", "never"
    below = np.flatnonzero(~above)
    start = int(below[-1]) + 1 if below.size else 0
    if start >= len(margin):
        return "runaway", "never"
    return "runaway", f"from {_g(float(case.result.t[start]))} s on"


def metrics_table(cases: Sequence[Case], with_margin: bool = True) -> str:
    """Per scenario and joint: errors, effort, smoothness, settling and the stability margin."""
    header = ["run", "joint", "max abs e [mrad]", "rms e [mrad]", "final abs e [rad]",
              "max abs tau [N m]", "tau TV [N m]", "sign changes of e", "settling [s]",
              "status"]
    if with_margin:
        header += ["peak lambda dt", "lambda dt > 2"]
    rows = []
    for case in cases:
        metrics = case.result.metrics()
        margin = _margin_cells(case) if with_margin else ()
        for j, (joint, m) in enumerate(metrics.items()):
            row = [case.label if j == 0 else "", joint, _mrad(m.max_abs_error_rad),
                   _mrad(m.rms_error_rad), _g(m.final_abs_error_rad, 2),
                   _g(m.max_abs_effort, 4), _g(m.effort_total_variation, 4),
                   str(sign_changes(case.result.error[:, j])), _g(m.settling_time_s),
                   _status(case) if j == 0 else ""]
            if with_margin:
                row += list(margin) if j == 0 else ["", ""]
            rows.append(row)
    return _table(header, rows)


# ---------------------------------------------------------------- the sections


def scenario_cases() -> list[Case]:
    """Every scenario of the thesis's plant (the six-joint arm's are in docs/comparison.md)."""
    return [run_case(name) for name in list_scenarios()
            if load_scenario(name).model_kind == DEFAULT_MODEL]


def accelerator_block(by_name: Mapping[str, Case]) -> str:
    rows = []
    for period in ("p1", "p3"):
        on, off = by_name[f"sim1_{period}"], by_name[f"sim2_{period}"]
        m_on, m_off = on.result.metrics(), off.result.metrics()
        for j, joint in enumerate(on.result.joint_names):
            rows.append([
                period.replace("p", "p = ") + " s", joint,
                _g(m_on[joint].effort_total_variation / m_off[joint].effort_total_variation),
                _g(m_off[joint].max_abs_error_rad / m_on[joint].max_abs_error_rad),
                f"{sign_changes(on.result.error[:, j])} / {sign_changes(off.result.error[:, j])}",
                f"{_g(m_on[joint].max_abs_effort, 4)} / {_g(m_off[joint].max_abs_effort, 4)}"])
    return _table(["motion", "joint", "tau TV, sim1 / sim2", "max abs e, sim2 / sim1",
                   "sign changes of e, sim1 / sim2", "max abs tau [N m], sim1 / sim2"], rows)


def inertia_block(by_name: Mapping[str, Case]) -> str:
    """Chapter 5: estimated against constant inertia, same period for both."""
    pairs = (("p = 1 s at 1 ms", by_name["sim1_p1"], by_name["ch5_est_p1"]),
             ("p = 3 s at 1 ms", by_name["sim1_p3"], by_name["ch5_est_p3"]),
             ("p = 0.5 s at 0.05 ms", by_name["ch5_const_p05_dt50us"],
              by_name["ch5_est_p05_dt50us"]))
    rows = []
    for label, const, est in pairs:
        m_c, m_e = const.result.metrics(), est.result.metrics()
        for joint in const.result.joint_names:
            rows.append([label, joint,
                         f"{_mrad(m_c[joint].max_abs_error_rad)} / "
                         f"{_mrad(m_e[joint].max_abs_error_rad)}",
                         f"{_mrad(m_c[joint].rms_error_rad)} / "
                         f"{_mrad(m_e[joint].rms_error_rad)}",
                         f"{_g(m_c[joint].max_abs_effort, 4)} / "
                         f"{_g(m_e[joint].max_abs_effort, 4)}"])
    return _table(["motion", "joint", "max abs e [mrad], constant / estimated",
                   "rms e [mrad], constant / estimated",
                   "max abs tau [N m], constant / estimated"], rows)


def period_cases(name: str, periods: Sequence[float], duration_s: float | None = None,
                 max_substep_s: float | None = None) -> list[Case]:
    """``name`` at each control period; with ``max_substep_s`` the RK4 substeps are set so
    that no substep is longer (and at least one), else the file's substeps are kept."""
    cases = []
    for period in periods:
        overrides: dict[str, Any] = {"timing.control_period_s": period}
        if duration_s is not None:
            overrides["timing.duration_s"] = duration_s
        if max_substep_s is not None:
            overrides["timing.plant_substeps"] = max(1, math.ceil(period / max_substep_s
                                                                  - 1e-9))
        cases.append(run_case(name, overrides, f"{name} @ {period * 1e3:g} ms"))
    return cases


def _rule_overrides(rule: str) -> dict[str, str]:
    return {f"controller.joints.{joint}.integration": rule for joint in ("shoulder", "elbow")}


def rule_cases() -> list[Case]:
    """ch5_est_p1, sim1_p1 and sim2_p1 under each integration rule; ch5_est_p1's edge under the
    default rule (a longer period, a micro-torque); and the default with each ``f3``
    raised by ``C3 dt``, which is what the backward rule's own-sample increment adds."""
    cases = []
    for period in (0.001, 0.0005):
        for rule in RULES:
            overrides = {"timing.control_period_s": period, **_rule_overrides(rule)}
            cases.append(run_case("ch5_est_p1", overrides,
                                  f"ch5_est_p1 @ {period * 1e3:g} ms, {rule}"))
    cases.append(run_case("ch5_est_p1", {"timing.control_period_s": 0.00105},
                          "ch5_est_p1 @ 1.05 ms, euler_forward"))
    pulse = [{"type": "constant_torque", "torques": {"elbow": MICRO_TORQUE_N_M},
              "t_start_s": 0.2, "t_end_s": 0.3}]
    cases.append(run_case("ch5_est_p1", {"disturbances": pulse},
                          f"ch5_est_p1 @ 1 ms, euler_forward, {MICRO_TORQUE_N_M:g} N m on "
                          "the elbow over 0.2-0.3 s"))
    scenario = load_scenario("ch5_est_p1")
    dt = scenario.timing.control_period_s
    retuned = {}
    for joint in scenario.joint_names:
        params = scenario.controller_params[joint]
        retuned[f"controller.joints.{joint}.f3.value"] = round(
            params["f3"]["value"] + params["c3"] * dt, 12)
    cases.append(run_case("ch5_est_p1", retuned,
                          "ch5_est_p1 @ 1 ms, euler_forward, f3 raised by C3 dt"))
    for rule in RULES:
        cases.append(run_case("sim1_p1", _rule_overrides(rule), f"sim1_p1 @ 1 ms, {rule}"))
    for period, substeps in ((0.001, 4), (0.00005, 1)):
        for rule in RULES:
            overrides = {"timing.control_period_s": period, "timing.plant_substeps": substeps,
                         **_rule_overrides(rule)}
            cases.append(run_case("sim2_p1", overrides,
                                  f"sim2_p1 @ {period * 1e3:g} ms, {rule}"))
    return cases


def _limit_overrides(where: str) -> dict[str, float]:
    key = "plant.effort_limits.{}" if where == "plant" else "controller.joints.{}.effort_limit"
    return {key.format(joint): value for joint, value in PUMA_PEAK_TORQUE_N_M.items()}


def limit_cases() -> list[Case]:
    law = _limit_overrides("law")
    no_kf = {"controller.joints.shoulder.accelerator_kf": False,
             "controller.joints.elbow.accelerator_kf": False}
    return [
        run_case("sim1_p1", law, "sim1_p1 @ 1 ms, law limit at PUMA peaks"),
        run_case("sim1_p1", {**law, "timing.control_period_s": 0.002},
                 "sim1_p1 @ 2 ms, law limit at PUMA peaks"),
        run_case("ch5_const_p05", law, "ch5_const_p05 @ 1 ms, law limit at PUMA peaks"),
        run_case("ch5_const_p05", no_kf, "ch5_const_p05 @ 1 ms, without k3 r a_r"),
        run_case("ch5_est_p05", no_kf, "ch5_est_p05 @ 1 ms, without k3 r a_r"),
        run_case("sim1_p1", {**no_kf, "timing.control_period_s": 0.002},
                 "sim1_p1 @ 2 ms, without k3 r a_r"),
    ]


def substep_block() -> str:
    """RK4 with the scenario's substeps (and 2x) against 10x finer substeps."""
    rows = []
    variants = (("", {}), (" without Coulomb friction",
                           {"plant.params.v2": 0.0, "plant.params.v4": 0.0}))
    for name in SUBSTEP_CHECK:
        for suffix, extra in variants:
            if suffix and name != "sim1_p1":
                continue
            base = load_scenario(name).timing.plant_substeps
            runs = {n: run_case(name, {**extra, "timing.plant_substeps": n}).result
                    for n in (base, 2 * base, 10 * base)}
            fine = runs[10 * base].theta
            diff = {n: np.abs(runs[n].theta - fine) for n in (base, 2 * base)}
            worst = int(np.argmax(np.max(diff[base], axis=1)))
            motion = runs[base].t < load_scenario(name).references[0].period_s
            rows.append([name + suffix, str(base), _g(float(diff[base].max())),
                         _g(float(diff[2 * base].max())),
                         _g(float(diff[base].max() / max(diff[2 * base].max(), 1e-300))),
                         _g(float(runs[base].t[worst])),
                         _g(float(diff[base][motion].max()))])
    return _table(["scenario", "substeps n", "max abs dtheta, n vs 10n [rad]",
                   "2n vs 10n [rad]", "ratio (16 for 4th order)", "worst at t [s]",
                   "max during the motion [rad]"], rows)


def command_block(cases: Sequence[Case]) -> str:
    lines = ["Each row above, on its own:", "", "```sh"]
    for case in cases:
        name = case.scenario.name
        lines.append(f"adaptive-joint-sim {name} --out out/{_slug(case.label)} "
                     + " ".join(f"--set {_cli_setting(k, v)}"
                                for k, v in case.overrides.items()))
    lines.append("```")
    return "\n".join(line.rstrip() for line in lines)


def _cli_setting(key: str, value: Any) -> str:
    """``KEY=VALUE`` as ``--set`` reads it; a list or mapping in YAML flow style, quoted
    for the shell."""
    if isinstance(value, (list, dict)):
        flow = yaml.safe_dump(value, default_flow_style=True, width=10**6).strip()
        return shlex.quote(f"{key}={flow}")
    return f"{key}={value}"


def _slug(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", label).strip("_")


# ---------------------------------------------------------------- figures


def write_figures(by_name: Mapping[str, Case], extra: Mapping[str, Case],
                  sweep: Sequence[Case], limits: Sequence[Case], figures: Path) -> None:
    for name, case in by_name.items():
        title = f"{name}: {case.scenario.description.splitlines()[0]}"
        if case.result.diverged_at_s is not None:
            title = f"{name}: diverges at {case.result.diverged_at_s:.3g} s"
        plot_run(case.result, figures / f"repro_{name}.png", title=title[:110])
    for period in ("p1", "p3"):
        plot_overlay({"sim1 (accelerator on)": by_name[f"sim1_{period}"].result,
                      "sim2 (accelerator off)": by_name[f"sim2_{period}"].result},
                     figures / f"repro_accelerator_{period}.png",
                     title=f"Convergence accelerator, p = {period[1:]} s")
    plot_overlay({"constant inertia": by_name["ch5_const_p05_dt50us"].result,
                  "estimated inertia": by_name["ch5_est_p05_dt50us"].result},
                 figures / "repro_inertia_p05.png",
                 title="Chapter 5, p = 0.5 s at 0.05 ms: constant against estimated inertia")
    plot_overlay({c.label: c.result for c in sweep if c.result.diverged_at_s is None},
                 figures / "repro_period_sweep.png",
                 title="sim1_p1 at the control periods that stay stable")
    curves = {c.label: (c.result.t, c.margin) for c in (
        by_name["sim1_p1"], extra["sim1_p1@2ms"], by_name["ch5_est_p1"],
        by_name["ch5_est_p1_dt05ms"], by_name["ch5_const_p05"],
        by_name["ch5_const_p05_dt50us"])}
    labels = {"sim1_p1@2ms": "sim1_p1 @ 2 ms"}
    plot_series({labels.get(k, k): v for k, v in curves.items()},
                figures / "repro_margin.png", ylabel="lambda_max(M^-1 K_v) dt",
                threshold=2.0, title="Sampled-data margin: unstable above 2", ylim=(0.0, 4.0),
                xlim=(0.0, 1.0))
    plot_overlay({c.label: c.result for c in limits[:1]} | {"sim1_p1": by_name[
        "sim1_p1"].result}, figures / "repro_sim1_p1_effort_limit.png",
        title="sim1_p1 with the law clamped at the PUMA peak torques",
        quantities=("error", "effort"))


# ---------------------------------------------------------------- the document


def replace_block(text: str, name: str, content: str) -> str:
    """Replace the generated block ``name`` in ``text``; raise if its markers are missing."""
    pattern = re.compile(rf"(<!-- BEGIN generated: {re.escape(name)} -->\n).*?"
                         rf"(<!-- END generated: {re.escape(name)} -->)", re.S)
    if not pattern.search(text):
        raise KeyError(f"docs/reproduction.md has no generated block {name!r}")
    return pattern.sub(lambda m: m.group(1) + content.rstrip() + "\n" + m.group(2), text)


def build_blocks(figures: Path | None, progress: Callable[[str], None]) -> dict[str, str]:
    """Run everything and return the generated blocks by name (and write the figures)."""
    progress("scenario files")
    cases = scenario_cases()
    by_name = {c.scenario.name: c for c in cases}
    progress("control-period sweep of sim1_p1")
    sweep = period_cases("sim1_p1", SWEEP_PERIODS_S)
    extra = {"sim1_p1@2ms": sweep[3]}
    progress("p = 0.5 s sweeps")
    p05 = (period_cases("ch5_const_p05", P05_PERIODS_S, P05_SWEEP_DURATION_S, 0.00025)
           + period_cases("ch5_est_p05", P05_PERIODS_S, P05_SWEEP_DURATION_S, 0.00025))
    progress("integration rules")
    rules = rule_cases()
    progress("effort limits and reduced terms")
    limits = limit_cases()
    progress("RK4 substep check")
    substeps = substep_block()
    if figures is not None:
        progress("figures")
        write_figures(by_name, extra, sweep, limits, figures)
    return {
        "scenarios": metrics_table(cases),
        "accelerator": accelerator_block(by_name),
        "inertia": inertia_block(by_name),
        "period_sweep": metrics_table(sweep) + "\n\n" + command_block(sweep),
        "p05_sweep": metrics_table(p05) + "\n\n" + command_block(p05),
        "rules": metrics_table(rules) + "\n\n" + command_block(rules),
        "limits": metrics_table(limits, with_margin=False) + "\n\n" + command_block(limits),
        "substeps": substeps,
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--doc", type=Path, default=DOC, help="document to update")
    parser.add_argument("--figures", type=Path, default=FIGURES, help="figure directory")
    parser.add_argument("--check", action="store_true",
                        help="do not write; exit 1 when a generated block is out of date")
    args = parser.parse_args(argv)

    def progress(stage: str) -> None:
        print(f"reproduction_report: {stage}", file=sys.stderr, flush=True)

    blocks = build_blocks(None if args.check else args.figures, progress)
    old = args.doc.read_text(encoding="utf-8")
    new = old
    for name, content in blocks.items():
        new = replace_block(new, name, content)
    if args.check:
        if new != old:
            print(f"{args.doc}: generated blocks are out of date; run {CMD}", file=sys.stderr)
            return 1
        return 0
    args.doc.write_text(new, encoding="utf-8")
    print(f"updated {args.doc} and {args.figures}/repro_*.png", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
