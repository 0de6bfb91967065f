"""Separate network hosts on one Linux machine, for tests and benchmarks: ``HostNetwork``.

Each host is a network namespace with one Ethernet link, ``eth0``, to a bridge. The bridge
sits in a namespace of its own (the switch), so the machine's own namespace gets no link,
address or route: everything the network holds goes when its namespaces go. The hosts'
addresses are in one ``10.x.y.0/24`` chosen away from every route and address of the
machine. A host's link can lose frames at random (an nftables table at the bridge,
``set_loss``), add a fixed delay each way (``delays_s``: the kernel here has no ``netem``
qdisc, so a user-space relay, ``tools/delay_relay.py``, carries that host's frames between
its link and the bridge) and be cut and restored (``cut``, ``restore``: the switch's port
goes down, as when a cable is pulled).

Processes go onto a host with ``Host.prefix`` (``ip netns exec NETNS``). Multicast is
routed onto each host's link, so DDS's default discovery (multicast to 239.255.0.1) works
across the bridge, unless the bridge drops it (``block_multicast``).

``HostNetwork`` removes every namespace it made when its ``with`` block ends, however it
ends (an exception, ``KeyboardInterrupt``; a second SIGINT is held off while it cleans
up), after stopping any process still running in them; a network left by a killed
process is removed by the next one made (``remove_stale_networks``). Creating namespaces
needs root or ``CAP_NET_ADMIN``: ``unavailable_reason`` says why it cannot, for a skip.
"""

from __future__ import annotations

import contextlib
import ipaddress
import json
import os
import secrets
import select
import shutil
import signal
import subprocess
import sys
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

# Every namespace this module makes is named NAME_PREFIX-<creator pid>-<token>-<role>.
NAME_PREFIX = "ajc"
NETNS_DIR = Path("/run/netns")
SWITCH = "switch"
BRIDGE = "br0"
HOST_LINK = "eth0"
# The nftables tables of the hosts' random loss (one per host) and of the multicast
# block, in the switch.
LOSS_TABLE = "ajc_loss"
MULTICAST_TABLE = "ajc_no_multicast"
# Linux's capability number of CAP_NET_ADMIN (linux/capability.h).
CAP_NET_ADMIN = 12
# Bound of every ip/nft call and of the relay's start, s.
COMMAND_TIMEOUT_S = 10.0
RELAY_MODULE = "adaptive_joint_ctrl.tools.delay_relay"
RELAY_READY = "delay_relay: ready"
# The relay's SCHED_FIFO priority: above a realtime loop's (50 in the bring-up's examples)
# because it stands for a wire, which no process of the hosts delays. At the default
# policy, on a loaded 2-core machine, each of its wake-ups came late: with 1 ms each way
# a lockstep step took ~10 ms instead of ~4. Where SCHED_FIFO is refused it runs at the
# default policy (its ready line says so: ``HostNetwork.relay_note``).
RELAY_PRIORITY = 60
# Where multicast goes: onto the host's link (DDS discovery: 239.255.0.1).
MULTICAST_ROUTE = "224.0.0.0/4"


class HostsUnavailable(RuntimeError):
    """Network namespaces cannot be made here (the message says why)."""


@dataclass(frozen=True)
class Host:
    """One host: its role name, network namespace and address on the shared subnet."""

    name: str
    netns: str
    address: str

    @property
    def prefix(self) -> list[str]:
        """The command prefix that runs a command on this host."""
        return ["ip", "netns", "exec", self.netns]


@dataclass(frozen=True)
class LinkCounters:
    """A link's packet and byte counters, as the host's kernel counts them."""

    rx_packets: int
    tx_packets: int
    rx_bytes: int
    tx_bytes: int

    def __sub__(self, other: LinkCounters) -> LinkCounters:
        return LinkCounters(self.rx_packets - other.rx_packets,
                            self.tx_packets - other.tx_packets,
                            self.rx_bytes - other.rx_bytes, self.tx_bytes - other.tx_bytes)


def _run(command: Sequence[str], stdin: str | None = None) -> str:
    """Run ``command``; its stdout, or ``RuntimeError`` naming it with its stderr."""
    try:
        done = subprocess.run(list(command), input=stdin, capture_output=True, text=True,
                              timeout=COMMAND_TIMEOUT_S)
    except (OSError, subprocess.TimeoutExpired) as error:
        raise RuntimeError(f"{' '.join(command)}: {error}") from None
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command)}: {done.stderr.strip() or done.returncode}")
    return done.stdout


