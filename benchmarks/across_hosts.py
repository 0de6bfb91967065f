"""The loop across network hosts (``tools/netns_hosts.py``, ``tools/across_hosts.py``):
lockstep throughput with and without loss and delay, and realtime at 1 kHz against the
delay added to the controllers' links, for the thesis law and the improved variant.

    .venv/bin/python benchmarks/across_hosts.py [--rounds 3] [--steps 1000]
        [--lockstep-only | --realtime-only]

Prints figures and ratios (no assertions); with ``--update-doc``, the lockstep part's
record (``benchmarks/results/across_hosts_lockstep.json``) and its block of
docs/performance.md. Needs root (network
namespaces; nftables for the loss; SCHED_FIFO for the realtime part), and says so and
exits 0 where it has neither.

- Lockstep: ``sim1_p1`` for ``--steps`` steps, without a bag, on one host (the machine's
  namespace, Fast DDS's default transports) and across hosts (UDPv4), with 2 % loss on
  each controller's link, with 1 ms added each way, and with both. The figure is the
  plant's steps per wall second over its stepping (its log's end line), per round and
  as the ratio to "hosts" of the same round; conditions are interleaved round by round.
- Realtime: ``sim1_p1`` and ``sim1_p3`` at 1 kHz, the plant and the controllers under
  ``SCHED_FIFO`` 50 (the relay at its own 60, ``netns_hosts.RELAY_PRIORITY``), with 0 to
  2 ms added each way on both controllers' links: the plant's deadline-miss rate and
  latency, whether the run diverged, and the largest tracking error, each beside the same
  run on one host. The round trip through the relay is measured beside it (a UDP echo
  between two hosts).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml
from performance_tables import command_line, run_started, write_record

from adaptive_joint_ctrl.bringup.supervision import executable
from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.tools.across_hosts import (
    PLANT_LOG,
    host_names,
    once_stepping,
    run_across_hosts,
)
from adaptive_joint_ctrl.tools.netns_hosts import (
    HostNetwork,
    nft_missing_reason,
    unavailable_reason,
)

JOINTS = ("shoulder", "elbow")
LOSS_PERCENT = 2.0
LOCKSTEP_DELAY_S = 0.001
REALTIME_DELAYS_S = (0.0, 0.00025, 0.0005, 0.001, 0.002)
REALTIME_RUNS = (("sim1_p1", 1.5), ("sim1_p3", 3.0))
LAWS = ("thesis_adaptive", "improved_adaptive")
PRIORITY = 50
DOMAIN_ID = "223"
# The plant's end line: "finished N steps (R steps per wall second; ...)", in realtime
# "...; deadline misses M (rate X), latency p50/p99/max A/B/C us".
STEPS_PER_S = re.compile(r"\((\d+) steps per wall second")
MISSES = re.compile(r"deadline misses (\d+) \(rate ([0-9.e-]+)\), latency p50/p99/max "
                    r"([0-9.]+)/([0-9.]+)/([0-9.]+) us")
# The bring-up's verdict: "deadline misses M of N steps (rate X)", "DIVERGED at T s".
VERDICT_MISSES = re.compile(r"deadline misses (\d+) of (\d+) steps \(rate ([0-9.e-]+)\)")
DIVERGED = re.compile(r"DIVERGED at ([0-9.]+) s")


def plant_line(out: Path) -> str:
    log = out / PLANT_LOG
    text = log.read_text(errors="replace") if log.is_file() else ""
    ends = [line for line in text.splitlines() if "finished" in line or "diverged" in line]
    return ends[-1] if ends else ""


def one_host_run(out: Path, arguments: list[str], scenario: str = "sim1_p1"
                 ) -> subprocess.CompletedProcess:
    """``adaptive-joint-run`` in this machine's namespace, Fast DDS's default transports."""
    env = dict(os.environ, ROS_DOMAIN_ID=DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    return subprocess.run([executable("adaptive-joint-run"), scenario, "--out", str(out),
                           *arguments], env=env, capture_output=True, text=True, timeout=600)


def lockstep_run(condition: str, steps: int, work: Path) -> tuple[float | None, str]:
    """The plant's steps per wall second in one lockstep run of ``condition``, and a note
    (dropped packets, or why it failed)."""
    out = work / f"{condition.replace(' ', '_').replace(',', '')}_{time.monotonic_ns()}"
    arguments = ["--duration", str(steps / 1000), "--no-bag", "--timeout", "600"]
    if condition == "one host":
        done = one_host_run(out, arguments)
        code, note = done.returncode, ""
    else:
        delays = {j: LOCKSTEP_DELAY_S for j in JOINTS} if "delay" in condition else {}
        with HostNetwork(host_names(JOINTS), delays) as network:
            lossy = "loss" in condition
            during = once_stepping(out, lambda: [network.set_loss(j, LOSS_PERCENT)
                                                 for j in JOINTS]) if lossy else None
            run = run_across_hosts(network, "sim1_p1", out, JOINTS, arguments,
                                   timeout_s=600, environment=dict(os.environ,
                                                                   ROS_DOMAIN_ID=DOMAIN_ID),
                                   during=during)
            code = run.returncode
            note = (f"{sum(network.dropped(j) for j in JOINTS)} packets dropped"
                    if lossy and during() else "")
    match = STEPS_PER_S.search(plant_line(out))
    if code != 0 or match is None:
        return None, f"failed (exit status {code})"
    return float(match.group(1)), note


def lockstep_part(rounds: int, steps: int, work: Path, with_loss: bool) -> dict[str, object]:
    """Every condition's runs, interleaved round by round; returns the record's figures."""
    conditions = ["one host", "hosts", "hosts, 1 ms delay"]
    if with_loss:
        conditions[2:2] = ["hosts, 2 % loss"]
        conditions.append("hosts, 2 % loss, 1 ms delay")
    figures: dict[str, list[float]] = {c: [] for c in conditions}
    ratios: dict[str, list[float]] = {c: [] for c in conditions}
    dropped: list[int] = []
    print(f"lockstep sim1_p1, {steps} steps, no bag; plant steps per wall second")
    for index in range(rounds):
        this_round = {}
        for condition in conditions:
            rate, note = lockstep_run(condition, steps, work)
            this_round[condition] = rate
            print(f"  round {index + 1}: {condition}: "
                  f"{'-' if rate is None else f'{rate:.0f}'} steps/s {note}".rstrip(),
                  flush=True)
            if rate is not None:
                figures[condition].append(rate)
            if note.endswith("packets dropped"):
                dropped.append(int(note.split()[0]))
        base = this_round.get("hosts")
        for condition, rate in this_round.items():
            if base and rate:
                ratios[condition].append(rate / base)
    print("lockstep summary (median over rounds; ratio to 'hosts' within each round):")
    for condition in conditions:
        values, per_round = figures[condition], ratios[condition]
        if values:
            print(f"  {condition}: median {statistics.median(values):.0f} steps/s "
                  f"({min(values):.0f}-{max(values):.0f}); ratio median "
                  f"{statistics.median(per_round):.2f} "
                  f"({min(per_round):.2f}-{max(per_round):.2f})")
        else:
            print(f"  {condition}: every run failed")
    return {"rounds": rounds, "steps": steps, "packets_dropped": dropped,
            "conditions": [{"condition": c, "steps_per_s": figures[c], "ratio": ratios[c],
                            "reference": c == "hosts"} for c in conditions if figures[c]]}


def relay_round_trip_ms(delay_s: float) -> tuple[float, float]:
    """The p50 and p99 round trip, ms, of 300 UDP echoes between two hosts, one of them
    behind the relay with ``delay_s`` each way; the asking side under SCHED_FIFO
    ``PRIORITY``, as the loop's nodes."""
    echo = ("import socket, sys, time\n"
            "s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n"
            "if sys.argv[1] == 'serve':\n"
            "    s.bind(('0.0.0.0', 7777)); print('up', flush=True)\n"
            "    while True:\n"
            "        d, a = s.recvfrom(64); s.sendto(d, a)\n"
            "s.settimeout(1.0); times = []\n"
            "for i in range(300):\n"
            "    t = time.monotonic(); s.sendto(b'x', (sys.argv[2], 7777)); s.recvfrom(64)\n"
            "    times.append(time.monotonic() - t); time.sleep(0.001)\n"
            "times.sort(); print(times[150] * 1e3, times[296] * 1e3)\n")
    with HostNetwork(["a", "b"], {"b": delay_s} if delay_s else {}) as network:
        server = subprocess.Popen([*network.host("a").prefix, sys.executable, "-c", echo,
                                   "serve"], stdout=subprocess.PIPE, text=True)
        server.stdout.readline()
        client = subprocess.run([*network.host("b").prefix, "chrt", "-f", str(PRIORITY),
                                 sys.executable, "-c", echo, "ask",
                                 network.host("a").address],
                                capture_output=True, text=True, timeout=60, check=True)
        server.kill()
    p50, p99 = map(float, client.stdout.split())
    return p50, p99


