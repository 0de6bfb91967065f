"""Output files of one run: ``timeseries.csv``, ``metrics.json`` and ``figure.png``.

No rclpy here. The offline runner writes these from ``simulate``; the ROS bring-up and the
bag analyzer rebuild a ``SimulationResult`` from topics and write the same files, so that
runs can be compared file against file.

``timeseries.csv``
    One row per control step ``k`` (``t = k * period``). Column ``t`` (s), then for each
    joint, in model order, the block::

        <joint>.theta_r         reference angle, rad
        <joint>.theta           measured angle, rad
        <joint>.e               tracking error theta_r - theta, rad
        <joint>.effort          commanded effort (after the law's own limit), N m
        <joint>.k_i             K_i, N m
        <joint>.k_p             K_p, N m/rad
        <joint>.k_d             K_d, N m s/rad
        <joint>.k_f             K_f, N m s^2/rad
        <joint>.r               auxiliary signal r = p2 e + p3 edot
        <joint>.applied_effort  actuator torque after the plant's limit, N m
        <joint>.thetadot_r      reference velocity, rad/s
        <joint>.thetadot        measured velocity, rad/s
        <joint>.external_torque disturbance torque, N m

    Values are written with ``repr`` (shortest round-trip form), so reading the file back
    gives bit-identical floats.

``metrics.json``
    ``{"scenario": str, "joints": {"<joint>": {"max_abs_error_rad", "rms_error_rad",
    "max_abs_effort", "effort_total_variation", "final_abs_error_rad", "settling_time_s",
    "settle_tolerance_rad", "effort_samples_missing"}}, "diverged_at_s": float or null,
    "lost_tracking_at_s": float or null, "tracking_loss_rad": float,
    "event_times": [[t_s, label], ...], "n_steps": int, "duration_s": float}``.
    ``lost_tracking_at_s`` is the first step's time at which ``|e|`` exceeded
    ``tracking_loss_rad`` (the scenario's key) on any joint: the run lost its path. The two
    effort figures are over the samples present; ``effort_samples_missing`` counts the
    steps without one (a realtime run's unanswered steps). Non-finite numbers are written
    as ``null`` (JSON has no NaN).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from adaptive_joint_ctrl.core.metrics import DEFAULT_TRACKING_LOSS_RAD, lost_tracking_at
from adaptive_joint_ctrl.core.simulation import SimulationResult
from adaptive_joint_ctrl.output.files import replaced_atomically, write_text_atomically

TIMESERIES_FILE = "timeseries.csv"
METRICS_FILE = "metrics.json"
FIGURE_FILE = "figure.png"

# Per-joint columns in file order: (column suffix, SimulationResult attribute or None
# for the derived error).
JOINT_COLUMNS: tuple[tuple[str, str | None], ...] = (
    ("theta_r", "theta_r"),
    ("theta", "theta"),
    ("e", None),
    ("effort", "effort"),
    ("k_i", "k_i"),
    ("k_p", "k_p"),
    ("k_d", "k_d"),
    ("k_f", "k_f"),
    ("r", "r"),
    ("applied_effort", "applied_effort"),
    ("thetadot_r", "thetadot_r"),
    ("thetadot", "thetadot"),
    ("external_torque", "external_torque"),
)

METRIC_KEYS = ("max_abs_error_rad", "rms_error_rad", "max_abs_effort",
               "effort_total_variation", "final_abs_error_rad", "settling_time_s",
               "settle_tolerance_rad", "effort_samples_missing")


def timeseries_header(joint_names: tuple[str, ...] | list[str]) -> list[str]:
    """Column names of ``timeseries.csv`` for these joints, in file order."""
    return ["t"] + [f"{joint}.{suffix}" for joint in joint_names for suffix, _ in JOINT_COLUMNS]


def _joint_arrays(result: SimulationResult) -> list[np.ndarray]:
    """The per-joint arrays, shape (N, n) each, in ``JOINT_COLUMNS`` order."""
    return [result.error if attr is None else getattr(result, attr)
            for _, attr in JOINT_COLUMNS]


def write_timeseries_csv(result: SimulationResult, path: Path) -> Path:
    """Write ``result`` as ``timeseries.csv`` (see the module docstring) and return the path."""
    path = Path(path)
    arrays = _joint_arrays(result)
    n_joints = len(result.joint_names)
    with replaced_atomically(path) as temporary, open(temporary, "w", newline="",
                                                       encoding="utf-8") as stream:
        writer = csv.writer(stream)
        writer.writerow(timeseries_header(result.joint_names))
        for k in range(len(result.t)):
            row = [repr(float(result.t[k]))]
            for j in range(n_joints):
                row.extend(repr(float(a[k, j])) for a in arrays)
            writer.writerow(row)
    return path


def read_timeseries_csv(path: Path, scenario: str = "",
                        event_times: list[tuple[float, str]] | None = None,
                        diverged_at_s: float | None = None) -> SimulationResult:
    """Read a ``timeseries.csv`` back into a ``SimulationResult``.

    Parameters
    ----------
    path : Path
        The CSV file.
    scenario, event_times, diverged_at_s
        What the CSV does not hold; ``read_run_outputs`` takes them from ``metrics.json``.

    Raises
    ------
    ValueError
        When the header is not a ``t`` column followed by whole joint blocks.
    """
    with open(path, newline="", encoding="utf-8") as stream:
        reader = csv.reader(stream)
        header = next(reader)
        rows = [[float(v) for v in row] for row in reader if row]
    joint_names = _joints_from_header(header)
    table = np.array(rows, dtype=float).reshape(len(rows), len(header))
    block = len(JOINT_COLUMNS)
    fields: dict[str, np.ndarray] = {}
    for index, (_, attr) in enumerate(JOINT_COLUMNS):
        if attr is not None:
            cols = [1 + j * block + index for j in range(len(joint_names))]
            fields[attr] = table[:, cols]
    return SimulationResult(scenario=scenario, joint_names=tuple(joint_names), t=table[:, 0],
                            event_times=list(event_times or []), diverged_at_s=diverged_at_s,
                            **fields)


def _joints_from_header(header: list[str]) -> list[str]:
    block = len(JOINT_COLUMNS)
    if not header or header[0] != "t" or (len(header) - 1) % block != 0:
        raise ValueError(f"not a timeseries.csv header: {header[:4]}...")
    joints = [header[1 + j * block].rsplit(".", 1)[0] for j in range((len(header) - 1) // block)]
    if header != timeseries_header(joints):
        raise ValueError("timeseries.csv columns are not in the documented order")
    return joints


def _finite_or_none(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def metrics_dict(result: SimulationResult, settle_tolerance_rad: float | None = None,
                 tracking_loss_rad: float = DEFAULT_TRACKING_LOSS_RAD) -> dict[str, Any]:
    """The content of ``metrics.json`` for ``result`` (see the module docstring)."""
    per_joint = result.metrics(settle_tolerance_rad)
    period = float(result.t[1] - result.t[0]) if len(result.t) > 1 else 0.0
    return {
        "scenario": result.scenario,
        "engine": result.engine,
        "joints": {name: {k: _finite_or_none(v) for k, v in m.as_dict().items()}
                   for name, m in per_joint.items()},
        "diverged_at_s": result.diverged_at_s,
        "lost_tracking_at_s": (lost_tracking_at(result.t, result.error, tracking_loss_rad)
                               if len(result.t) else None),
        "tracking_loss_rad": float(tracking_loss_rad),
        "event_times": [[float(t), label] for t, label in result.event_times],
        "n_steps": int(len(result.t)),
        "duration_s": float(len(result.t) * period),
    }


def write_metrics_json(result: SimulationResult, path: Path,
                       settle_tolerance_rad: float | None = None,
                       tracking_loss_rad: float = DEFAULT_TRACKING_LOSS_RAD) -> Path:
    """Write ``metrics.json`` for ``result`` and return the path."""
    text = json.dumps(metrics_dict(result, settle_tolerance_rad, tracking_loss_rad), indent=2,
                      allow_nan=False)
    return write_text_atomically(path, text + "\n")


def write_run_outputs(result: SimulationResult, out_dir: Path,
                      settle_tolerance_rad: float | None = None,
                      tracking_loss_rad: float = DEFAULT_TRACKING_LOSS_RAD
                      ) -> dict[str, Path]:
    """Write ``timeseries.csv``, ``metrics.json`` and ``figure.png`` into ``out_dir``.

    Parameters
    ----------
    result : SimulationResult
        The run, from ``simulate`` or rebuilt from topics.
    out_dir : Path
        Created if missing; existing files are overwritten.
    settle_tolerance_rad : float, optional
        Band for the settling time, rad; the metrics module's default when None.
    tracking_loss_rad : float
        The scenario's bound on ``|e|`` past which the run lost its path, rad.

    Returns
    -------
    dict of str to Path
        ``{"timeseries": ..., "metrics": ..., "figure": ...}``.

    Raises
    ------
    OSError
        A file could not be written (a full disk, a file-size limit, no permission): each
        file is written through a temporary one and renamed, so that the files already
        there stay whole.
    """
    from adaptive_joint_ctrl.output.plotting import plot_run  # matplotlib only when needed

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {
        "timeseries": write_timeseries_csv(result, out_dir / TIMESERIES_FILE),
        "metrics": write_metrics_json(result, out_dir / METRICS_FILE, settle_tolerance_rad,
                                      tracking_loss_rad),
    }
    title = result.scenario
    if result.diverged_at_s is not None:
        title += f" (diverged at {result.diverged_at_s:.3f} s)"
    paths["figure"] = plot_run(result, out_dir / FIGURE_FILE, title=title)
    return paths


def read_metrics_json(path: Path) -> dict[str, Any]:
    """Read a ``metrics.json``."""
    with open(path, encoding="utf-8") as stream:
        return json.load(stream)


def read_run_outputs(out_dir: Path) -> tuple[SimulationResult, dict[str, Any]]:
    """Read a run directory back: the result (with events and divergence) and its metrics."""
    out_dir = Path(out_dir)
    metrics = read_metrics_json(out_dir / METRICS_FILE)
    events = [(float(t), str(label)) for t, label in metrics.get("event_times", [])]
    result = read_timeseries_csv(out_dir / TIMESERIES_FILE, metrics.get("scenario", ""),
                                 events, metrics.get("diverged_at_s"))
    return result, metrics


def format_value(value: float | None, scale: float = 1.0, digits: int = 4) -> str:
    if value is None or not math.isfinite(value):
        return "-"
    return f"{value * scale:.{digits}g}"


def markdown_table(columns: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A Markdown table: the header ``columns``, then one line per row of cells."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def metrics_table(rows: Sequence[dict[str, Any]]) -> str:
    """A Markdown table of ``metrics.json`` contents, one line per scenario and joint."""
    lines = ["| scenario | joint | max abs e [mrad] | rms e [mrad] | final abs e [rad] | "
             "max abs effort [N m] | effort TV [N m] | effort samples missing | "
             "settling [s] | diverged at [s] |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for metrics in rows:
        for joint, m in metrics["joints"].items():
            cells = (format_value(m["max_abs_error_rad"], 1e3),
                     format_value(m["rms_error_rad"], 1e3),
                     format_value(m["final_abs_error_rad"], 1.0, 3),
                     format_value(m["max_abs_effort"]), format_value(m["effort_total_variation"]),
                     str(m.get("effort_samples_missing", 0)),
                     format_value(m["settling_time_s"]), format_value(metrics["diverged_at_s"]))
            lines.append(f"| {metrics['scenario']} | {joint} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
