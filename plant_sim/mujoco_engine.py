"""MuJoCo as a second engine: the same arm, loaded by MuJoCo from its URDF and stepped by
MuJoCo's RK4.

``MujocoArm`` wraps a Pinocchio arm (``plant_sim.urdf_arm.UrdfArm`` or
``plant_sim.puma560.Puma560``): every model query (mass matrix, gravity, inverse
dynamics, which the gain rule and computed torque use) is the Pinocchio arm's, but
``held_step_function``, the one thing ``PlantStepper`` integrates with, steps MuJoCo.

How the arm reaches MuJoCo
--------------------------
- MuJoCo's own URDF parser reads the file (``MjModel.from_xml_string``), with the
  ``<visual>`` and ``<collision>`` elements, ``<transmission>`` and ``<gazebo>`` stripped:
  no meshes are needed and no contact can occur. MuJoCo fuses the fixed joints into
  their parents, as Pinocchio does.
- Locked joints (the Panda's fingers) become fixed joints; MuJoCo can lock them only at
  0, so another lock position is refused.
- The six-joint PUMA's URDF (``plant_sim.puma560.urdf_text``) has inertias that MuJoCo's
  compiler refuses as not physical (link 1 has one principal moment only, link 3's break
  the triangle inequality). It compiles with a unit inertia on every link, and then every
  link gets the file's own mass and inertia back (``body_mass``, ``body_ipos``,
  ``body_inertia``, ``body_iquat``, read from the URDF text here), which MuJoCo's
  dynamics take as they are.
- Mapped one to one from the Pinocchio arm: the armature (``dof_armature``), the viscous
  damping of its friction (``dof_damping``, zero where friction is off), gravity with the
  scenario's scale (``opt.gravity``) and the payload, a point mass added to the last
  body's mass, centre of mass and inertia (``body_mass``, ``body_ipos``,
  ``body_inertia``, ``body_iquat``) at the Pinocchio arm's payload point. Coulomb friction
  becomes ``dof_frictionloss``, a constraint in MuJoCo and not the smooth ``sign(qd)`` of
  ``JointFriction``: the cross-check runs without it.
- The step: ``opt.integrator = RK4`` at ``period / substeps``, the torque held in
  ``qfrc_applied``.
- Joint limits: MuJoCo's limit constraints are off by default (the Pinocchio engine has
  none); ``joint_limits=True`` turns them on, so a joint stops at its URDF range.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ElementTree
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from plant_sim.model import HELD_STEP_IMPLEMENTATIONS, HeldStep, PlantConditions, Vector

STRIPPED_LINK_ELEMENTS = ("visual", "collision")
STRIPPED_ROBOT_ELEMENTS = ("transmission", "gazebo")


def mujoco_urdf(arm: Any) -> str:
    """The URDF text MuJoCo loads for ``arm`` (see the module docstring)."""
    from plant_sim.puma560 import Puma560
    from plant_sim.urdf_arm import UrdfArm
    if isinstance(arm, UrdfArm):
        root = ElementTree.parse(str(arm.urdf_path)).getroot()
        _lock(root, arm.locked_joints)
    elif isinstance(arm, Puma560):
        from plant_sim.puma560 import urdf_text
        root = ElementTree.fromstring(urdf_text(arm.links))
    else:
        raise ValueError(f"the mujoco engine takes a URDF arm or the puma560 model, not "
                         f"{type(arm).__name__}")
    for link in root.iter("link"):
        for tag in STRIPPED_LINK_ELEMENTS:
            for element in link.findall(tag):
                link.remove(element)
    for element in list(root):
        if element.tag in STRIPPED_ROBOT_ELEMENTS:
            root.remove(element)
    return ElementTree.tostring(root, encoding="unicode")


def _lock(root: ElementTree.Element, locked: dict[str, float]) -> None:
    for joint in root.iter("joint"):
        name = joint.get("name", "")
        if name in locked:
            if locked[name] != 0.0:
                raise ValueError(f"the mujoco engine locks joints at 0 only; {name} is "
                                 f"locked at {locked[name]}")
            joint.set("type", "fixed")


def arm_has_unphysical_inertia(arm: Any) -> bool:
    """Whether MuJoCo's compiler would refuse ``arm``'s inertias (the PUMA table's)."""
    from plant_sim.puma560 import Puma560
    return isinstance(arm, Puma560)


def _unit_inertias(urdf: str) -> str:
    root = ElementTree.fromstring(urdf)
    for inertial in root.iter("inertial"):
        inertial.find("mass").set("value", "1")
        inertia = inertial.find("inertia")
        for key, value in (("ixx", "1"), ("iyy", "1"), ("izz", "1"), ("ixy", "0"),
                           ("iyz", "0"), ("ixz", "0")):
            inertia.set(key, value)
    return ElementTree.tostring(root, encoding="unicode")


def file_inertias(urdf: str) -> dict[str, tuple[float, np.ndarray, np.ndarray]]:
    """Each link's mass, centre of mass and inertia matrix about it, in the link's frame,
    as the URDF text gives them (``<inertial>``: mass, origin xyz and rpy, six moments)."""
    out = {}
    for link in ElementTree.fromstring(urdf).iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        origin = inertial.find("origin")
        xyz = np.zeros(3) if origin is None else np.array(
            [float(v) for v in origin.get("xyz", "0 0 0").split()])
        rpy = (0.0, 0.0, 0.0) if origin is None else tuple(
            float(v) for v in origin.get("rpy", "0 0 0").split())
        e = inertial.find("inertia")
        ixx, iyy, izz, ixy, iyz, ixz = (float(e.get(k, "0")) for k in
                                        ("ixx", "iyy", "izz", "ixy", "iyz", "ixz"))
        local = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        rotation = _rpy_matrix(*rpy)
        mass = float(inertial.find("mass").get("value", "0"))
        out[link.get("name", "")] = (mass, xyz, rotation @ local @ rotation.T)
    return out


def _rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF's fixed-axis roll, pitch, yaw: ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return rz @ ry @ rx


class MujocoArm:
    """``arm`` with its held step done by MuJoCo; everything else is ``arm``'s.

    Parameters
    ----------
    arm : UrdfArm or Puma560
        The Pinocchio arm.
    joint_limits : bool
        MuJoCo's joint limit constraints on (the URDF's ranges).
    """

    engine = "mujoco"

    def __init__(self, arm: Any, joint_limits: bool = False) -> None:
        self._arm = arm
        urdf = mujoco_urdf(arm)
        if arm_has_unphysical_inertia(arm):
            self._mj = mujoco.MjModel.from_xml_string(_unit_inertias(urdf))
            self._restore_inertias(urdf)
        else:
            self._mj = mujoco.MjModel.from_xml_string(urdf)
        self._data = mujoco.MjData(self._mj)
        names = tuple(self._mj.joint(i).name for i in range(self._mj.njnt))
        if names != tuple(arm.joint_names) or self._mj.nv != arm.n_joints:
            raise ValueError(f"MuJoCo reads the joints {list(names)}, Pinocchio "
                             f"{list(arm.joint_names)}")
        self._body = int(self._mj.jnt_bodyid[self._mj.njnt - 1])
        self._rigid = (float(self._mj.body_mass[self._body]),
                       self._mj.body_ipos[self._body].copy(),
                       self._mj.body_inertia[self._body].copy(),
                       self._mj.body_iquat[self._body].copy())
        self._gravity = np.asarray(arm.gravity, dtype=float)
        self._mj.dof_armature[:] = np.asarray(arm.model.armature, dtype=float)
        friction = arm.friction
        self._mj.dof_damping[:] = 0.0 if friction is None else np.array(friction.viscous)
        self._mj.dof_frictionloss[:] = 0.0 if friction is None else np.array(friction.positive)
        self._mj.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        self._mj.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        if not joint_limits:
            self._mj.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
        self._conditions: PlantConditions | None = None
        self.joint_limits = joint_limits

    def _restore_inertias(self, urdf: str) -> None:
        """The file's masses and inertias in place of the unit ones it compiled with."""
        for name, (mass, com, inertia) in file_inertias(urdf).items():
            body = mujoco.mj_name2id(self._mj, mujoco.mjtObj.mjOBJ_BODY, name)
            if body < 0:
                raise ValueError(f"MuJoCo has no body {name} to give its inertia")
            moments, quat = _principal(inertia)
            self._mj.body_mass[body] = mass
            # The unit inertia's frame may have compiled as the body's own, a shortcut
            # that would ignore the restored orientation.
            self._mj.body_sameframe[body] = int(mujoco.mjtSameFrame.mjSAMEFRAME_NONE)
            self._mj.body_ipos[body] = com
            self._mj.body_inertia[body] = moments
            self._mj.body_iquat[body] = quat

    def __getattr__(self, name: str) -> Any:
        # Only reached for what MujocoArm does not define: the Pinocchio arm's queries.
        return getattr(self._arm, name)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self._arm.joint_names

    @property
    def n_joints(self) -> int:
        return self._arm.n_joints

    @property
    def pinocchio_arm(self) -> Any:
        return self._arm

    @property
    def urdf(self) -> str:
        """The arm's URDF document, its ``robot_description``: the Pinocchio arm's."""
        from plant_sim.robot_description import urdf_for_model
        return urdf_for_model(self._arm)

    @property
    def mujoco_model(self) -> mujoco.MjModel:
        """The MuJoCo model, under the conditions of the last step."""
        return self._mj

    def mass_matrix(self, q: Sequence[float], conditions: PlantConditions):
        return self._arm.mass_matrix(q, conditions)

    def bias_torque(self, q: Sequence[float], qd: Sequence[float],
                    conditions: PlantConditions) -> Vector:
        return self._arm.bias_torque(q, qd, conditions)

    def forward_dynamics(self, q: Sequence[float], qd: Sequence[float],
                         tau: Sequence[float], conditions: PlantConditions) -> Vector:
        return self._arm.forward_dynamics(q, qd, tau, conditions)

    def use(self, conditions: PlantConditions) -> None:
        """Put the payload and the gravity of ``conditions`` into the MuJoCo model."""
        if conditions == self._conditions:
            return
        mass, com, inertia = _with_point_mass(self._rigid, float(conditions.payload_kg),
                                              self._arm.payload_point)
        body = self._body
        self._mj.body_mass[body] = mass
        self._mj.body_ipos[body] = com
        moments, quat = _principal(inertia)
        self._mj.body_inertia[body] = moments
        self._mj.body_iquat[body] = quat
        self._mj.opt.gravity[:] = conditions.gravity_scale * self._gravity
        self._conditions = conditions

    def mujoco_mass_matrix(self, q: Sequence[float], conditions: PlantConditions
                           ) -> np.ndarray:
        """MuJoCo's own M(q) (armature included), shape (n, n), kg m^2."""
        self.use(conditions)
        self._data.qpos[:] = q
        mujoco.mj_forward(self._mj, self._data)
        full = np.zeros((self._mj.nv, self._mj.nv))
        mujoco.mj_fullM(self._mj, self._data, full)
        return full

    def mujoco_gravity_torque(self, q: Sequence[float], conditions: PlantConditions
                              ) -> np.ndarray:
        """MuJoCo's own gravity torque at rest, shape (n,), N m."""
        self.use(conditions)
        self._data.qpos[:] = q
        self._data.qvel[:] = 0.0
        mujoco.mj_forward(self._mj, self._data)
        return self._data.qfrc_bias.copy()

    def held_step_function(self, conditions: PlantConditions,
                           implementation: str = "auto") -> HeldStep:
        """``step(x, u, period, substeps)``: one control period of MuJoCo's RK4, ``u`` held.

        ``implementation`` is accepted for ``PlantStepper``'s sake (``compiled`` raises:
        MuJoCo is compiled already, there is no other step).
        """
        if implementation not in HELD_STEP_IMPLEMENTATIONS:
            raise ValueError(f"implementation must be one of {HELD_STEP_IMPLEMENTATIONS}, "
                             f"got {implementation!r}")
        if implementation == "compiled":
            raise RuntimeError("MujocoArm has no compiled step of this package's own: use "
                               "implementation='python' or 'auto'")
        n = self.n_joints
        model, data, use = self._mj, self._data, self.use

        def step(x: Sequence[float], u: Sequence[float], period: float,
                 substeps: int) -> Vector:
            if substeps < 1:
                raise ValueError(f"substeps must be >= 1, got {substeps}")
            if not period > 0.0:
                raise ValueError(f"period must be > 0 s, got {period}")
            use(conditions)
            model.opt.timestep = period / substeps
            data.qpos[:] = x[:n]
            data.qvel[:] = x[n:]
            data.qfrc_applied[:] = u
            for _ in range(substeps):
                mujoco.mj_step(model, data)
            state = tuple(data.qpos.tolist()) + tuple(data.qvel.tolist())
            if not all(math.isfinite(v) for v in state):
                raise ArithmeticError("MuJoCo's state is not finite")
            return state

        return step


def _with_point_mass(rigid: tuple, payload: float, point: np.ndarray
                     ) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, centre of mass and inertia matrix about it (body frame) of the body
    ``rigid`` (MuJoCo's mass, ipos, principal inertia, iquat) with a point mass added."""
    mass, com, moments, quat = rigid
    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, quat)
    rotation = rotation.reshape(3, 3)
    inertia = rotation @ np.diag(moments) @ rotation.T
    if payload == 0.0:
        return mass, com.copy(), inertia
    total = mass + payload
    centre = (mass * com + payload * point) / total
    for m, p in ((mass, com), (payload, point)):
        d = p - centre
        inertia = inertia + m * (float(d @ d) * np.eye(3) - np.outer(d, d))
    return total, centre, inertia


def _principal(inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Principal moments and the unit quaternion of the principal axes."""
    moments, axes = np.linalg.eigh(0.5 * (inertia + inertia.T))
    if np.linalg.det(axes) < 0.0:
        axes[:, 0] = -axes[:, 0]
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, axes.flatten())
    return moments, quat
