"""docs/performance.md is rendered from data: every generated block is what
``benchmarks/performance_tables.py`` makes of the committed records in
``benchmarks/results/`` (so a hand edit, or a record changed without re-rendering, fails
here), each record names the command that measured its figures, and the prose around
the blocks and the reference pages carry no measured figures of their own."""

from __future__ import annotations

import json
import re
import shutil
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
import performance_tables as tables  # noqa: E402

DOC = REPO / "docs" / "performance.md"
# A measured figure in prose: a number with a unit of time per step, a throughput, a
# share or a speed-up (settings such as "20 ms" or "SCHED_FIFO 50" are not figures).
FIGURE = re.compile(r"\d\s*(us|µs|steps/s|steps per (wall )?second|%|x real time)(?!\w)")
REFERENCE_PAGES = ("docs/deployment.md", "docs/ros_interface.md")


def block_text(text: str, name: str) -> str:
    begin, end = f"<!-- BEGIN GENERATED {name} -->\n", f"\n<!-- END GENERATED {name} -->"
    return text[text.index(begin) + len(begin):text.index(end)]


def prose(text: str) -> str:
    """``text`` without its generated blocks and code fences."""
    text = re.sub(r"<!-- BEGIN GENERATED ([\w-]+) -->.*?<!-- END GENERATED \1 -->", "",
                  text, flags=re.S)
    return re.sub(r"```.*?```", "", text, flags=re.S)


def test_every_generated_block_is_rendered_from_the_committed_records():
    text = DOC.read_text(encoding="utf-8")
    names = tables.blocks_in(text)
    assert names, "docs/performance.md has no generated block"
    for name in names:
        assert block_text(text, name) == tables.render_block(name), (
            f"block {name} differs from benchmarks/results: run "
            "benchmarks/performance_tables.py (or the benchmark with --update-doc)")
    assert tables.render_doc(text) == text


def test_every_renderer_has_its_block_and_every_record_a_reader():
    names = set(tables.blocks_in(DOC.read_text(encoding="utf-8")))
    assert names == set(tables.BLOCKS)
    read = {part for _render, parts in tables.BLOCKS.values() for part in parts}
    assert set(tables.record_parts()) == read


@pytest.mark.parametrize("part", tables.record_parts())
def test_each_record_names_its_command_date_and_machine(part):
    record = tables.load_record(part)
    assert record["part"] == part
    assert isinstance(record["command"], str) and record["command"].strip()
    assert re.match(r"2\d{3}-\d\d-\d\d", record["date"]), record["date"]
    assert record["cores"] >= 1
    assert record["source"] == "measured" or "docs/" in record["source"], (
        "a transcribed record names the page and commit that stated its figures")
    if record["source"] == "measured":
        assert {"start", "end"} <= set(record["load_average"])
    assert "figures" in record
    for choice in record["figures"].get("choices", []):
        assert choice["command"].strip() and choice["date"] and choice["stated_in"], choice
    for item in record.get("observations", []):
        assert item["figure"].strip() and "value" in item, item


def test_a_stale_record_or_a_hand_edit_fails(tmp_path):
    """The check above can fail: a figure changed in a record changes its block."""
    results = tmp_path / "results"
    shutil.copytree(tables.RESULTS, results)
    text = DOC.read_text(encoding="utf-8")
    assert tables.render_doc(text, results) == text
    record = json.loads((results / "lockstep.json").read_text())
    record["figures"]["bringup_steps_per_s"]["median"] = 1
    (results / "lockstep.json").write_text(json.dumps(record))
    assert tables.render_doc(text, results) != text
    edited = text.replace("| the bring-up (+ collector), same rounds | median 1305",
                          "| the bring-up (+ collector), same rounds | median 1306")
    assert edited != text and tables.render_doc(edited) == text


def test_a_measured_record_renders_its_block(tmp_path):
    """What a benchmark's --update-doc does: the record written, the block re-rendered."""
    doc = tmp_path / "performance.md"
    doc.write_text("a\n<!-- BEGIN GENERATED node-overhead -->\nold\n"
                   "<!-- END GENERATED node-overhead -->\nb\n", encoding="utf-8")
    figures = {"calls_per_repeat": 10, "repeats": 1, "steps": [
        {"label": "plant step, hot: plant_sim", "node_us": 55.84, "bare_us": 53.01,
         "serialized_us": 23.3}]}
    path = tables.write_record("node_overhead", "benchmarks/node_overhead.py --update-doc",
                               tables.run_started(), figures, results=tmp_path, doc=doc)
    record = json.loads(path.read_text())
    assert record["command"] == "benchmarks/node_overhead.py --update-doc"
    assert {"start", "end"} <= set(record["load_average"])
    text = doc.read_text()
    assert "old" not in text
    assert "| plant step, hot: plant_sim | 55.8 | 53.0 | 23.3 | 2.8 | 32.5 |" in text
    assert block_text(text, "node-overhead") == tables.render_block("node-overhead", tmp_path)


def test_the_prose_holds_no_figure_of_its_own():
    found = FIGURE.findall(prose(DOC.read_text(encoding="utf-8")))
    assert not found, f"figures in the prose of docs/performance.md: {found}"


@pytest.mark.parametrize("page", REFERENCE_PAGES)
def test_the_reference_pages_hold_no_measurements(page):
    lines = [line for line in prose((REPO / page).read_text(encoding="utf-8")).splitlines()
             if re.search(r"\d\s*(us|µs|steps/s|x real time)(?!\w)", line)]
    assert not lines, f"{page} carries measured figures (docs/performance.md holds them)"
