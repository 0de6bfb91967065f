"""Forward kinematics for display: every link's transform from the joint positions.

No rclpy here. ``ArmKinematics`` loads an arm's URDF into Pinocchio and gives, for joint
positions ``q``, the transform of every URDF joint (parent link to child link, fixed joints
included), the form of ``tf2_msgs/TFMessage`` and of robot_state_publisher's ``/tf`` and
``/tf_static``, and each link's origin in the base frame, for drawings.

Conventions: translations in m; quaternions ``(x, y, z, w)`` as ``geometry_msgs/Quaternion``,
unit norm, ``w >= 0``; angles in rad in ``q``, in ``joint_names``' order (the URDF's
movable joints' order unless given otherwise).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from plant_sim.model import ArmModel
from plant_sim.robot_description import urdf_for_model


@dataclass(frozen=True)
class LinkTransform:
    """One transform of the tree: the child link's frame in the parent link's frame.

    Attributes
    ----------
    parent, child : str
        URDF link names (tf frame ids).
    translation : tuple of float, shape (3,)
        Child origin in the parent frame, m.
    quaternion : tuple of float, shape (4,)
        Child orientation in the parent frame, ``(x, y, z, w)``.
    """

    parent: str
    child: str
    translation: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]


def _urdf_tree(urdf: str) -> tuple[str, tuple[tuple[str, str, str], ...]]:
    """``(root link, ((joint, parent, child), ...))`` in document order: the robot's own
    joints and links (a ``<transmission>`` names joints too)."""
    robot = ET.fromstring(urdf)
    joints = tuple((j.get("name"), j.find("parent").get("link"), j.find("child").get("link"))
                   for j in robot.findall("joint"))
    children = {child for _, _, child in joints}
    roots = [link.get("name") for link in robot.findall("link")
             if link.get("name") not in children]
    if len(roots) != 1:
        raise ValueError(f"a URDF tree has one root link, this one has {roots}")
    return roots[0], joints


class ArmKinematics:
    """Forward kinematics of the arm that a URDF describes (Pinocchio).

    Parameters
    ----------
    urdf : str
        The URDF document (``plant_sim.robot_description``'s text or a file's).
    joint_names : sequence of str, optional
        The order of ``q`` in every call: the URDF's movable joints in another order (a
        run's joint order). Default: the URDF's own order (``joint_names``).

    Raises
    ------
    ValueError
        ``joint_names`` are not the URDF's movable joints, or the URDF is not a tree.

    Not thread-safe: the Pinocchio data is shared by all calls.
    """

    def __init__(self, urdf: str, joint_names: Sequence[str] | None = None) -> None:
        self._urdf = urdf
        self._model = pin.buildModelFromXML(urdf)
        self._data = self._model.createData()
        movable = tuple(self._model.names)[1:]
        if self._model.nq != len(movable):
            raise ValueError(f"forward kinematics for display needs one coordinate per "
                             f"joint; {movable} have {self._model.nq}")
        names = movable if joint_names is None else tuple(joint_names)
        if sorted(names) != sorted(movable) or len(set(names)) != len(names):
            raise ValueError(f"the URDF's movable joints are {list(movable)}, got "
                             f"{list(names)}")
        self._names = names
        # q in the caller's order, picked into the model's.
        self._order = np.array([names.index(name) for name in movable], dtype=int)
        self._root, self._joints = _urdf_tree(urdf)
        links = {self._root} | {child for _, _, child in self._joints}
        self._frames = {name: self._model.getFrameId(name, pin.FrameType.BODY)
                        for name in links}
        missing = [name for name, fid in self._frames.items() if fid >= self._model.nframes]
        if missing:
            raise ValueError(f"Pinocchio found no body frame for links {missing}")
        self._link_names = tuple(sorted(links, key=lambda n: self._frames[n]))

    @classmethod
    def for_model(cls, model: ArmModel) -> ArmKinematics:
        """The kinematics of a plant model (``urdf_for_model``: the two-link or the
        six-joint PUMA 560, with the model's constants and joint names)."""
        return cls(urdf_for_model(model))

    @property
    def urdf(self) -> str:
        """The URDF document, as for ``/robot_description``."""
        return self._urdf

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Movable joints in ``q``'s order."""
        return self._names

    @property
    def root_link(self) -> str:
        """The tree's root link (the base frame of ``link_positions``)."""
        return self._root

    @property
    def link_names(self) -> tuple[str, ...]:
        """Every link, root first, parents before children."""
        return self._link_names

    def _update(self, q: Sequence[float]) -> None:
        q = np.asarray(q, dtype=float)
        if q.shape != (self._model.nq,):
            raise ValueError(f"q needs {self._model.nq} joint positions "
                             f"({list(self.joint_names)}), got shape {q.shape}")
        pin.framesForwardKinematics(self._model, self._data, q[self._order])

    def link_transforms(self, q: Sequence[float]) -> list[LinkTransform]:
        """One transform per URDF joint (one per link but the root), in document order.

        Parameters
        ----------
        q : sequence of float, shape (n,)
            Joint positions, rad, in ``joint_names`` order.

        Returns
        -------
        list of LinkTransform
            Parent link to child link; fixed joints give the same transform at every ``q``.
        """
        self._update(q)
        out = []
        for _, parent, child in self._joints:
            relative = self._relative(self._frames[parent], self._frames[child])
            out.append(LinkTransform(parent, child, _triple(relative.translation),
                                     _quaternion(relative.rotation)))
        return out

    def _relative(self, parent: int, child: int) -> pin.SE3:
        """The child frame in the parent frame from the joint's own placement (``liMi``),
        not from two world poses: a fixed offset stays the URDF's number to the bit."""
        model, data = self._model, self._data
        above, below = model.frames[parent], model.frames[child]
        if below.parentJoint == above.parentJoint:
            return above.placement.actInv(below.placement)
        if model.parents[below.parentJoint] == above.parentJoint:
            return above.placement.actInv(data.liMi[below.parentJoint] * below.placement)
        return data.oMf[parent].actInv(data.oMf[child])

    def link_poses(self, q: Sequence[float]) -> dict[str, pin.SE3]:
        """Every link's placement in the root link's frame (``pinocchio.SE3`` copies)."""
        self._update(q)
        return {name: pin.SE3(self._data.oMf[self._frames[name]]) for name in self._link_names}

    def link_positions(self, q: Sequence[float]) -> dict[str, np.ndarray]:
        """Every link's origin in the root link's frame, m, shape (3,) each."""
        self._update(q)
        return {name: self._data.oMf[self._frames[name]].translation.copy()
                for name in self._link_names}


def _triple(values: np.ndarray) -> tuple[float, float, float]:
    x, y, z = (float(v) for v in values)
    return (x, y, z)


def _quaternion(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """``(x, y, z, w)`` of a rotation matrix, normalised, ``w >= 0``."""
    quat = pin.Quaternion(rotation)
    quat.normalize()
    x, y, z, w = (float(v) for v in quat.coeffs())
    if w < 0.0:
        x, y, z, w = -x, -y, -z, -w
    return (x, y, z, w)
