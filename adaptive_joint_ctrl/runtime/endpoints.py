"""Publishers and subscriptions from the names of ``interface.topics``: its ``Qos`` as an
rclpy ``QoSProfile`` and its type names as message classes.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from adaptive_joint_ctrl.interface.topics import Qos, Topic


def qos_profile(qos: Qos, depth: int | None = None) -> QoSProfile:
    """``qos`` as rclpy's profile; ``depth`` replaces its depth (a record writer's
    ``record_depth``, a collector that keeps a whole run)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST,
                      depth=qos.depth if depth is None else depth,
                      reliability=(ReliabilityPolicy.BEST_EFFORT if qos.best_effort
                                   else ReliabilityPolicy.RELIABLE),
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if qos.transient_local
                                  else DurabilityPolicy.VOLATILE))


def message_class(type_name: str) -> type:
    """The Python message class of ``pkg/msg/Type``."""
    package, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def publisher(node: Node, topic: Topic, depth: int | None = None,
              name: str | None = None) -> Any:
    """A publisher of ``topic`` offering its QoS (``name`` replaces its name: a per-joint
    private topic of a node that serves several joints)."""
    return node.create_publisher(message_class(topic.type_name), name or topic.name,
                                 qos_profile(topic.qos, depth))


def subscription(node: Node, topic: Topic, callback: Callable[[Any], None],
                 qos: Qos | None = None, depth: int | None = None, name: str | None = None,
                 raw: bool = False) -> Any:
    """A subscription to ``topic`` with ``qos`` (default: what its publisher offers)."""
    return node.create_subscription(message_class(topic.type_name), name or topic.name,
                                    callback, qos_profile(qos or topic.qos, depth), raw=raw)
