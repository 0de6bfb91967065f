"""A recorded run's bag shows the arm: ``bag_record`` records the plant's
``/robot_description`` and writes ``/tf`` from the recorded ``/joint_states``; the mcap
ROS 2 decoder (mcap-ros2-support, not rosbags) reads both back, ``/tf`` holds every link
at least at 50 Hz, and its last transforms are the forward kinematics of the last joint
positions. The Panda's locked fingers are links too: at their lock position."""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from numpy.testing import assert_allclose
from rclpy.parameter import Parameter

from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.interface.topics import PLANT_NODE
from adaptive_joint_ctrl.nodes.bag_record import BagRecorder
from adaptive_joint_ctrl.testing import scenario_nodes, spin_until
from plant_sim.kinematics import ArmKinematics

# The plant waits for a reader of each of its record topics (extra_subscribers).
RECORDED = ["/joint_states", "/applied_effort", "/disturbance", "/robot_description"]


def _record(scenario, context, executor, bag):
    # On sim time, as the bring-up records a lockstep run: bag time is the run's.
    recorder = BagRecorder(bag, "mcap", topics=RECORDED, context=context,
                           parameter_overrides=[Parameter("use_sim_time", value=True)])
    executor.add_node(recorder)
    nodes = scenario_nodes(scenario, context, {PLANT_NODE: {"extra_subscribers": 1}})
    for node in nodes.values():
        executor.add_node(node)
    plant = nodes[PLANT_NODE]
    n = scenario.timing.n_steps
    assert spin_until(executor, lambda: plant.finished
                      and recorder.message_counts().get("/joint_states") == n, 120.0), \
        recorder.message_counts()
    assert recorder.close() is None
    return plant


def file_links(urdf: str) -> set[str]:
    return {link.get("name") for link in ElementTree.fromstring(urdf).findall("link")}


@pytest.mark.parametrize("name", ["sim1_p1", "puma6_p1", "panda_p3", "ur5_p3"])
def test_the_bag_holds_the_urdf_and_the_transforms_of_every_link(name, context, executor,
                                                                 tmp_path):
    scenario = load_scenario(name, {"timing.duration_s": 0.3})
    bag = tmp_path / "bag"
    _record(scenario, context, executor, bag)
    messages: dict[str, list] = {topic: [] for topic in ("/tf", *RECORDED)}
    with open(bag / "bag.mcap", "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, message, msg in reader.iter_decoded_messages():
            assert channel.message_encoding == "cdr"
            messages[channel.topic].append((schema.name, message.log_time, msg))
    (schema, _, description), = messages["/robot_description"]
    assert schema == "std_msgs/msg/String"
    kinematics = ArmKinematics(description.data, scenario.joint_names)
    links = set(kinematics.link_names) - {kinematics.root_link}
    # A URDF arm's own file, its locked joints movable: every link of it, and the
    # transforms at the lock positions.
    source = getattr(scenario.model, "urdf", description.data)
    locked = getattr(scenario.model, "locked_joints", {})
    assert links == file_links(source) - {kinematics.root_link}
    tf = messages["/tf"]
    assert tf and all(s == "tf2_msgs/msg/TFMessage" for s, _, _ in tf)
    for _, _, msg in tf:
        assert {t.child_frame_id for t in msg.transforms} == links
    times = [t for _, t, _ in tf]
    gaps = [b - a for a, b in zip(times, times[1:])]
    assert max(gaps) <= 20_000_000  # 50 Hz at least
    _, last_time, last_state = messages["/joint_states"][-1]
    assert times[-1] == last_time  # the last state's transforms
    full = ArmKinematics(source, (*scenario.joint_names, *locked))
    expected = {t.child: t for t in full.link_transforms([*last_state.position,
                                                          *locked.values()])}
    for transform in tf[-1][2].transforms:
        want = expected[transform.child_frame_id]
        assert transform.header.frame_id == want.parent
        got = transform.transform
        assert_allclose([got.translation.x, got.translation.y, got.translation.z],
                        want.translation, rtol=0, atol=1e-12)
        assert_allclose([got.rotation.x, got.rotation.y, got.rotation.z, got.rotation.w],
                        want.quaternion, rtol=0, atol=1e-12)
