"""The figures of docs/performance.md as data, and the page's tables rendered from them.

Each benchmark that the page reports writes its figures as one JSON record,
``benchmarks/results/<part>.json``: the command that measured them, the date, the
machine's cores, its load average at the start and the end, and the figures. Figures
measured in earlier sessions that no benchmark here re-runs are transcribed into records
once, with the date and command they were stated with (``source``: the commit of the
page that stated them). This module renders every generated block of the page from
those records, between ``<!-- BEGIN GENERATED name -->`` and
``<!-- END GENERATED name -->``:

    .venv/bin/python benchmarks/performance_tables.py           # rewrite the blocks
    .venv/bin/python benchmarks/performance_tables.py --check   # exit 1 if one differs

A benchmark run with ``--update-doc`` writes its record and re-renders the page
(``write_record``). Records are read with their numbers as ``Decimal``, so a transcribed
figure keeps the digits it was stated with; each table formats a measured one to the
precision of its column.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from collections.abc import Callable
from decimal import Decimal
from pathlib import Path
from typing import Any

from figure_text import header, median_of, number, observations, spread, stated, table

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
DOC = HERE.parent / "docs" / "performance.md"
BLOCK = re.compile(r"<!-- BEGIN GENERATED ([\w-]+) -->")

# The targets the figures are read against, shown beside them in the tables.
RATIO_TARGET = "0.8"
COMPOSED_REAL_TIME_TARGET = "3.0x"
COMPOSED_MISS_TARGET = "a median of 0.01, at most 2x the in-process bare transport's"


# -- records ------------------------------------------------------------------------


def run_started() -> dict[str, Any]:
    """What a record states about the start of a run: date, cores, load average."""
    return {"date": time.strftime("%Y-%m-%d", time.gmtime()), "cores": os.cpu_count(),
            "load_average": {"start": round(os.getloadavg()[0], 1)}}


def write_record(part: str, command: str, started: dict[str, Any], figures: dict[str, Any],
                 results: Path = RESULTS, doc: Path | None = DOC) -> Path:
    """Write the record ``part`` (the load average at the end taken now) and re-render
    the blocks of ``doc`` that read it; returns the record's path."""
    record = {"part": part, "command": command, "source": "measured", **started,
              "figures": figures}
    record["load_average"] = {**started["load_average"], "end": round(os.getloadavg()[0], 1)}
    results.mkdir(parents=True, exist_ok=True)
    path = results / f"{part}.json"
    path.write_text(json.dumps(record, indent=1) + "\n", encoding="utf-8")
    print(f"wrote {path}", flush=True)
    if doc is not None:
        text = doc.read_text(encoding="utf-8")
        doc.write_text(render_doc(text, results, only_reading=part), encoding="utf-8")
        print(f"updated the blocks of {doc} that read {part}", flush=True)
    return path


def command_line(script: str, argv: list[str] | None = None) -> str:
    """The command a record names: the script under benchmarks/ and its arguments."""
    return " ".join([f"benchmarks/{script}", *(sys.argv[1:] if argv is None else argv)])


def load_record(part: str, results: Path = RESULTS) -> dict[str, Any]:
    return json.loads((results / f"{part}.json").read_text(encoding="utf-8"),
                      parse_float=Decimal)


def record_parts(results: Path = RESULTS) -> list[str]:
    return sorted(path.stem for path in results.glob("*.json"))


# -- the blocks ---------------------------------------------------------------------


