"""The benchmark scripts still run: the in-process one against the nodes it drives (it
calls their callbacks directly, so a changed node would break it silently otherwise), and
the bare transport's processes. They assert that the scripts run and print their figures,
never how fast anything is."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from rclpy.node import Node

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))
import performance_tables  # noqa: E402
from joint_scaling import arm_summary, joint_figures, joints_closing_lines, joints_table  # noqa: E402
from loop_runs import alone, bare_limit  # noqa: E402
from ros_bare_transport import BarePlant, PlainEffortBuffer  # noqa: E402
from ros_lockstep_benchmark import composed_lockstep_rounds  # noqa: E402

from adaptive_joint_ctrl.tools.compare_cli import replace_generated_block  # noqa: E402


def test_node_overhead_runs_and_prints_every_figure(domain_id):
    proc = subprocess.run([sys.executable, str(BENCHMARKS / "node_overhead.py"), "--steps",
                           "300", "--repeats", "1"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = [line for line in proc.stdout.splitlines() if "the node adds" in line]
    assert len(lines) >= 2, proc.stdout
    assert lines[0].startswith("plant step, hot: plant_sim ")
    assert any(line.startswith("controller step, hot: joint_controller ") for line in lines)


def test_garbage_floor_runs_and_prints_both_figures(domain_id):
    proc = subprocess.run([sys.executable, str(BENCHMARKS / "garbage_floor.py"), "--rounds",
                           "1", "--rate", "500", "--seconds", "1"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    medians = [line for line in proc.stdout.splitlines() if line.startswith("median ")]
    assert [line.split()[1] for line in medians] == ["mode=empty", "mode=reader"], proc.stdout
    assert all("fills_one_core_at_msgs_per_s=" in line for line in medians)


def test_the_bare_plant_steps_on_answers_to_its_current_step_only(context):
    """A repeated answer to a resent state (the bare transport resends as plant_sim does)
    must not count for the next step."""
    plant = BarePlant(Node("bare_plant", context=context), ["shoulder", "elbow"], 1_000_000)
    answered: set[str] = set()
    buffer = PlainEffortBuffer("shoulder")

    def answer(joint: str, step: int) -> None:
        plant.lockstep_effort(joint, buffer.effort(step * 1_000_000, 0.0), answered, 10)

    answer("shoulder", 0)
    answer("shoulder", 0)
    assert plant.step == 0
    answer("elbow", 0)
    assert plant.step == 1
    answer("shoulder", 0)  # late repeat of step 0
    answer("elbow", 1)
    assert plant.step == 1 and answered == {"elbow"}


@pytest.mark.parametrize("serialized", [False, True])
@pytest.mark.parametrize("composed", [False, True])
def test_the_bare_transport_runs_and_prints_its_figures(composed, serialized, domain_id):
    figures = bare_limit(200, ["shoulder", "elbow"], composed=composed, serialized=serialized)
    assert figures["steps_per_wall_s"] > 0.0
    assert {"process_cpu_us_per_step", "state_resends"} <= set(figures)


@pytest.mark.parametrize("serialized", [False, True])
def test_the_realtime_bare_transport_counts_its_misses(serialized, domain_id):
    figures = bare_limit(200, ["shoulder", "elbow"], 0.001, composed=True,
                         serialized=serialized)
    assert 0.0 <= figures["deadline_miss_rate"] <= 1.0
    assert figures["latency_us_p50"] > 0.0


def test_the_composed_benchmark_prints_its_closing_line(domain_id):
    """One short round of arm_container against the in-process bare transport (sim1_p1:
    sim4_all's events need 3 s)."""
    line = composed_lockstep_rounds(1, 300, ["shoulder", "elbow"], "sim1_p1")
    assert re.fullmatch(r"composed lockstep sim1_p1: median \d+ steps/s = \d+\.\d\dx real "
                        r"time; ratio \d+\.\d\d of the in-process bare transport", line), line


def test_a_realtime_round_reads_every_figure_of_the_plants_closing_line(domain_id):
    """The parser follows the plant's closing line (a changed line broke the realtime part
    of the benchmark once, after its lockstep part had run for minutes)."""
    figures = alone("sim1_p3", 0.2, "realtime", composed=True)
    assert {"steps_per_wall_s", "process_cpu_us_per_step", "deadline_miss_rate",
            "latency_us_p50", "latency_us_p99", "latency_us_max"} <= set(figures), figures


def test_the_joints_part_prints_its_closing_lines_and_its_table(domain_id, tmp_path):
    """One short round of the joints part on one arm (sim1_p1, composed lockstep and
    realtime beside the serialized bare transport): its two closing lines and its table,
    written into a document's generated block, and its record (what ``--update-doc``
    writes), from which the page's renderer makes the same table."""
    figures = joint_figures("sim1_p1", 1, 300, 1, 0.2, [0], processes=False)
    lockstep, realtime = joints_closing_lines(figures)
    assert re.fullmatch(r"composed lockstep 2 joints: median \d+ steps/s = \d+\.\d\dx real "
                        r"time; ratio \d+\.\d\d of the serialized bare transport",
                        lockstep), lockstep
    assert re.fullmatch(r"composed realtime 2 joints at 1 kHz: median miss rate not run "
                        r"\(SCHED_FIFO\), \d\.\d{4} \(default\)", realtime), realtime
    table = joints_table([figures], "the command", ("1.0", "2.0"))
    doc = replace_generated_block("a\n<!-- BEGIN GENERATED joints -->\nold\n"
                                  "<!-- END GENERATED joints -->\nb\n", "joints", table)
    assert "`the command`" in doc and "| 2 | `sim1_p1` |" in doc and "old" not in doc
    page = tmp_path / "performance.md"
    page.write_text("<!-- BEGIN GENERATED joints -->\n<!-- END GENERATED joints -->\n")
    path = performance_tables.write_record(
        "joints", "the command", performance_tables.run_started(),
        {"arms": [arm_summary(figures)]}, results=tmp_path, doc=page)
    assert performance_tables.load_record("joints", tmp_path)["command"] == "the command"
    rows = "\n".join(table.splitlines()[2:])  # the table without its command's line
    assert path.parent == tmp_path and rows in page.read_text()
