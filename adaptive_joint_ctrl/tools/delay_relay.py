"""A fixed delay on network links, in user space: each Ethernet frame that arrives on one
interface of a pair leaves on the other ``delay_s`` later, in both directions.

The kernel here has no ``netem`` qdisc, so ``tools/netns_hosts.py`` puts this relay
between a host's link and the bridge (it runs in the switch's namespace). It reads and
writes whole frames on raw packet sockets, so everything the link carries passes,
multicast and ARP included, in order. A frame waits in one heap ordered by the time it is
due; a frame that cannot be sent (the link is down: a partition) is counted and dropped,
as the wire would drop it.

    python -m adaptive_joint_ctrl.tools.delay_relay --pair p-shoulder,q-shoulder,0.002

It prints ``delay_relay: ready`` once every socket is bound, and on SIGINT or SIGTERM a
line of counters before it exits 0.

A packet socket sees a frame before the network card would fill in its checksums, and
on a virtual link nobody does: a relayed UDP datagram would arrive with a bad checksum
and be dropped. So every host whose frames can reach the relay computes them itself
(``--software-checksums eth0`` in its namespace, ``software_checksums``).
"""

from __future__ import annotations

import argparse
import array
import fcntl
import heapq
import itertools
import math
import os
import select
import signal
import socket
import struct
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass

# Linux's "every protocol" for packet sockets, and the packet type of a frame this host
# sent (if_packet.h): the relay's own frames come back to it as such and are skipped.
ETH_P_ALL = 0x0003
PACKET_OUTGOING = 4
# Larger than any frame of a 1500-byte MTU link (a relayed link has no offloads that
# would merge frames, but a frame too large for the buffer would be cut silently).
MAX_FRAME = 65536
RECEIVE_BUFFER = 4 * 1024 * 1024
# ethtool's ioctl and its "set transmit checksum offload" command (linux/sockios.h,
# linux/ethtool.h); struct ifreq is 40 bytes on 64-bit Linux.
SIOCETHTOOL = 0x8946
ETHTOOL_STXCSUM = 0x17
IFREQ_SIZE = 40
# The longest the loop sleeps with nothing due, s (it wakes for stop signals).
IDLE_WAIT_S = 0.2


@dataclass(frozen=True)
class Pair:
    """Two interfaces and the delay, s, each frame gets from one to the other."""

    first: str
    second: str
    delay_s: float


def parse_pair(text: str) -> Pair:
    """``FIRST,SECOND,DELAY_S`` (for argparse)."""
    try:
        first, second, delay = text.split(",")
        delay_s = float(delay)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"a pair is FIRST,SECOND,DELAY_S, got {text!r}") from None
    if not (math.isfinite(delay_s) and 0.0 <= delay_s <= 10.0):
        raise argparse.ArgumentTypeError(f"delay must be 0 to 10 s, got {delay}")
    return Pair(first, second, delay_s)


def open_port(interface: str) -> socket.socket:
    """A non-blocking raw packet socket that takes every frame of ``interface``."""
    # Protocol 0 until bound: an unbound ETH_P_ALL socket would take every interface's.
    sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, 0)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER)
    sock.bind((interface, ETH_P_ALL))
    sock.setblocking(False)
    return sock


def software_checksums(interface: str) -> None:
    """Turn off ``interface``'s transmit checksum offload (``ethtool -K IF tx off``), so
    its frames leave with their checksums computed."""
    command = array.array("I", [ETHTOOL_STXCSUM, 0])  # struct ethtool_value: off
    request = struct.pack("16sP", interface.encode(), command.buffer_info()[0])
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        fcntl.ioctl(sock, SIOCETHTOOL, request.ljust(IFREQ_SIZE, b"\0"))


class DelayLine:
    """The relay's loop over ``pairs``; ``run`` until ``stop()`` is true."""

    def __init__(self, pairs: Sequence[Pair]) -> None:
        self.routes: dict[socket.socket, tuple[socket.socket, float]] = {}
        for pair in pairs:
            first, second = open_port(pair.first), open_port(pair.second)
            self.routes[first] = (second, pair.delay_s)
            self.routes[second] = (first, pair.delay_s)
        self.due: list[tuple[float, int, socket.socket, bytes]] = []
        self.order = itertools.count()
        self.relayed = 0
        self.lost = 0

    def run(self, stop) -> None:
        sockets = list(self.routes)
        while not stop():
            now = time.monotonic()
            wait = IDLE_WAIT_S if not self.due else max(0.0, self.due[0][0] - now)
            readable, _, _ = select.select(sockets, [], [], wait)
            now = time.monotonic()
            for sock in readable:
                self._take(sock, now)
            self._send_due(time.monotonic())

    def _take(self, sock: socket.socket, now: float) -> None:
        """Every frame waiting on ``sock``, queued for its other side."""
        target, delay_s = self.routes[sock]
        while True:
            try:
                frame, address = sock.recvfrom(MAX_FRAME)
            except BlockingIOError:
                return
            except OSError:  # the link went down under the read
                self.lost += 1
                return
            if address[2] == PACKET_OUTGOING:
                continue
            heapq.heappush(self.due, (now + delay_s, next(self.order), target, frame))

    def _send_due(self, now: float) -> None:
        while self.due and self.due[0][0] <= now:
            _, _, target, frame = heapq.heappop(self.due)
            try:
                target.send(frame)
                self.relayed += 1
            except OSError:  # link down (a partition), or its queue full
                self.lost += 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="delay_relay", description=__doc__.split("\n")[0])
    parser.add_argument("--pair", type=parse_pair, action="append", default=[],
                        metavar="FIRST,SECOND,DELAY_S",
                        help="relay frames between two interfaces with this delay (s)")
    parser.add_argument("--priority", type=int, default=0,
                        help="SCHED_FIFO priority (1-98), 0 for the default policy")
    parser.add_argument("--software-checksums", metavar="INTERFACE",
                        help="only turn off INTERFACE's transmit checksum offload, and exit")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.software_checksums:
        software_checksums(args.software_checksums)
        return 0
    if not args.pair:
        parser.error("at least one --pair")
    stopped: list[int] = []

    def on_stop(signum, _frame) -> None:
        stopped.append(signum)

    signal.signal(signal.SIGINT, on_stop)
    signal.signal(signal.SIGTERM, on_stop)
    note = ""
    if args.priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.priority))
        except PermissionError:
            note = f" (SCHED_FIFO {args.priority} refused: at the default policy)"
    line = DelayLine(args.pair)
    print(f"delay_relay: ready{note}", flush=True)
    line.run(lambda: bool(stopped))
    print(f"delay_relay: relayed {line.relayed} frames, lost {line.lost}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