def lockstep_block(results: Path) -> list[str]:
    processes, composed = load_record("lockstep", results), load_record("composed", results)
    p, c = processes["figures"], composed["figures"]["lockstep"]
    rows = [
        [f"a process per node, {p['rounds']} A-B-A rounds",
         f"{spread(p['steps_per_s'], '.0f')} = "
         f"{median_of(p['steps_per_s']) / 1000:.2f}x real time",
         spread(p["bare_steps_per_s"], ".0f"),
         f"{spread(p['ratio'], '.2f')}; target {RATIO_TARGET}",
         spread(p["serialized_steps_per_s"], ".0f"), spread(p["serialized_ratio"], ".2f"),
         f"plant process {spread(p['plant_cpu_us'], '.0f')}, bare plant "
         f"{spread(p['bare_plant_cpu_us'], '.0f')}"],
        ["the bring-up (+ collector), same rounds", spread(p["bringup_steps_per_s"], ".0f"),
         "", "", "", "", ""],
        [f"composed (`arm_container`), {c['rounds']} rotated rounds",
         f"{spread(c['steps_per_s'], '.0f')} = {median_of(c['steps_per_s']) / 1000:.2f}x "
         f"real time; target {COMPOSED_REAL_TIME_TARGET}",
         f"in-process, {spread(c['bare_steps_per_s'], '.0f')}",
         f"{spread(c['ratio'], '.2f')}; target {RATIO_TARGET}",
         spread(c["serialized_steps_per_s"], ".0f"), spread(c["serialized_ratio"], ".2f"),
         f"container {spread(c['cpu_us'], '.0f')}, in-process bare "
         f"{spread(c['bare_cpu_us'], '.0f')}, serialized {spread(c['serialized_cpu_us'], '.0f')}"],
    ]
    lines = [*header([processes, composed]), "",
             f"Lockstep, `{p['scenario']}` at 1 ms, {p['steps']} steps a run (steps/s; 1000 is "
             "real time; CPU per step in us):", "",
             *table(["system", "steps/s", "its bare transport", "ratio (per round)",
                     "serialized bare", "ratio to it", "CPU per step"], rows), "",
             f"The closing line: `composed lockstep {c['scenario']}: median "
             f"{median_of(c['steps_per_s']):.0f} steps/s = "
             f"{median_of(c['steps_per_s']) / 1000:.2f}x real time; ratio "
             f"{median_of(c['ratio']):.2f} of the in-process bare transport`."]
    repeats = composed["figures"].get("repeats")
    if repeats:
        lines += ["", f"The composed rounds run again (`{repeats['command']}`):", "",
                  *table(["run", "x real time", "ratio to the in-process bare transport",
                          "ratio to the serialized one"],
                         [[str(k + 1), number(run["real_time"], ".2f"),
                           number(run["ratio"], ".2f"), number(run["serialized_ratio"], ".2f")]
                          for k, run in enumerate(repeats["runs"])]), "",
                  f"The in-process bare transport over all {repeats['rounds']} rounds of those "
                  f"runs: {spread(repeats['bare_steps_per_s'], '.0f')} steps/s."]
    return lines


def _miss(row: dict[str, Any] | None, latency: bool = True) -> str:
    if not row:
        return "-"
    text = spread(row["deadline_miss_rate"], ".2g")
    if latency and "latency_us_p50" in row:
        text += (f", p50/p99 {number(row['latency_us_p50'], '.0f')}/"
                 f"{number(row['latency_us_p99'], '.0f')} us")
    return text


def realtime_block(results: Path) -> list[str]:
    processes, composed = load_record("realtime", results), load_record("composed", results)
    p, c = processes["figures"], composed["figures"]["realtime"]
    priority = str(p["priority"])
    schedulers = ["0", priority] if priority != "0" else ["0"]
    columns = ["system", "default scheduler", f"`SCHED_FIFO` {priority}"][:len(schedulers) + 1]
    lines = [*header([processes, composed]), ""]
    for period, by_priority in p["periods"].items():
        hz = 1 / Decimal(period)
        rate = f"{hz / 1000:g} kHz" if hz >= 1000 else f"{hz:.0f} Hz"
        rows = [[f"bare transport, a process per node ({number(p['seconds'])} s)",
                 *(_miss(by_priority.get(s, {}).get("bare")) for s in schedulers)],
                [f"`plant_sim` and the nodes, a process per node ({number(p['seconds'])} s)",
                 *(_miss(by_priority.get(s, {}).get("nodes")) for s in schedulers)]]
        if any("bringup" in by_priority.get(s, {}) for s in schedulers):
            rows.append([f"the bring-up with its collector ({number(p['seconds'])} s)",
                         *(_miss(by_priority.get(s, {}).get("bringup"), False)
                           for s in schedulers)])
        if period == "0.001":
            runs = f"{c['runs']} x {number(c['seconds'])} s"
            kinds = (("bare", "in-process bare transport"),
                     ("serialized", "in-process bare transport, serialized"),
                     ("composed", "`arm_container`"))
            for kind, label in kinds:
                cells = []
                for s in schedulers:
                    rates = c["by_priority"].get(s)
                    if not rates:
                        cells.append("-")
                        continue
                    cell = spread(rates[kind], ".2g")
                    bare = median_of(rates["bare"])
                    if kind == "composed" and bare:
                        cell += f", {median_of(rates[kind]) / bare:.2f}x the bare's"
                    cells.append(cell)
                target = f"; target {COMPOSED_MISS_TARGET}" if kind == "composed" else ""
                rows.append([f"{label} ({runs}{target})", *cells])
        lines += [f"Realtime at {rate}, `{p['scenario']}` (deadline-miss rate over the run's "
                  "ticks; latency from a state to its effort):", "",
                  *table([columns[0] + f", {rate}", *columns[1:]], rows), ""]
    cpu = c.get("cpu_ms_per_tick")
    if cpu:
        lines += [f"A composed tick's CPU, ms: `arm_container` {spread(cpu['composed'], '.2f')}, "
                  f"the serialized in-process bare transport {spread(cpu['serialized'], '.2f')}.",
                  ""]
    step = p["controller_step_us"]
    lines += ["The controller's step outside ROS (reference lookup and law), us:", "",
              *table(["caches", "p50", "p99"],
                     [["hot", *(number(step["hot"][q], ".1f") for q in ("p50", "p99"))],
                      ["evicted before each step",
                       *(number(step["evicted"][q], ".0f") for q in ("p50", "p99"))]])]
    return lines


