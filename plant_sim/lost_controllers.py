"""Which controllers the plant waits for, named for its log lines and ``/diagnostics``:
the nodes that publish each joint's effort, as the graph shows them, and those that were
there at the start and are gone since; and the reference generator, when it is the node
that is gone (its presence's liveliness lease lapsed, runtime/lease_watch.py),
so that a controller waiting for its reference is not blamed alone."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rclpy.node import Node

from adaptive_joint_ctrl.interface import topics
from adaptive_joint_ctrl.output.exit_status import ExitStatus
from adaptive_joint_ctrl.runtime.diagnostics import NodeDiagnostics
from adaptive_joint_ctrl.runtime.lease_watch import LeaseWatch

REFERENCES_LOST = "references_lost"


class LostControllers:
    """The controllers of the plant's joints, and those it reported missing.

    Parameters
    ----------
    node : Node
        The plant: its graph queries name the publishers.
    joint_names : sequence of str
    effort_subs : sequence
        The plant's subscriptions to each joint's effort, in ``joint_names``' order.
    diagnostics : NodeDiagnostics
        Where the missing ones are said: ``lost_controllers`` and the ERROR message; a
        lapsed reference in ``lost_references`` and the fault ``references_lost``.
    time_s : callable
        The plant's sim time, s.
    """

    def __init__(self, node: Node, joint_names: Sequence[str], effort_subs: Sequence[Any],
                 diagnostics: NodeDiagnostics, time_s: Any) -> None:
        self._node = node
        self._joints = tuple(joint_names)
        self._subs = tuple(effort_subs)
        self._diagnostics = diagnostics
        # Who published each joint's effort when the run started, to name it once gone.
        self._sources: dict[str, list[str]] = {}
        self._lost: dict[str, str] = {}
        self._time_s = time_s
        # What the generator's lapse said, while it lasts.
        self._gone_reference = ""
        self._reference = LeaseWatch(node, topics.REFERENCE_PRESENCE, self._reference_changed)

    def note_sources(self) -> None:
        """Remember who publishes each joint's effort now (the run's start)."""
        self._sources = self.effort_publishers()

    def clear(self) -> None:
        """Forget the missing ones (a reset)."""
        self._lost = {}
        self._diagnostics.set_value("lost_controllers", "")

    def gone_references(self) -> str:
        """The reference generator that is gone, in words; empty if none."""
        return self._gone_reference

    def _reference_changed(self) -> None:
        watch = self._reference
        if watch.lost:
            text = (f"the reference generator {watch.gone} is gone (its liveliness lease on "
                    f"{watch.subscription.topic_name} lapsed at t = {self._time_s():.3f} s)")
            self._gone_reference = text
            self._diagnostics.count(REFERENCES_LOST)
            self._diagnostics.error_limited(REFERENCES_LOST, f"{text}: the controllers "
                                                             "bring its reference to rest")
            self._after_the_end(text)
        else:
            self._gone_reference = ""
            self._node.get_logger().info(f"{watch.subscription.topic_name} has a live "
                                         "publisher again")
        self._diagnostics.set_value("lost_references", self.gone_references())

    def _after_the_end(self, gone: str) -> None:
        """A generator's lapse seen after the run's end (it was killed near the end, or
        its stream left the graph first and the controllers came to rest without
        waiting): the run still lost its reference, and says so."""
        plant = self._node
        if not getattr(plant, "finished", False) or not getattr(plant, "end_message", ""):
            return
        message = f"{plant.end_message}; {gone}"
        self._diagnostics.set_error(message)
        plant.run_failure = (ExitStatus.NODE_FAILED, f"the run ended: {message}")
        plant.get_logger().error(f"after the run's end: {message}")

    def effort_publishers(self) -> dict[str, list[str]]:
        """The nodes publishing each joint's effort, by full name."""
        sources = {}
        for joint, sub in zip(self._joints, self._subs):
            infos = self._node.get_publishers_info_by_topic(sub.topic_name)
            sources[joint] = sorted(
                f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos)
        return sources

    def name(self, joints: Sequence[str]) -> str:
        """The controllers of ``joints``, named for a log line; one without a publisher
        any more is named as last seen, and said to be gone."""
        now = self.effort_publishers()
        parts = []
        for joint in joints:
            reference = self._reference
            if now[joint] and reference.lost:
                self._sources[joint] = now[joint]
                parts.append(f"{', '.join(now[joint])} ({joint}; its reference generator "
                             f"{reference.gone} is gone)")
            elif now[joint]:
                self._sources[joint] = now[joint]
                parts.append(f"{', '.join(now[joint])} ({joint})")
            else:
                known = ", ".join(self._sources.get(joint, [])) or "its controller"
                parts.append(f"{known} ({joint}; gone: {joint}/effort has no publisher)")
        return "; ".join(parts)

    def report(self, joints: Sequence[str], what: str, time_s: float) -> None:
        """Record and report the controllers of ``joints`` as missing at ``time_s`` (s)."""
        text = self.name(joints)
        for joint in joints:
            self._lost[joint] = text
        self._diagnostics.set_value("lost_controllers", " | ".join(
            sorted(set(self._lost.values()))))
        self._diagnostics.set_error(f"no effort from {text}: {what}")
        self._diagnostics.error_limited("lost", f"no effort from {text} within "
                                                f"effort_timeout at t = {time_s:.3f} s: {what}")
