"""The arm models by name, as scenario files and the nodes' ``model`` parameter choose them.

- ``puma560_2link``: the thesis's plant, joints 2 and 3 of the PUMA 560 as a vertical
  two-link arm (eq. 4.1, ``plant_sim.model.Puma560TwoLink``); the default.
- ``puma560``: the whole six-joint PUMA 560 on Pinocchio (``plant_sim.puma560.Puma560``),
  Corke & Armstrong-Helouvry's table with the rotors' armature.

Each kind takes only its own options, and refuses the other's: the two-link arm its
eq. 4.1 constants (``params``) and joint names; the six-joint arm its payload position
(``payload_offset``, m in frame {6}) and table friction (``friction``). Pinocchio is
imported only when a six-joint arm is built.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from plant_sim.model import ArmModel, Puma560Params, Puma560TwoLink, compiled_step_available

MODEL_KINDS = ("puma560_2link", "puma560")
DEFAULT_MODEL = "puma560_2link"
TWO_LINK_JOINT_NAMES = ("shoulder", "elbow")
NO_OFFSET = (0.0, 0.0, 0.0)


def model_joint_names(kind: str) -> tuple[str, ...]:
    """The joint names a model of ``kind`` has by default, in state order."""
    _check_kind(kind)
    if kind == "puma560":
        from plant_sim.puma560 import JOINT_NAMES
        return JOINT_NAMES
    return TWO_LINK_JOINT_NAMES


def has_compiled_step(kind: str) -> bool:
    """Whether a model of ``kind`` has a compiled held step here (the two-link arm's
    ``plant_sim._puma_rk4``, where it was built; Pinocchio is compiled already)."""
    _check_kind(kind)
    return kind == "puma560_2link" and compiled_step_available()


def build_arm_model(kind: str = DEFAULT_MODEL, joint_names: Sequence[str] | None = None,
                    params: Mapping[str, float] | None = None,
                    payload_offset: Sequence[float] = NO_OFFSET,
                    friction: bool = False) -> ArmModel:
    """The arm model ``kind`` with its options; ``ValueError`` names a misfit option.

    Parameters
    ----------
    kind : {"puma560_2link", "puma560"}
        Which arm.
    joint_names : sequence of str, optional
        The model's own names by default. The two-link arm takes any two; the six-joint
        arm only its own (``plant_sim.puma560.JOINT_NAMES``).
    params : mapping of str to float, optional
        ``Puma560Params`` fields (eq. 4.1 constants, SI); two-link arm only.
    payload_offset : sequence of float, shape (3,)
        Payload position in frame {6}, m; six-joint arm only.
    friction : bool
        The table's joint friction; six-joint arm only (the two-link arm's friction is
        part of eq. 4.1, in ``params``).
    """
    _check_kind(kind)
    if kind == "puma560_2link":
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
    if joint_names is not None and tuple(joint_names) != JOINT_NAMES:
        raise ValueError(f"the puma560 model's joints are {list(JOINT_NAMES)}, "
                         f"got {list(joint_names)}")
    offset = tuple(float(v) for v in payload_offset)
    if len(offset) != 3:
        raise ValueError(f"payload_offset needs 3 values (x, y, z in m), got {len(offset)}")
    return Puma560(friction=bool(friction), payload_offset=offset)


def _check_kind(kind: str) -> None:
    if kind not in MODEL_KINDS:
        raise ValueError(f"unknown plant model {kind!r}; known: {list(MODEL_KINDS)}")
