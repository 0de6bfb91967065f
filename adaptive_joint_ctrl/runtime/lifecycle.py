"""Managed (lifecycle) nodes: configuring and activating one from its own start-up, as its
``autostart`` parameter asks.
"""

from __future__ import annotations

from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn


def autostart(node: LifecycleNode) -> None:
    """Take ``node`` from ``unconfigured`` through ``inactive`` to ``active``.

    Raises
    ------
    ValueError
        When a transition does not succeed: the node refuses to start (exit status 2).
    """
    for name, trigger in (("configure", node.trigger_configure),
                          ("activate", node.trigger_activate)):
        result = trigger()
        if result != TransitionCallbackReturn.SUCCESS:
            raise ValueError(f"autostart: the {name} transition ended in {result.to_label()}")