def _has_net_admin() -> bool:
    try:
        status = Path("/proc/self/status").read_text(encoding="ascii")
    except OSError:
        return False
    for line in status.splitlines():
        if line.startswith("CapEff:"):
            return bool(int(line.split()[1], 16) >> CAP_NET_ADMIN & 1)
    return False


def unavailable_reason() -> str:
    """Why network namespaces cannot be made here, or an empty string if they can."""
    if not sys.platform.startswith("linux"):
        return "network namespaces are Linux's"
    if shutil.which("ip") is None:
        return "iproute2's ip is not installed"
    if os.geteuid() != 0 and not _has_net_admin():
        return "ip netns needs root or CAP_NET_ADMIN"
    probe = f"{NAME_PREFIX}-{os.getpid()}-probe"
    try:
        _run(["ip", "netns", "add", probe])
    except RuntimeError as error:
        return f"ip netns add is not permitted here ({error})"
    with contextlib.suppress(RuntimeError):
        _run(["ip", "netns", "del", probe])
    return ""


def nft_missing_reason() -> str:
    """Why random loss (nftables) cannot be set here, or an empty string."""
    if shutil.which("nft") is None:
        return "nftables' nft is not installed (apt-get install nftables)"
    return ""


def _netns_names() -> list[str]:
    try:
        return sorted(p.name for p in NETNS_DIR.iterdir())
    except OSError:
        return []


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _stop_processes_in(netns: str) -> None:
    """Kill what still runs in ``netns`` (a namespace of ours): a namespace with a
    process in it outlives ``ip netns del``."""
    try:
        pids = [int(p) for p in _run(["ip", "netns", "pids", netns]).split()]
    except RuntimeError:
        return
    for pid in pids:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)


def _delete_netns(netns: str) -> None:
    _stop_processes_in(netns)
    with contextlib.suppress(RuntimeError):
        _run(["ip", "netns", "del", netns])


def remove_stale_networks() -> list[str]:
    """Remove the namespaces of networks whose creating process is gone (a test that was
    SIGKILLed); return their names."""
    stale = []
    for name in _netns_names():
        parts = name.split("-")
        if len(parts) >= 3 and parts[0] == NAME_PREFIX and parts[1].isdigit():
            if not _pid_alive(int(parts[1])):
                _delete_netns(name)
                stale.append(name)
    return stale


def _machine_networks() -> list[ipaddress.IPv4Network]:
    """Every IPv4 route destination and interface network of this namespace."""
    networks = []
    for command in (["ip", "-4", "-j", "route", "show", "table", "all"],
                    ["ip", "-4", "-j", "addr", "show"]):
        try:
            entries = json.loads(_run(command) or "[]")
        except (RuntimeError, ValueError):
            continue
        for entry in entries:
            targets = [entry.get("dst", "")]
            targets += [f"{a['local']}/{a['prefixlen']}" for a in entry.get("addr_info", [])]
            for target in targets:
                if target and target != "default":
                    with contextlib.suppress(ValueError):
                        networks.append(ipaddress.ip_network(target, strict=False))
    return networks


def free_subnet(taken: Sequence[ipaddress.IPv4Network] | None = None
                ) -> ipaddress.IPv4Network:
    """A random ``10.x.y.0/24`` that overlaps none of ``taken`` (default: this machine's
    routes and addresses)."""
    taken = _machine_networks() if taken is None else taken
    for _ in range(1000):
        candidate = ipaddress.ip_network(
            f"10.{secrets.randbelow(256)}.{secrets.randbelow(256)}.0/24")
        if not any(candidate.overlaps(other) for other in taken):
            return candidate
    raise HostsUnavailable("no free 10.x.y.0/24 subnet: every one overlaps a route")


def _port(host: str, kind: str = "p") -> str:
    """A switch-side link name for ``host`` (at most 15 characters, Linux's limit)."""
    return f"{kind}-{host}"[:15]


