"""Forward kinematics for display against the arms' geometry computed another way: the
two-link arm's closed form, the six-joint arm's code-built Pinocchio model, and the
transforms composed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

pytest.importorskip("pinocchio")

from plant_sim.kinematics import ArmKinematics, LinkTransform  # noqa: E402
from plant_sim.model import Puma560Params, Puma560TwoLink  # noqa: E402
from plant_sim.puma560 import PUMA560_DH, Puma560  # noqa: E402

N_RANDOM = 20


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(4)


def rotation(quaternion) -> np.ndarray:
    """The rotation matrix of a unit quaternion ``(x, y, z, w)``."""
    x, y, z, w = quaternion
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def compose(transforms: list[LinkTransform], root: str) -> dict[str, np.ndarray]:
    """Each link's 4x4 pose in the root frame, chained from the parent-to-child list."""
    poses = {root: np.eye(4)}
    for t in transforms:
        step = np.eye(4)
        step[:3, :3] = rotation(t.quaternion)
        step[:3, 3] = t.translation
        poses[t.child] = poses[t.parent] @ step
    return poses


def test_two_link_flange_is_the_closed_form(rng):
    """Base x along the upper arm at q = 0, base z up: the tip at (l1 c1 + l2 c12, 0,
    h + l1 s1 + l2 s12), h the pedestal (the PUMA's d_1)."""
    p = Puma560Params()
    kin = ArmKinematics.for_model(Puma560TwoLink())
    assert kin.joint_names == ("shoulder", "elbow")
    assert kin.link_names == ("base_link", "upper_arm", "forearm", "flange")
    h = PUMA560_DH[0].d
    for _ in range(N_RANDOM):
        q1, q2 = rng.uniform(-math.pi, math.pi, 2)
        expected = {
            "upper_arm": (0.0, 0.0, h),
            "forearm": (p.l1 * math.cos(q1), 0.0, h + p.l1 * math.sin(q1)),
            "flange": (p.l1 * math.cos(q1) + p.l2 * math.cos(q1 + q2), 0.0,
                       h + p.l1 * math.sin(q1) + p.l2 * math.sin(q1 + q2)),
        }
        positions = kin.link_positions((q1, q2))
        poses = compose(kin.link_transforms((q1, q2)), kin.root_link)
        for link, xyz in expected.items():
            assert_allclose(positions[link], xyz, rtol=0, atol=1e-14)
            assert_allclose(poses[link][:3, 3], xyz, rtol=0, atol=1e-14)


def test_puma560_transforms_chain_to_the_code_model(rng):
    """One transform per non-root link, unit quaternions with w >= 0, chaining to the
    poses of the link frames and to Puma560's own payload point (built without URDF)."""
    arm = Puma560()
    kin = ArmKinematics.for_model(arm)
    for _ in range(N_RANDOM):
        q = rng.uniform(-math.pi, math.pi, 6)
        transforms = kin.link_transforms(q)
        assert [t.child for t in transforms] == list(kin.link_names[1:])
        for t in transforms:
            assert np.linalg.norm(t.quaternion) == pytest.approx(1.0, abs=1e-15)
            assert t.quaternion[3] >= 0.0
        poses = compose(transforms, kin.root_link)
        expected = kin.link_poses(q)
        for link, pose in poses.items():
            assert_allclose(pose, expected[link].homogeneous, rtol=0, atol=1e-13)
        assert_allclose(poses["flange"][:3, 3], arm.payload_position(q), rtol=0, atol=1e-13)


def test_q_may_come_in_another_joint_order():
    urdf = ArmKinematics.for_model(Puma560TwoLink()).urdf
    mine, swapped = ArmKinematics(urdf), ArmKinematics(urdf, ("elbow", "shoulder"))
    assert swapped.joint_names == ("elbow", "shoulder")
    assert swapped.link_transforms((-2.0, 1.0)) == mine.link_transforms((1.0, -2.0))
    for names in (("elbow",), ("elbow", "wrist"), ("elbow", "elbow")):
        with pytest.raises(ValueError, match="movable joints"):
            ArmKinematics(urdf, names)


def test_a_fixed_joint_does_not_move_and_bad_q_is_refused():
    kin = ArmKinematics.for_model(Puma560TwoLink())
    first, second = kin.link_transforms((0.0, 0.0)), kin.link_transforms((1.0, -2.0))
    assert first[-1] == second[-1]  # forearm -> flange, fixed
    assert first[0].translation == second[0].translation
    assert first[0].quaternion != second[0].quaternion
    with pytest.raises(ValueError, match="q needs 2 joint positions"):
        kin.link_transforms((0.0, 0.0, 0.0))


@pytest.mark.parametrize("lock", [(0.0, 0.0), (0.02, 0.03)])
def test_the_pandas_locked_fingers_are_fixed_where_they_are_locked(lock):
    """The plant's description of the Panda (fingers fixed at their lock, m) gives every
    link of the file, each where the file's own kinematics puts it with the fingers
    moved to the lock; a URDF arm's transmissions are not joints of its tree."""
    from plant_sim.models import build_arm_model
    from plant_sim.robot_description import locked_urdf, urdf_for_model

    arm = build_arm_model("panda")
    fingers = dict(zip(arm.locked_joints, lock))
    urdf = locked_urdf(arm.urdf, fingers) if any(lock) else urdf_for_model(arm)
    kin, full = ArmKinematics(urdf, arm.joint_names), ArmKinematics(arm.urdf)
    assert kin.link_names == full.link_names and len(kin.link_names) == 13
    q = [0.3, -0.5, 0.2, -2.0, 0.1, 1.7, 0.8]
    assert kin.link_transforms(q) == full.link_transforms([*q, *fingers.values()])
    ur5 = build_arm_model("ur5")
    assert len(ArmKinematics(urdf_for_model(ur5), ur5.joint_names).link_names) == 11
    with pytest.raises(ValueError, match="no joint 'hand'"):
        locked_urdf(arm.urdf, {"hand": 0.0})