def scenario_file(name: str, law: str, work: Path) -> Path:
    """``name`` with every joint on ``law`` (the thesis gains, the law's defaults)."""
    raw = dict(load_scenario(name).raw)
    raw["controller"] = dict(raw["controller"], type=law)
    raw["name"] = name if law == "thesis_adaptive" else f"{name}_{law}"
    path = work / f"{raw['name']}.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False), encoding="utf-8")
    return path


def realtime_run(path: Path, duration_s: float, delay_s: float | None, work: Path) -> str:
    """One realtime run of the scenario file ``path`` across hosts with ``delay_s`` each
    way on both controllers' links, or on one host for ``None``; its figures in words."""
    out = work / f"rt_{path.stem}_{delay_s}_{time.monotonic_ns()}"
    arguments = ["--duration", str(duration_s), "--no-bag", "--timing-mode", "realtime",
                 "--realtime-priority", str(PRIORITY), "--timeout", "300"]
    if delay_s is None:
        done = one_host_run(out, arguments, str(path))
        output, code = done.stdout + done.stderr, done.returncode
    else:
        delays = {j: delay_s for j in JOINTS} if delay_s else {}
        with HostNetwork(host_names(JOINTS), delays) as network:
            run = run_across_hosts(network, str(path), out, JOINTS, arguments, timeout_s=400,
                                   environment=dict(os.environ, ROS_DOMAIN_ID=DOMAIN_ID))
        output, code = run.output, run.returncode
    verdict = VERDICT_MISSES.search(output)
    if verdict is None:
        return f"failed (exit status {code}): {output[-300:]!r}"
    latency = MISSES.search(plant_line(out))
    diverged = DIVERGED.search(output)
    metrics_path = out / "metrics.json"
    metrics = json.loads(metrics_path.read_text()) if metrics_path.is_file() else {}
    worst = max((j["max_abs_error_rad"] for j in metrics.get("joints", {}).values()),
                default=float("nan"))
    return (f"misses {verdict.group(1)} of {verdict.group(2)} (rate "
            f"{float(verdict.group(3)):.3f}), latency p50/p99 "
            + (f"{latency.group(3)}/{latency.group(4)} us, " if latency else "n/a, ")
            + (f"DIVERGED at {diverged.group(1)} s" if diverged else
               f"ran to the end, max |e| {worst * 1e3:.2f} mrad"))


