"""One ``adaptive-joint-run`` across network hosts (``tools/netns_hosts.HostNetwork``): the
plant, the reference generator, the collector and the bag recorder on the plant's host,
each joint's controller on a host of its own.

The bring-up runs on the plant's host and starts each controller on its host with
``--node-prefix <joint>_controller='ip netns exec <netns>'`` (docs/deployment.md).

DDS between the hosts (``DDS_ACROSS_HOSTS``):

- discovery is Fast DDS's default, multicast to 239.255.0.1 on the bridge
  (``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``; ``LOCALHOST``, which the tests otherwise use,
  would keep each host to itself), or, where the bridge drops multicast, the hosts'
  addresses in ``ROS_STATIC_PEERS`` (pass it in ``environment``). ``LOCALHOST`` with
  static peers connects the hosts as well, but rmw_fastrtps then sets up its own
  transports, shared memory among them, whatever ``FASTDDS_BUILTIN_TRANSPORTS`` says;
- the only transport is UDPv4 (``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``). The namespaces share
  ``/dev/shm``, and Fast DDS's default transports include shared memory, which it uses
  between participants it takes to be on one host. The Fast DDS of the Jazzy wheels did
  not, between these namespaces (the links carried as many packets with its defaults);
  UDPv4 alone makes that hold whatever a Fast DDS version decides. ``shared_memory_maps``
  checks it: no process of a controller's host maps a Fast DDS segment.
"""

from __future__ import annotations

import os
import subprocess
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from adaptive_joint_ctrl.bringup.supervision import executable
from adaptive_joint_ctrl.interface.topics import controller_node_name
from adaptive_joint_ctrl.tools.netns_hosts import HostNetwork, LinkCounters

PLANT_HOST = "plant"
DDS_ACROSS_HOSTS = {"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4",
                    "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
# Fast DDS's shared-memory segments and data-sharing pools, as /proc/PID/maps names them.
SHARED_MEMORY_MARKS = ("/dev/shm/fastrtps_", "/dev/shm/fast_datasharing")
# plant_sim's log line once it steps, and where the bring-up puts that log.
STEPPING_LINE = "graph ready: stepping"
PLANT_LOG = Path("logs") / "plant_sim.log"
# How often the run is polled (the callback), and its processes' maps read, s.
POLL_S = 0.05
MAPS_EVERY_S = 0.5


def host_names(joints: Sequence[str]) -> list[str]:
    """The hosts of a run: the plant's, then one per joint (named after it)."""
    return [PLANT_HOST, *joints]


@dataclass
class HostsRun:
    """What one run across hosts did: the bring-up's exit status and output, its wall
    time, each host's link counters over the run, and every Fast DDS shared-memory
    mapping seen in a controller host's processes while it ran."""

    returncode: int
    stdout: str
    stderr: str
    wall_s: float
    traffic: dict[str, LinkCounters]
    shared_memory: set[str] = field(default_factory=set)

    @property
    def output(self) -> str:
        return self.stdout + self.stderr


def bringup_command(network: HostNetwork, scenario: str, out: Path, joints: Sequence[str],
                    arguments: Sequence[str] = ()) -> list[str]:
    """``adaptive-joint-run`` on the plant's host, each controller on its own."""
    command = [*network.host(PLANT_HOST).prefix, executable("adaptive-joint-run"), scenario,
               "--out", str(out), *arguments]
    for joint in joints:
        command += ["--node-prefix",
                    f"{controller_node_name(joint)}={' '.join(network.host(joint).prefix)}"]
    return command


def shared_memory_maps(network: HostNetwork, hosts: Sequence[str]) -> set[str]:
    """The Fast DDS shared-memory files mapped by the processes now on ``hosts``."""
    found = set()
    for name in hosts:
        try:
            pids = subprocess.run(["ip", "netns", "pids", network.host(name).netns],
                                  capture_output=True, text=True, timeout=5).stdout.split()
        except subprocess.TimeoutExpired:
            continue
        for pid in pids:
            try:
                maps = Path(f"/proc/{pid}/maps").read_text(encoding="utf-8", errors="replace")
            except OSError:  # it has exited
                continue
            found.update(line.split()[-1] for line in maps.splitlines()
                         if any(mark in line for mark in SHARED_MEMORY_MARKS))
    return found


def once_stepping(out: Path, action: Callable[[], None]) -> Callable[[float], bool]:
    """A ``during`` callback for ``run_across_hosts(..., out, ...)`` that calls ``action()``
    once, as soon as the plant has logged that it steps; calling it with no argument
    says whether it has."""
    done: list[bool] = []

    def poll(_elapsed_s: float | None = None) -> bool:
        if _elapsed_s is not None and not done:
            log = out / PLANT_LOG
            if log.is_file() and STEPPING_LINE in log.read_text(errors="replace"):
                action()
                done.append(True)
        return bool(done)

    return poll


def run_across_hosts(network: HostNetwork, scenario: str, out: Path, joints: Sequence[str],
                     arguments: Sequence[str] = (), timeout_s: float = 120.0,
                     during: Callable[[float], None] | None = None,
                     environment: dict[str, str] | None = None) -> HostsRun:
    """Run ``adaptive-joint-run scenario --out out arguments`` across ``network``'s hosts.

    ``during(elapsed_s)`` is called every ``POLL_S`` while it runs (a test cuts a link
    from there). The run is killed after ``timeout_s`` (its children stop with it: the
    bring-up's parent-death signal, and ``HostNetwork`` stops what is left).
    """
    env = dict(os.environ if environment is None else environment, **DDS_ACROSS_HOSTS)
    before = {name: network.counters(name) for name in network.hosts}
    started = time.monotonic()
    process = subprocess.Popen(bringup_command(network, scenario, out, joints, arguments),
                               env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
    shared, maps_read_at = set(), -MAPS_EVERY_S
    try:
        while process.poll() is None:
            elapsed = time.monotonic() - started
            if elapsed > timeout_s:
                process.kill()
                break
            if during is not None:
                during(elapsed)
            if elapsed - maps_read_at >= MAPS_EVERY_S:
                maps_read_at = elapsed
                shared |= shared_memory_maps(network, joints)
            time.sleep(POLL_S)
        stdout, stderr = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate(timeout=30)
    wall = time.monotonic() - started
    traffic = {name: network.counters(name) - before[name] for name in network.hosts}
    return HostsRun(process.returncode, stdout, stderr, wall, traffic, shared)