def joints_rows(arms: list[dict[str, Any]]) -> list[str]:
    """The joints table from each arm's summary (``joint_scaling.arm_summary``)."""
    rows = []
    for arm in arms:
        n = arm["joints"]
        ratio = arm["ratio"]
        split = arm["cpu_per_joint_step_us"]
        default = number(arm["miss_rate_default"], ".4f") if "miss_rate_default" in arm else "-"
        if arm["realtime_scenario"] != arm["name"]:
            default += f" (`{arm['realtime_scenario']}`)"
        fifo = number(arm["miss_rate_fifo"], ".4f") if "miss_rate_fifo" in arm else "-"
        proc = arm.get("processes")
        procs = (f"{number(proc['steps_per_s'], '.0f')}, "
                 f"{number(proc['serialized_ratio'], '.2f')}" if proc else "-")
        rows.append([str(n), f"`{arm['name']}`", number(arm["steps_per_s"], ".0f"),
                     f"{number(ratio['median'], '.2f')} ({number(ratio['min'], '.2f')}-"
                     f"{number(ratio['max'], '.2f')})",
                     *(number(split[k], ".0f") for k in ("cpu", "messages", "dynamics", "laws",
                                                          "other")),
                     f"{fifo} / {default}", procs])
    return ["Cost per joint-step (us) against the number of joints: a composed step's CPU "
            "(the median of the rounds) over the number of joints, and its parts.", "",
            *table(["joints", "arm", "composed steps/s, median",
                    "ratio to the serialized bare transport, median (range)",
                    "CPU per joint-step", "messages", "dynamics", "laws",
                    "the nodes' other work",
                    "realtime 1 kHz miss rate, median: SCHED_FIFO / default",
                    "a process per node: steps/s, ratio to its serialized bare transport"],
                   rows)]


def joints_block(results: Path) -> list[str]:
    record = load_record("joints", results)
    return [*header([record]), "", *joints_rows(record["figures"]["arms"]),
            *observations(record)]


def clock_read_block(results: Path) -> list[str]:
    record = load_record("clock_read_ab", results)
    rows = []
    for arm in record["figures"]["arms"]:
        before, after = arm["before"], arm["after"]
        rows.append([f"{arm['joints']} joints, `{arm['name']}`",
                     *(f"{number(side['steps_per_s'])}, {number(side['cpu_us'])} us, "
                       f"{number(side['ratio'])}" for side in (before, after)),
                     f"{stated(before['realtime_miss_rate'])} / "
                     f"{stated(after['realtime_miss_rate'])} (CPU per tick "
                     f"{stated(before['realtime_cpu_us'])} / "
                     f"{stated(after['realtime_cpu_us'])} us)"])
    return [*header([record]), "",
            *table(["arm, composed", "before: steps/s, CPU per step, ratio", "after",
                    "realtime 1 kHz, `SCHED_FIFO`: miss rate before / after"], rows)]


def revision_ab_block(results: Path) -> list[str]:
    """Two revisions, composed lockstep, interleaved (``revision_ab.py``)."""
    record = load_record("revision_ab", results)
    f = record["figures"]
    rows = []
    for arm in f["arms"]:
        base, head = arm["base"], arm["head"]
        rows.append([f"{arm['joints']} joints, `{arm['name']}`",
                     *(f"{spread(side['cpu_us'], '.0f')} us, ratio {spread(side['ratio'], '.2f')}"
                       for side in (base, head)),
                     number(100 * (median_of(head["cpu_us"]) / median_of(base["cpu_us"]) - 1),
                            "+.0f") + " %"])
    return [*header([record]), "",
            *table(["arm, composed lockstep", f"base `{f['base']}`: CPU per step, ratio to "
                    "the serialized bare transport", f"head `{f['head']}`",
                    "CPU per step, head against base (medians)"], rows)]