def realtime_part(work: Path) -> None:
    print(f"relay round trip (UDP echo, the client under SCHED_FIFO {PRIORITY}): ms p50/p99")
    for delay in REALTIME_DELAYS_S:
        p50, p99 = relay_round_trip_ms(delay)
        print(f"  {delay * 1e3:.2f} ms each way: {p50:.3f}/{p99:.3f}", flush=True)
    print(f"realtime 1 kHz across hosts, SCHED_FIFO {PRIORITY}, delay added each way on "
          "both controllers' links")
    for name, duration in REALTIME_RUNS:
        for law in LAWS:
            path = scenario_file(name, law, work)
            for delay in (None, *REALTIME_DELAYS_S):
                where = "one host" if delay is None else f"hosts +{delay * 1e3:.2f} ms"
                print(f"  {name} {duration} s, {law}, {where}: "
                      f"{realtime_run(path, duration, delay, work)}", flush=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--steps", type=int, default=1000)
    parts = parser.add_mutually_exclusive_group()
    parts.add_argument("--lockstep-only", action="store_true")
    parts.add_argument("--realtime-only", action="store_true")
    parser.add_argument("--update-doc", action="store_true",
                        help="write the lockstep part's record, "
                        "benchmarks/results/across_hosts_lockstep.json, and its block of "
                        "docs/performance.md")
    args = parser.parse_args()
    started = run_started()
    reason = unavailable_reason()
    if reason:
        print(f"across_hosts: skipped: {reason}")
        return 0
    if nft_missing_reason():
        print(f"across_hosts: no loss conditions: {nft_missing_reason()}")
    with tempfile.TemporaryDirectory(prefix="across_hosts_") as tmp:
        work = Path(tmp)
        if not args.realtime_only:
            figures = lockstep_part(args.rounds, args.steps, work, not nft_missing_reason())
            if args.update_doc and figures["conditions"]:
                write_record("across_hosts_lockstep", command_line("across_hosts.py"),
                             started, figures)
        if not args.lockstep_only:
            realtime_part(work)
    return 0


if __name__ == "__main__":
    sys.exit(main())
