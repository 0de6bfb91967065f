"""The arm models by name, as scenario files and the nodes' ``model`` parameter choose them.

- ``puma560_2link``: the thesis's plant, joints 2 and 3 of the PUMA 560 as a vertical
  two-link arm (eq. 4.1, ``plant_sim.model.Puma560TwoLink``); the default.
- ``puma560``: the whole six-joint PUMA 560 on Pinocchio (``plant_sim.puma560.Puma560``),
  Corke & Armstrong-Helouvry's table with the rotors' armature.
- ``ur5``, ``panda``: the arms of the ``example-robot-data`` package, read from their
  URDFs (``plant_sim.urdf_arm``; the Panda's fingers locked at 0).
- a path to any URDF file (``*.urdf``) of a serial chain of revolute joints.

Each kind takes only its own options, and refuses the other's: the two-link arm its
eq. 4.1 constants (``params``) and joint names; the six-joint and the URDF arms their
payload position (``payload_offset``, m in frame {6} or in the URDF arm's payload frame)
and their joint friction (``friction``: the table's, or the URDF's damping and Coulomb
friction); the URDF arms also their armature where the file gives none (``armature``,
kg m^2) and the joints to lock (``locked_joints``; a path only: a known arm's are
fixed). ``engine="mujoco"`` steps any arm but the two-link one in MuJoCo
(``plant_sim.mujoco_engine``). Pinocchio is imported only when a Pinocchio arm is built.

The nodes' ``model`` parameter names a URDF path's arm ``urdf`` (``URDF_PATH_MODEL``), the
file in a parameter of its own: a ROS parameter's choices cannot state "or a path".
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from plant_sim.model import ArmModel, Puma560Params, Puma560TwoLink, compiled_step_available

MODEL_KINDS = ("puma560_2link", "puma560", "ur5", "panda")
URDF_ARMS = ("ur5", "panda")
ENGINES = ("pinocchio", "mujoco")
DEFAULT_ENGINE = "pinocchio"
DEFAULT_MODEL = "puma560_2link"
URDF_PATH_MODEL = "urdf"
TWO_LINK_JOINT_NAMES = ("shoulder", "elbow")
NO_OFFSET = (0.0, 0.0, 0.0)


def model_joint_names(kind: str) -> tuple[str, ...]:
    """The joint names a model of ``kind`` has by default, in state order."""
    _check_kind(kind)
    if kind == "puma560":
        from plant_sim.puma560 import JOINT_NAMES
        return JOINT_NAMES
    if kind != DEFAULT_MODEL:
        return build_arm_model(kind).joint_names
    return TWO_LINK_JOINT_NAMES


def is_urdf_path(kind: str) -> bool:
    """Whether ``kind`` names a URDF file rather than a known model."""
    return kind not in MODEL_KINDS and kind.endswith(".urdf")


def has_compiled_step(kind: str) -> bool:
    """Whether a model of ``kind`` has a compiled held step here (the two-link arm's
    ``plant_sim._puma_rk4``, where it was built; Pinocchio and MuJoCo are compiled
    already). ``kind`` may be the nodes' ``URDF_PATH_MODEL``."""
    if kind == URDF_PATH_MODEL:
        return False
    _check_kind(kind)
    return kind == "puma560_2link" and compiled_step_available()


