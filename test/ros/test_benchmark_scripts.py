"""The in-process benchmark script still runs against the nodes it drives (it calls their
callbacks directly, so a changed node would break it silently otherwise). It asserts
that it runs and prints its figures, never how fast anything is."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"


def test_node_overhead_runs_and_prints_every_figure(domain_id):
    proc = subprocess.run([sys.executable, str(BENCHMARKS / "node_overhead.py"), "--steps",
                           "300", "--repeats", "1"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = [line for line in proc.stdout.splitlines() if "the node adds" in line]
    assert len(lines) >= 2, proc.stdout
    assert lines[0].startswith("plant step, hot: plant_sim ")
    assert any("controller step, hot, python law" in line for line in lines)
