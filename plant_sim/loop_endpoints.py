"""The plant's loop endpoints, on either interface, and what of them the first step
still waits for; and its ros2_control input: a ``JointGroupEffortController``'s
``effort_controller/commands`` (``std_msgs/Float64MultiArray``, every joint's effort in
the plant's joint order), as the gatherer ``effort_command_mux`` publishes it
(docs/ros2_control.md).

The command has no stamp: it answers the awaited state. In lockstep the gatherer
publishes exactly one per state, in stamp order, and the plant steps on it; in realtime
the newest command of a period is applied, as on a ros2_control arm.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from adaptive_joint_ctrl.interface import conversions, topics
from adaptive_joint_ctrl.interface.conversions import BadInput
from adaptive_joint_ctrl.interface.params_files import ROS2_CONTROL
from adaptive_joint_ctrl.runtime.endpoints import publisher, subscription


def on_ros2_control(interface: str) -> bool:
    """Whether the plant's ``interface`` parameter asks for the ros2_control interface."""
    return interface == ROS2_CONTROL


def loop_endpoints(plant: Any, on_serialized_effort: Callable[[str, bytes], None]
                   ) -> tuple[list[Any], list[Any]]:
    """The plant's loop endpoints: each joint's state publisher and each joint's effort
    subscription. On the ros2_control interface there is no per-joint state (the
    controllers read ``joint_states``) and one command carries every joint's effort, so
    each joint's effort source is the command's subscription."""
    if plant.ros2_control:
        return [], [EffortCommands(plant).subscription] * len(plant.joint_names)
    # Taken serialized: the per-step effort is read without building its message.
    return ([publisher(plant, topics.joint_state(j)) for j in plant.joint_names],
            [subscription(plant, topics.effort(j),
                          lambda data, j=j: on_serialized_effort(j, data),
                          topics.CONTROL_INPUT, raw=True) for j in plant.joint_names])


def missing_endpoints(plant: Any, extra: int, effort_subs: Sequence[Any],
                      joint_pubs: Sequence[Any], records: Sequence[Any]) -> list[str]:
    """What the first step still waits for: a publisher of each joint's effort source, a
    reader of each joint's state, and ``extra`` readers (a recorder, the bring-up's
    collector) of each record topic (``records``: ``joint_states``, ``applied_effort``,
    ``disturbance``), of ``joint_states`` one more per controller on the ros2_control
    interface, where every controller reads it: the plant's ``state_readers``, or one per
    joint where it is 0."""
    missing = [f"a publisher on {sub.topic_name}" for sub in dict.fromkeys(effort_subs)
               if sub.get_publisher_count() < 1]
    missing += [f"a reader of {pub.topic_name}" for pub in joint_pubs
                if pub.get_subscription_count() < 1]
    wanted = [extra + state_readers(plant) * plant.ros2_control, extra, extra]
    missing += [f"{n} readers of {pub.topic_name}" for n, pub in zip(wanted, records)
                if pub.get_subscription_count() < n]
    return missing


def state_readers(plant: Any) -> int:
    """The controllers of ``plant``'s arm that read ``joint_states`` on the ros2_control
    interface: its ``state_readers`` parameter, one per joint where that is 0."""
    readers = plant.get_parameter("state_readers").value
    return readers or len(plant.joint_names)


class EffortCommands:
    """The subscription to the command, feeding ``plant.take_effort`` (see the module
    docstring); ``plant`` is the ``PlantSimNode``."""

    def __init__(self, plant: Any) -> None:
        self._plant = plant
        self.subscription = subscription(plant, topics.effort_commands(), self._on_command,
                                         topics.CONTROL_INPUT)

    def _on_command(self, msg: Any) -> None:
        plant = self._plant
        try:
            efforts = conversions.parse_effort_command(msg, len(plant.joint_names))
        except BadInput as error:
            plant.diagnostics.bad_input(error.kind, f"effort command rejected: {error}")
            return
        stamp_ns = plant.awaiting_ns
        if stamp_ns is None:
            plant.diagnostics.bad_input(conversions.STALE_STAMP, "an effort command before "
                                        "the first state or after the run; ignored")
            return
        for joint, effort in zip(plant.joint_names, efforts):
            if plant.realtime:
                plant.efforts.pop(joint, None)  # the newest command of the period wins
            plant.take_effort(joint, stamp_ns, effort)