def node_overhead_block(results: Path) -> list[str]:
    record = load_record("node_overhead", results)
    rows = []
    for step in record["figures"]["steps"]:
        node, bare, serialized = step["node_us"], step["bare_us"], step["serialized_us"]
        rows.append([step["label"], *(number(v, ".1f") for v in (node, bare, serialized)),
                     number(node - bare, ".1f"), number(node - serialized, ".1f")])
    return [*header([record]), "",
            "Per step, hot, in one process (us; the best of the repeats):", "",
            *table(["step", "the node", "bare transport", "serialized bare transport",
                    "the node adds", "over the serialized"], rows)]


def platform_floor_block(results: Path) -> list[str]:
    record = load_record("platform_floor", results)
    f = record["figures"]
    lines = [*header([record]), "",
             *table(["figure", "value"], [
                 ["pipe round trip between two processes",
                  f"{number(f['pipe_us']['wall'], '.1f')} us wall, "
                  f"{number(f['pipe_us']['cpu'], '.1f')} us CPU of the initiating process"],
                 ["empty 1 kHz rclpy timer (EventsExecutor)",
                  f"{number(f['timer']['ticks_per_s'], '.0f')} ticks/s, "
                  f"{number(f['timer']['cpu_us_per_tick'], '.0f')} us of process CPU per tick"]]),
             "", "The smallest rclpy loop (one-value `JointState` to echo processes and back; "
             "us):", ""]
    rows = []
    for loop in f["loops"]:
        rate = (f"miss rate {number(loop['miss_rate'], '.4f')}" if loop["realtime"]
                else f"{number(loop['samples_per_s'], '.0f')} round trips/s")
        rows.append([loop["label"], rate,
                     f"{number(loop['hop_p50'], '.0f')}/{number(loop['hop_p99'], '.0f')}",
                     f"{number(loop['trip_p50'], '.0f')}/{number(loop['trip_p99'], '.0f')}/"
                     f"{number(loop['trip_max'], '.0f')}"])
    return lines + table(["loop", "rate", "hop p50/p99", "round trip p50/p99/max"], rows)


def core_block(results: Path) -> list[str]:
    record = load_record("core", results)
    f = record["figures"]
    rows = [[call["label"], *(number(call[k], ".2f") for k in ("mean", "p50", "p99"))]
            for call in f["calls"]]
    return [*header([record]), "",
            f"`simulate()` on `{f['scenario']}` ({f['steps']} steps): "
            f"{number(f['simulated_s_per_wall_s'], '.1f')} simulated s per wall s "
            f"({number(f['wall_s'], '.3f')} s wall, {number(f['cpu_s'], '.3f')} s CPU, "
            "recording included). Per call, us (timer overhead "
            f"{number(f['timer_overhead_us'], '.2f')} us included):", "",
            *table(["call", "mean", "p50", "p99"], rows)]


def reference_stream_block(results: Path) -> list[str]:
    record = load_record("reference_stream", results)
    f = record["figures"]
    rows = [[row["label"], number(row["us_per_chunk"], ".0f"), number(row["us_per_point"], ".1f")]
            for row in f["rows"]]
    return [*header([record]), "",
            *table(["work", f"us per chunk of {f['chunk_points']} points", "us per point"],
                   rows)]


def design_choices_block(results: Path) -> list[str]:
    record = load_record("design_choices", results)
    rows = []
    for choice in record["figures"]["choices"]:
        for k, item in enumerate(choice["figures"]):
            unit = item.get("unit", "")
            rows.append([f"**{choice['choice']}**" if k == 0 else "",
                         (f"{choice['date']} (`{choice['stated_in']}`), {choice['command']}: "
                          if k == 0 else "") + item["figure"],
                         stated(item["with"], unit) if "with" in item else "",
                         stated(item["without"], unit) if "without" in item else ""])
    return [*header([record]), "",
            *table(["choice", "measured (when, how): figure", "with the choice",
                    "without it, or the alternative"], rows)]


