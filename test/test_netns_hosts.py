"""The network-host fixture (``tools/netns_hosts.py``) and its delay relay: what it makes
is gone afterwards however its block ends, its names and subnet are its own, and loss,
delay and a cut link do what they say. Needs root or CAP_NET_ADMIN (skipped otherwise)."""

from __future__ import annotations

import ipaddress
import os
import subprocess
import sys
import time

import pytest

from adaptive_joint_ctrl.tools import netns_hosts
from adaptive_joint_ctrl.tools.netns_hosts import (
    HostNetwork,
    free_subnet,
    nft_missing_reason,
    remove_stale_networks,
    unavailable_reason,
)

# A UDP echo: "serve PORT" answers every datagram but "-" ("count?" with the number of
# others it got); "ask ADDRESS PORT N TIMEOUT" sends N datagrams one at a time and prints
# how many came back and the shortest round trip, s; "send ADDRESS PORT N" sends N "-".
ECHO = """
import socket, sys, time
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
if sys.argv[1] == "serve":
    s.bind(("0.0.0.0", int(sys.argv[2])))
    print("serving", flush=True)
    got = 0
    while True:
        data, peer = s.recvfrom(2048)
        got += data != b"count?"
        if data != b"-":
            s.sendto(str(got).encode() if data == b"count?" else data, peer)
if sys.argv[1] == "send":
    for i in range(int(sys.argv[4])):
        s.sendto(b"-", (sys.argv[2], int(sys.argv[3])))
    sys.exit()
address, port, n, timeout = sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), float(sys.argv[5])
s.settimeout(timeout)
answered, shortest = 0, float("inf")
for i in range(n):
    sent = time.monotonic()
    s.sendto(str(i).encode(), (address, port))
    try:
        while s.recvfrom(2048)[0] != str(i).encode():
            pass
    except TimeoutError:
        continue
    answered += 1
    shortest = min(shortest, time.monotonic() - sent)
print(answered, shortest)
"""
PORT = 7777


@pytest.fixture(scope="module")
def reason() -> str:
    return unavailable_reason()


def network(reason: str, names=("a", "b"), delays_s=None) -> HostNetwork:
    if reason:
        pytest.skip(reason)
    return HostNetwork(list(names), delays_s)


def ours(net: HostNetwork) -> list[str]:
    return [n for n in netns_hosts._netns_names() if n.startswith(net.token)]


def serve(net: HostNetwork, host: str) -> subprocess.Popen:
    server = subprocess.Popen([*net.host(host).prefix, sys.executable, "-c", ECHO, "serve",
                               str(PORT)], stdout=subprocess.PIPE, text=True)
    assert server.stdout.readline().strip() == "serving"
    return server


def ask(net: HostNetwork, host: str, target: str, n: int, timeout_s: float = 0.5
        ) -> tuple[int, float]:
    done = subprocess.run([*net.host(host).prefix, sys.executable, "-c", ECHO, "ask",
                           net.host(target).address, str(PORT), str(n), str(timeout_s)],
                          capture_output=True, text=True, timeout=60, check=True)
    answered, shortest = done.stdout.split()
    return int(answered), float(shortest)


def test_the_hosts_reach_each_other_and_nothing_is_left(reason):
    with network(reason) as net:
        made = ours(net)
        assert len(made) == 3  # the switch and two hosts
        server = serve(net, "a")
        assert ask(net, "b", "a", 5)[0] == 5
        counters = net.counters("b")
        assert counters.tx_packets >= 5 and counters.rx_packets >= 5, counters
    # The server still ran in its namespace: it was stopped, and every namespace is gone.
    assert server.wait(timeout=10) is not None
    assert not ours(net)


@pytest.mark.parametrize("error", [RuntimeError, KeyboardInterrupt])
def test_an_exception_or_ctrl_c_in_the_block_still_removes_everything(reason, error):
    with pytest.raises(error):
        with network(reason, delays_s={"b": 0.001}) as net:
            assert len(ours(net)) == 3
            relay = net._relay
            raise error("in the block")
    assert not ours(net)
    assert relay.poll() is not None