class HostNetwork:
    """Hosts named ``names`` on one bridge; a context manager (module docstring).

    ``delays_s`` maps a host's name to the delay, s, added to each frame in each direction
    on its link (a relay, ``tools/delay_relay.py``), at ``relay_priority`` (``SCHED_FIFO``,
    0 for the default policy). Names are short identifiers (letters, digits, ``_``).
    """

    def __init__(self, names: Sequence[str], delays_s: Mapping[str, float] | None = None,
                 relay_priority: int = RELAY_PRIORITY) -> None:
        if len(set(names)) != len(names) or not names:
            raise ValueError(f"host names must be distinct and at least one: {list(names)}")
        for name in names:
            if not name.replace("_", "").isalnum() or len(name) > 12:
                raise ValueError(f"host name {name!r}: letters, digits and _, at most 12")
        self.delays_s = dict(delays_s or {})
        unknown = set(self.delays_s) - set(names)
        if unknown:
            raise ValueError(f"delays for hosts that are not in the network: {sorted(unknown)}")
        self.names = list(names)
        self.relay_priority = relay_priority
        self.token = f"{NAME_PREFIX}-{os.getpid()}-{secrets.token_hex(3)}"
        self.switch = f"{self.token}-{SWITCH}"
        self.subnet: ipaddress.IPv4Network | None = None
        self.hosts: dict[str, Host] = {}
        self._made: list[str] = []
        self._relay: subprocess.Popen | None = None
        self.relay_note = ""

    # --- making and removing ----------------------------------------------------------

    def __enter__(self) -> HostNetwork:
        reason = unavailable_reason()
        if reason:
            raise HostsUnavailable(reason)
        remove_stale_networks()
        try:
            self._build()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def _add_netns(self, netns: str) -> None:
        _run(["ip", "netns", "add", netns])
        self._made.append(netns)
        # No IPv6: its router solicitations and address probes would be the links'
        # only traffic besides ours.
        for key in ("all", "default"):
            self._sysctl(netns, f"net.ipv6.conf.{key}.disable_ipv6", "1")
        _run(["ip", "-n", netns, "link", "set", "lo", "up"])

    @staticmethod
    def _sysctl(netns: str, key: str, value: str) -> None:
        path = "/proc/sys/" + key.replace(".", "/")
        _run(["ip", "netns", "exec", netns, "sh", "-c", f"echo {value} > {path}"])

    def _build(self) -> None:
        self.subnet = free_subnet()
        addresses = self.subnet.hosts()
        self._add_netns(self.switch)
        sw = ["ip", "-n", self.switch]
        _run([*sw, "link", "add", BRIDGE, "type", "bridge", "stp_state", "0",
              "mcast_snooping", "0"])
        _run([*sw, "link", "set", BRIDGE, "up"])
        relayed = []
        for name in self.names:
            host = Host(name, f"{self.token}-{name}", str(next(addresses)))
            self._add_netns(host.netns)
            _run([*sw, "link", "add", _port(name), "type", "veth", "peer", "name", HOST_LINK,
                  "netns", host.netns])
            if name in self.delays_s:
                # p-<host> -- relay -- q-<host> == r-<host> on the bridge.
                _run([*sw, "link", "add", _port(name, "q"), "type", "veth", "peer", "name",
                      _port(name, "r")])
                _run([*sw, "link", "set", _port(name, "r"), "master", BRIDGE, "up"])
                for link in (_port(name), _port(name, "q")):
                    _run([*sw, "link", "set", link, "promisc", "on", "up"])
                relayed.append(name)
            else:
                _run([*sw, "link", "set", _port(name), "master", BRIDGE, "up"])
            hn = ["ip", "-n", host.netns]
            _run([*hn, "addr", "add", f"{host.address}/{self.subnet.prefixlen}", "dev",
                  HOST_LINK])
            _run([*hn, "link", "set", HOST_LINK, "up"])
            _run([*hn, "route", "add", MULTICAST_ROUTE, "dev", HOST_LINK])
            self.hosts[name] = host
        if relayed:
            for host in self.hosts.values():
                _run([*host.prefix, sys.executable, "-m", RELAY_MODULE,
                      "--software-checksums", HOST_LINK])
            self._start_relay(relayed)

    def _start_relay(self, names: Sequence[str]) -> None:
        command = ["ip", "netns", "exec", self.switch, sys.executable, "-m",
                   RELAY_MODULE, "--priority",
                   str(self.relay_priority)]
        for name in names:
            command += ["--pair", f"{_port(name)},{_port(name, 'q')},{self.delays_s[name]!r}"]
        self._relay = subprocess.Popen(command, stdout=subprocess.PIPE,
                                       stderr=subprocess.STDOUT, text=True)
        ready, _, _ = select.select([self._relay.stdout], [], [], COMMAND_TIMEOUT_S)
        line = self._relay.stdout.readline() if ready else ""
        if not line.startswith(RELAY_READY):
            rest = "" if self._relay.poll() is None else self._relay.stdout.read()
            raise RuntimeError(f"the delay relay did not start: {line}{rest}".strip())
        self.relay_note = line[len(RELAY_READY):].strip()

    def close(self) -> None:
        """Stop the relay and every process left in the network, and remove each
        namespace made (with its links, bridge and nftables tables). A second SIGINT
        waits until this is done. Raises ``RuntimeError`` if a namespace remains."""
        in_main = threading.current_thread() is threading.main_thread()
        # Signal masks are per thread, and Python takes SIGINT in the main one.
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT}) if in_main else None
        try:
            if self._relay is not None:
                self._relay.terminate()
                try:
                    self._relay.communicate(timeout=COMMAND_TIMEOUT_S)
                except subprocess.TimeoutExpired:
                    self._relay.kill()
                    self._relay.communicate(timeout=COMMAND_TIMEOUT_S)
                self._relay = None
            for netns in reversed(self._made):
                _delete_netns(netns)
            left = sorted(set(self._made) & set(_netns_names()))
            self._made = []
        finally:
            if mask is not None:
                signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        if left:
            raise RuntimeError(f"network namespaces left after clean-up: {left}")

    # --- the links ---------------------------------------------------------------------

    def host(self, name: str) -> Host:
        return self.hosts[name]

    def counters(self, name: str) -> LinkCounters:
        """``name``'s link counters, from its own namespace."""
        info = json.loads(_run(["ip", "-n", self.hosts[name].netns, "-s", "-j", "link",
                                "show", HOST_LINK]))[0]["stats64"]
        return LinkCounters(info["rx"]["packets"], info["tx"]["packets"],
                            info["rx"]["bytes"], info["tx"]["bytes"])

    def _bridge_port(self, name: str) -> str:
        """``name``'s port on the bridge (the relay's far side for a delayed host)."""
        return _port(name, "r" if name in self.delays_s else "p")

    def _loss_table(self, name: str) -> str:
        return f"{LOSS_TABLE}_{name}"

    def set_loss(self, name: str, percent: float) -> None:
        """Drop ``percent`` % of the IPv4 packets at random in each direction of
        ``name``'s link, at the bridge (nftables ``numgen random``, as a lossy wire would:
        the sender sees no error); 0 removes the loss. ARP passes: a lost ARP frame is
        retried only after a second, which would stall the loop that long."""
        if not 0.0 <= percent <= 100.0:
            raise ValueError(f"loss must be 0 to 100 %, got {percent}")
        nft = ["ip", "netns", "exec", self.switch, "nft"]
        table = self._loss_table(name)
        with contextlib.suppress(RuntimeError):
            _run([*nft, "delete", "table", "bridge", table])
        if percent == 0.0:
            return
        drop = f"ether type ip numgen random mod 10000 < {round(percent * 100)} counter drop"
        port = self._bridge_port(name)
        _run([*nft, "-f", "-"], stdin=f"""
table bridge {table} {{
  chain forward {{ type filter hook forward priority 0; policy accept;
    iifname "{port}" {drop};
    oifname "{port}" {drop}; }}
}}
""")

    def dropped(self, name: str) -> int:
        """Packets ``set_loss`` dropped on ``name``'s link so far (both directions)."""
        return self._dropped_by(self._loss_table(name))

    def block_multicast(self) -> None:
        """Drop every IPv4 multicast packet at the bridge, as networks that do not carry
        multicast do: DDS's default discovery then finds no one (its static peers
        still do)."""
        _run(["ip", "netns", "exec", self.switch, "nft", "-f", "-"], stdin=f"""
table bridge {MULTICAST_TABLE} {{
  chain forward {{ type filter hook forward priority 0; policy accept;
    ip daddr {MULTICAST_ROUTE} counter drop; }}
}}
""")

    def multicast_dropped(self) -> int:
        """Multicast packets ``block_multicast`` dropped so far."""
        return self._dropped_by(MULTICAST_TABLE)

    def _dropped_by(self, table: str) -> int:
        listing = json.loads(_run(["ip", "netns", "exec", self.switch, "nft", "-j", "list",
                                   "table", "bridge", table]))
        return sum(expr["counter"]["packets"]
                   for item in listing["nftables"] if "rule" in item
                   for expr in item["rule"]["expr"] if "counter" in expr)

    def cut(self, name: str) -> None:
        """Take ``name``'s link down at the switch: nothing passes until ``restore``."""
        _run(["ip", "-n", self.switch, "link", "set", _port(name), "down"])

    def restore(self, name: str) -> None:
        _run(["ip", "-n", self.switch, "link", "set", _port(name), "up"])