def build_arm_model(kind: str = DEFAULT_MODEL, joint_names: Sequence[str] | None = None,
                    params: Mapping[str, float] | None = None,
                    payload_offset: Sequence[float] = NO_OFFSET,
                    friction: bool = False, armature: float | Mapping[str, float] | None = None,
                    locked_joints: Mapping[str, float] | None = None,
                    engine: str = DEFAULT_ENGINE, joint_limits: bool = False) -> ArmModel:
    """The arm model ``kind`` with its options; ``ValueError`` names a misfit option.

    Parameters
    ----------
    kind : {"puma560_2link", "puma560", "ur5", "panda"} or str
        Which arm, or the path of a URDF file (``*.urdf``).
    joint_names : sequence of str, optional
        The model's own names by default. The two-link arm takes any two; the six-joint
        arm and the URDF arms only their own (``plant_sim.puma560.JOINT_NAMES``, the URDF's).
    params : mapping of str to float, optional
        ``Puma560Params`` fields (eq. 4.1 constants, SI); two-link arm only.
    payload_offset : sequence of float, shape (3,)
        Payload position in frame {6} (six-joint arm) or the URDF arm's payload frame, m.
    friction : bool
        The table's joint friction (six-joint arm), the URDF's damping and Coulomb
        friction (URDF arms); the two-link arm's friction is part of eq. 4.1, in
        ``params``.
    armature : float or mapping of str to float, optional
        URDF arms: armature of the joints the file gives none, kg m^2 (default: the known
        arm's, ``plant_sim.urdf_arm.ARM_CONFIGS``; 0 for a path).
    locked_joints : mapping of str to float, optional
        A URDF path only: joints to lock, at these positions (rad or m).
    engine : {"pinocchio", "mujoco"}
        What integrates the arm: this package's RK4 on Pinocchio, or MuJoCo's RK4.
    joint_limits : bool
        MuJoCo engine only: its joint limit constraints at the model's position limits.
    """
    _check_kind(kind)
    if engine not in ENGINES:
        raise ValueError(f"unknown plant engine {engine!r}; known: {list(ENGINES)}")
    if joint_limits and engine != "mujoco":
        raise ValueError("joint_limits are MuJoCo's constraints: they need engine mujoco")
    if kind != DEFAULT_MODEL and kind != "puma560":
        if params:
            raise ValueError(f"params {sorted(params)} are eq. 4.1 constants of "
                             f"puma560_2link; the {kind} model takes none")
        arm = _urdf_model(kind, payload_offset, friction, armature, locked_joints)
        _check_names(kind, arm.joint_names, joint_names)
        return _with_engine(arm, engine, joint_limits)
    if armature is not None or locked_joints:
        raise ValueError("armature and locked_joints are options of the URDF arms")
    if kind == "puma560_2link":
        if engine != DEFAULT_ENGINE:
            raise ValueError("the puma560_2link model (eq. 4.1) has no rigid bodies for "
                             "MuJoCo: engine must be pinocchio")
        if tuple(payload_offset) != NO_OFFSET or friction:
            raise ValueError("payload_offset and friction are options of the puma560 model; "
                             "puma560_2link takes its constants in params")
        names = TWO_LINK_JOINT_NAMES if joint_names is None else tuple(joint_names)
        values = {k: float(v) for k, v in (params or {}).items()}
        return Puma560TwoLink(Puma560Params(**values), names)
    if params:
        raise ValueError(f"params {sorted(params)} are eq. 4.1 constants of puma560_2link; "
                         "the puma560 model takes none")
    from plant_sim.puma560 import JOINT_NAMES, Puma560
    _check_names(kind, JOINT_NAMES, joint_names)
    return _with_engine(Puma560(friction=bool(friction),
                                payload_offset=_offset(payload_offset)), engine, joint_limits)


def _offset(payload_offset: Sequence[float]) -> tuple[float, float, float]:
    offset = tuple(float(v) for v in payload_offset)
    if len(offset) != 3:
        raise ValueError(f"payload_offset needs 3 values (x, y, z in m), got {len(offset)}")
    return offset  # type: ignore[return-value]


def _check_names(kind: str, own: Sequence[str], given: Sequence[str] | None) -> None:
    if given is not None and tuple(given) != tuple(own):
        raise ValueError(f"the {kind} model's joints are {list(own)}, got {list(given)}")


def _urdf_model(kind: str, payload_offset: Sequence[float], friction: bool,
                armature: float | Mapping[str, float] | None,
                locked_joints: Mapping[str, float] | None) -> ArmModel:
    from plant_sim import urdf_arm
    offset = _offset(payload_offset)
    if kind in URDF_ARMS:
        if locked_joints:
            raise ValueError(f"the {kind} model locks its own joints "
                             f"({sorted(urdf_arm.ARM_CONFIGS[kind].locked_joints)}); "
                             "locked_joints is for a URDF path")
        return urdf_arm.known_arm(kind, bool(friction), offset, armature)
    return urdf_arm.UrdfArm(kind, locked_joints, 0.0 if armature is None else armature,
                            bool(friction), "", offset)


def _with_engine(arm: ArmModel, engine: str, joint_limits: bool) -> ArmModel:
    if engine == DEFAULT_ENGINE:
        return arm
    from plant_sim.mujoco_engine import MujocoArm
    return MujocoArm(arm, joint_limits)


def _check_kind(kind: str) -> None:
    if kind not in MODEL_KINDS and not is_urdf_path(kind):
        raise ValueError(f"unknown plant model {kind!r}; known: {list(MODEL_KINDS)} or the "
                         "path of a .urdf file")
