"""Two revisions of the package against each other: composed lockstep rounds of each
revision's ``arm_container`` beside the serialized in-process bare transport, interleaved
in one run, so that a change's cost is read from ratios measured minutes apart.

    .venv/bin/python benchmarks/revision_ab.py --base 8c6ebce                  # HEAD against it
    .venv/bin/python benchmarks/revision_ab.py --base 8c6ebce --update-doc     # and the record

The base revision is checked out into a temporary git worktree (removed at the end); each
revision's own benchmark module starts its own nodes (``alone(..., composed=True)``), on
the same interpreter and packages. A round runs, for every arm, the base, the head and
the serialized bare transport, the order rotated every round. It prints one line per run
and one closing line per arm, and asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))

from loop_runs import bare_limit  # noqa: E402
from performance_tables import command_line, run_started, write_record  # noqa: E402

from adaptive_joint_ctrl.core.scenario import load_scenario  # noqa: E402

# Run in a checkout: its own benchmark module's composed lockstep run, as JSON.
RUN_IN_CHECKOUT = """
import json, sys
sys.path.insert(0, "benchmarks")
from ros_lockstep_benchmark import alone
print(json.dumps(alone(sys.argv[1], float(sys.argv[2]), composed=True)))
"""


def revision(rev: str) -> str:
    """``rev``'s commit, abbreviated."""
    return subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", rev], check=True,
                          capture_output=True, text=True).stdout.strip()


def composed_run(checkout: Path, name: str, n_steps: int) -> dict[str, float]:
    """One composed lockstep run of ``name`` by the code of ``checkout``."""
    done = subprocess.run([sys.executable, "-c", RUN_IN_CHECKOUT, name, str(n_steps / 1000.0)],
                          cwd=checkout, env={**os.environ, "PYTHONPATH": str(checkout)},
                          capture_output=True, text=True, timeout=600)
    if done.returncode != 0:
        raise RuntimeError(f"{checkout}: the run of {name} failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def arm_rounds(name: str, checkouts: dict[str, Path], rounds: int, n_steps: int
               ) -> dict[str, dict[str, list[float]]]:
    """Per side (``base``, ``head``, ``serialized``): steps/s and CPU per step, a value
    per round, and each revision's ratio to the serialized bare transport of its round."""
    joints = list(load_scenario(name).joint_names)
    sides = ["base", "head", "serialized"]
    figures = {side: {"steps_per_s": [], "cpu_us": []} for side in sides}
    for round_ in range(rounds):
        order = sides[round_ % 3:] + sides[:round_ % 3]
        for side in order:
            run = (bare_limit(n_steps, joints, composed=True, serialized=True)
                   if side == "serialized" else composed_run(checkouts[side], name, n_steps))
            figures[side]["steps_per_s"].append(run["steps_per_wall_s"])
            figures[side]["cpu_us"].append(run["process_cpu_us_per_step"])
            print(f"{name} round {round_ + 1} {side}: {run['steps_per_wall_s']:.0f} steps/s, "
                  f"{run['process_cpu_us_per_step']:.0f} us of CPU per step", flush=True)
    floor = figures["serialized"]["steps_per_s"]
    for side in ("base", "head"):
        figures[side]["ratio"] = [round(s / f, 3) for s, f in
                                  zip(figures[side]["steps_per_s"], floor)]
    return figures


def closing_line(name: str, figures: dict[str, dict[str, list[float]]]) -> str:
    base, head = figures["base"], figures["head"]
    return (f"composed lockstep {name}: base median {statistics.median(base['cpu_us']):.0f} us "
            f"of CPU per step, ratio {statistics.median(base['ratio']):.2f}; head "
            f"{statistics.median(head['cpu_us']):.0f} us, ratio "
            f"{statistics.median(head['ratio']):.2f} of the serialized bare transport")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--base", required=True, help="the revision to compare HEAD with")
    parser.add_argument("--arms", default="sim4_all,puma6_all")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--update-doc", action="store_true",
                        help="write benchmarks/results/revision_ab.json and the page's block")
    args = parser.parse_args(argv)
    for name in args.arms.split(","):
        try:  # a run shorter than the scenario's disturbances is refused by it
            load_scenario(name, {"timing.duration_s": args.steps / 1000.0})
        except ValueError as error:
            parser.error(f"--steps {args.steps}: {error}")
    started = run_started()
    base, head = revision(args.base), revision("HEAD")
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()}; base {base}, "
          f"head {head}", flush=True)
    arms = []
    with tempfile.TemporaryDirectory(prefix="revision_ab_") as scratch:
        checkout = Path(scratch) / base
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", "-q",
                        str(checkout), base], check=True)
        try:
            for name in args.arms.split(","):
                figures = arm_rounds(name, {"base": checkout, "head": REPO}, args.rounds,
                                     args.steps)
                arms.append({"name": name, "joints": len(load_scenario(name).joint_names),
                             **figures})
                print(closing_line(name, figures), flush=True)
        finally:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force",
                            str(checkout)], check=False)
    if args.update_doc:
        write_record("revision_ab", command_line("revision_ab.py", argv), started,
                     {"base": base, "head": head, "steps": args.steps, "arms": arms})
    return 0


if __name__ == "__main__":
    sys.exit(main())