def test_two_networks_have_their_own_names_and_subnets(reason):
    with network(reason) as first, network(reason) as second:
        assert first.token != second.token
        assert set(ours(first)).isdisjoint(ours(second))
        # The machine's own namespace got no link, address or route of theirs.
        for net in (first, second):
            assert not any(net.subnet.overlaps(n) for n in netns_hosts._machine_networks())


def test_the_subnet_avoids_every_route_of_the_machine():
    taken = [ipaddress.ip_network("10.0.0.0/9")]  # 10.0.0.0 to 10.127.255.255
    for _ in range(20):
        subnet = free_subnet(taken)
        assert subnet.subnet_of(ipaddress.ip_network("10.128.0.0/9")), subnet
    with pytest.raises(netns_hosts.HostsUnavailable):
        free_subnet([ipaddress.ip_network("10.0.0.0/8")])


def test_a_network_whose_creator_died_is_removed_by_the_next(reason):
    if reason:
        pytest.skip(reason)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    stale = f"{netns_hosts.NAME_PREFIX}-{dead.stdout.strip()}-dead00-a"
    subprocess.run(["ip", "netns", "add", stale], check=True)
    try:
        assert stale in remove_stale_networks()
        assert stale not in netns_hosts._netns_names()
    finally:
        subprocess.run(["ip", "netns", "del", stale], capture_output=True)
    # A network of a live process is not touched.
    with network(reason) as net:
        assert not set(remove_stale_networks()) & set(ours(net))
        assert len(ours(net)) == 3


def test_the_relay_adds_its_delay_each_way(reason):
    delay = 0.004
    with network(reason, delays_s={"b": delay}) as net:
        serve(net, "a")
        answered, shortest = ask(net, "b", "a", 10)
    assert answered == 10
    # A lower bound only: a frame can leave the relay late, never early.
    assert shortest >= 2 * delay, shortest


def test_loss_drops_what_its_counter_says(reason):
    if nft_missing_reason():
        pytest.skip(nft_missing_reason())
    sent = 200
    with network(reason) as net:
        server = serve(net, "a")
        assert ask(net, "b", "a", 1)[0] == 1  # ARP is done (and never dropped)
        net.set_loss("b", 30.0)
        subprocess.run([*net.host("b").prefix, sys.executable, "-c", ECHO, "send",
                        net.host("a").address, str(PORT), str(sent)], check=True, timeout=60)
        dropped = net.dropped("b")
        net.set_loss("b", 0.0)
        count = subprocess.run(
            [*net.host("b").prefix, sys.executable, "-c",
             "import socket, sys; s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); "
             "s.settimeout(5); s.sendto(b'count?', (sys.argv[1], int(sys.argv[2]))); "
             "print(s.recvfrom(64)[0].decode())", net.host("a").address, str(PORT)],
            capture_output=True, text=True, check=True, timeout=60).stdout
        server.kill()
    received = int(count) - 1  # less the first ask's
    assert 0 < dropped < sent and received == sent - dropped, (received, dropped)


def test_a_cut_link_carries_nothing_until_restored(reason):
    with network(reason, names=("a", "b", "c"), delays_s={"c": 0.001}) as net:
        serve(net, "a")
        for host in ("b", "c"):
            net.cut(host)
            assert ask(net, host, "a", 3, timeout_s=0.2)[0] == 0
            net.restore(host)
            started = time.monotonic()
            while ask(net, host, "a", 1, timeout_s=0.2)[0] == 0:
                assert time.monotonic() - started < 10, f"{host}'s link did not come back"
            assert ask(net, host, "a", 5)[0] == 5


def test_a_bad_network_is_refused_before_anything_is_made():
    before = netns_hosts._netns_names()
    for names, delays in ((["a", "a"], None), (["a", "b-c"], None), (["a"], {"x": 0.1})):
        with pytest.raises(ValueError):
            HostNetwork(names, delays)
    assert netns_hosts._netns_names() == before


def test_without_the_permission_the_reason_says_so(monkeypatch):
    monkeypatch.setattr(os, "geteuid", lambda: 1000)
    monkeypatch.setattr(netns_hosts, "_has_net_admin", lambda: False)
    assert unavailable_reason() == "ip netns needs root or CAP_NET_ADMIN"