def across_hosts_lockstep_block(results: Path) -> list[str]:
    record = load_record("across_hosts_lockstep", results)
    f = record["figures"]
    rows = [[c["condition"], spread(c["steps_per_s"], ".0f"),
             "1.00" if c.get("reference") else spread(c["ratio"], ".2f")]
            for c in f["conditions"]]
    dropped = f.get("packets_dropped")
    lines = [f"Packets dropped in a lossy run of {f['steps']} steps: "
             f"{spread(dropped, '.0f')}."] if dropped else []
    return [*header([record]), "",
            *table(["condition", "steps/s, median (range)",
                    "ratio to \"hosts\", median (range)"], rows), *observations(record),
            *([""] + lines if lines else [])]


def _survival(cell: dict[str, Any]) -> str:
    text = "ran" if cell["runs"] == 1 and cell["completed"] == 1 else (
        f"{cell['completed']} of {cell['runs']}")
    if "max_error_mrad" in cell:
        text += f", {stated(cell['max_error_mrad'], 'mrad')}"
    if "miss_percent" in cell:
        text += f", {stated(cell['miss_percent'], '%')}"
    if "diverged" in cell:
        text += (f"; diverged at {number(cell['diverged']['at_s'])} s at "
                 f"{stated(cell['diverged']['miss_percent'], '%')}")
    return text


def across_hosts_realtime_block(results: Path) -> list[str]:
    record = load_record("across_hosts_realtime", results)
    f = record["figures"]
    trips = f["relay_round_trip_ms"]
    delays = [row["added_each_way_ms"] for row in trips]
    lines = [*header([record]), "",
             "Round trips through the delay relay (a UDP echo), ms:", "",
             *table(["added each way", *(f"{number(d)} ms" if d else "0" for d in delays)],
                    [["round trip p50 / p99",
                      *(f"{number(r['p50'], '.3f')} / {number(r['p99'], '.3f')}"
                        for r in trips)]]), "",
             "Cells: how many of the runs went to the end, the largest tracking error of "
             "those, the miss rate.", ""]
    columns = ["scenario, law", *f["columns"]]
    rows = [[f"`{row['scenario']}`, {row['law']}", *(_survival(c) for c in row["cells"])]
            for row in f["rows"]]
    return lines + table(columns, rows) + observations(record)


def notes_block(part: str) -> Callable[[Path], list[str]]:
    """A record of figures stated beside a table (``observations`` only)."""
    def render(results: Path) -> list[str]:
        record = load_record(part, results)
        return [*header([record]), *observations(record)]
    return render


# Block name: (renderer, the records it reads).
BLOCKS: dict[str, tuple[Callable[[Path], list[str]], tuple[str, ...]]] = {
    "lockstep": (lockstep_block, ("lockstep", "composed")),
    "realtime": (realtime_block, ("realtime", "composed")),
    "joints": (joints_block, ("joints",)),
    "clock-read": (clock_read_block, ("clock_read_ab",)),
    "revision-ab": (revision_ab_block, ("revision_ab",)),
    "joint-cost": (notes_block("joint_cost"), ("joint_cost",)),
    "node-overhead": (node_overhead_block, ("node_overhead",)),
    "platform-floor": (platform_floor_block, ("platform_floor",)),
    "core": (core_block, ("core",)),
    "reference-stream": (reference_stream_block, ("reference_stream",)),
    "realtime-chunks": (notes_block("realtime_chunks"), ("realtime_chunks",)),
    "design-choices": (design_choices_block, ("design_choices",)),
    "across-hosts-lockstep": (across_hosts_lockstep_block, ("across_hosts_lockstep",)),
    "across-hosts-realtime": (across_hosts_realtime_block, ("across_hosts_realtime",)),
}


def render_block(name: str, results: Path = RESULTS) -> str:
    render, _parts = BLOCKS[name]
    return "\n".join(render(results))


def blocks_in(text: str) -> list[str]:
    return BLOCK.findall(text)


def render_doc(text: str, results: Path = RESULTS, only_reading: str | None = None) -> str:
    """``text`` with each generated block rendered from the records (with
    ``only_reading``, only the blocks that read that record)."""
    from adaptive_joint_ctrl.tools.compare_cli import replace_generated_block

    for name in blocks_in(text):
        if only_reading is None or only_reading in BLOCKS[name][1]:
            text = replace_generated_block(text, name, render_block(name, results))
    return text


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true",
                        help="exit 1 if a generated block differs from its records")
    args = parser.parse_args()
    text = DOC.read_text(encoding="utf-8")
    rendered = render_doc(text)
    if args.check:
        if rendered != text:
            print(f"{DOC}: a generated block differs from benchmarks/results",
                  file=sys.stderr)
            return 1
        return 0
    DOC.write_text(rendered, encoding="utf-8")
    print(f"rendered {len(blocks_in(text))} blocks of {DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
