"""Whether a node is alive, before the graph says it is gone.

A process killed (SIGKILL) stays in the graph until its participant's lease runs out
(Fast DDS: 20 s), so its publishers still count. A node's presence publisher
(``presence_publisher``, on ``<node>/alive``) offers a liveliness lease (``LEASE_S``) and
is never written; a ``LeaseWatch`` sees it gone once the lease lapses. Fast DDS reports
a lapse only to a reader that requests a finite lease itself, and such a reader does not
match a publisher that offers none, which the watch ignores. The lease is not offered on
the streams themselves: a leased writer and its leased readers renew it on every sample,
which would cost every step of the loop.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from rclpy.duration import Duration
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import LivelinessPolicy, QoSProfile, ReliabilityPolicy

from adaptive_joint_ctrl.interface.topics import Topic
from adaptive_joint_ctrl.runtime.endpoints import message_class, qos_profile

# The liveliness lease a publisher offers, s: a killed process is seen gone this long
# after its last assertion (Fast DDS asserts an automatic lease several times in it).
LEASE_S = 1.0
# What the watch requests: any lease up to this matches.
WATCH_LEASE_S = 2.0 * LEASE_S


def presence_publisher(node: Node, topic: Topic) -> Any:
    """The publisher of ``topic`` (``interface.topics.presence``) offering the liveliness
    lease ``LEASE_S``, asserted by the process; it is never written."""
    qos = qos_profile(topic.qos)
    qos.liveliness = LivelinessPolicy.AUTOMATIC
    qos.liveliness_lease_duration = Duration(seconds=LEASE_S)
    return node.create_publisher(message_class(topic.type_name), topic.name, qos)


def _drop(_data: Any) -> None:
    """A presence topic carries nothing."""


class LeaseWatch:
    """Watches the leased publishers of ``topic`` (a ``presence`` topic) on ``node``;
    ``on_change()`` is called when one lapses or comes back."""

    def __init__(self, node: Node, topic: Topic,
                 on_change: Callable[[], None] | None = None) -> None:
        self._node = node
        self._topic = topic.name
        self._on_change = on_change
        self._lost = False
        self.gone = ""
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                         liveliness=LivelinessPolicy.AUTOMATIC,
                         liveliness_lease_duration=Duration(seconds=WATCH_LEASE_S))
        self.subscription = node.create_subscription(
            message_class(topic.type_name), topic.name, _drop, qos, raw=True,
            event_callbacks=SubscriptionEventCallbacks(liveliness=self._on_liveliness,
                                                       incompatible_qos=_drop))

    @property
    def lost(self) -> bool:
        """Whether every leased publisher the watch has seen let its lease lapse, and none
        is alive since: a lapsed publisher that leaves the graph later (its participant's
        lease ran out too) is still gone."""
        return self._lost

    def _on_liveliness(self, status: Any) -> None:
        was_lost = self._lost
        if status.alive_count > 0:
            self._lost = False
        elif status.not_alive_count > 0:
            self._lost = True
        if self.lost and not was_lost:
            self.gone = ", ".join(self._leased_publishers()) or f"the publisher of {self._topic}"
        elif not self.lost:
            self.gone = ""
        if self.lost != was_lost and self._on_change is not None:
            self._on_change()

    def _leased_publishers(self) -> list[str]:
        """The nodes the graph still shows publishing ``topic`` with a finite lease: the
        lapsed ones among them (a killed process is still listed)."""
        names = []
        for info in self._node.get_publishers_info_by_topic(self.subscription.topic_name):
            lease = info.qos_profile.liveliness_lease_duration.nanoseconds
            if 0 < lease <= WATCH_LEASE_S * 1e9 and not math.isinf(lease):
                names.append(f"{info.node_namespace.rstrip('/')}/{info.node_name}")
        return sorted(set(names))
