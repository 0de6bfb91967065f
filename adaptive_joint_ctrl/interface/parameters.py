"""Every node's parameters, declared once as ``ParameterSpec``s (name, type, default,
description, range, choices, read-only), and ``refusal``: the checks a ROS descriptor
cannot state, which a node runs at start-up and on every ``ros2 param set`` after rclpy
has checked the type and range.

No rclpy here: ``adaptive_joint_ctrl.runtime.params`` declares a spec on a node, with its
descriptor; ``adaptive_joint_ctrl.interface.params_files`` writes the params files and
``adaptive_joint_ctrl.interface.doc_tables`` the parameter tables of
docs/ros_interface.md from the same specs. The laws' parameters come from the core's
``ParameterSpec`` lists (``law_types()`` and ``inertia_parameter_specs()``).
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

from adaptive_joint_ctrl.core.controllers import law_types
from adaptive_joint_ctrl.core.guard import JointLimits, bounds_specs
from adaptive_joint_ctrl.core.law import inertia_parameter_specs
from adaptive_joint_ctrl.core.params import (  # noqa: F401 - specs_by_name: the nodes'
    ParameterSpec,
    specs_by_name,
    specs_of,
)
from adaptive_joint_ctrl.core.sensors import MAX_SENSOR_SEED, VELOCITY_SOURCES
from adaptive_joint_ctrl.interface.topics import MAX_RECORD_DEPTH, TELEMETRY_DEPTH
from plant_sim.misses import MAX_MISS_SEED
from plant_sim.model import HELD_STEP_IMPLEMENTATIONS, Puma560Params
from plant_sim.models import (
    DEFAULT_ENGINE,
    DEFAULT_MODEL,
    ENGINES,
    MODEL_KINDS,
    NO_OFFSET,
    URDF_PATH_MODEL,
    model_joint_names,
)
from plant_sim.plant_config import default_joint_names
from plant_sim.stepper import EFFORT_APPLICATIONS

# 99 is left to the kernel's own real-time threads (watchdogs, migration), as
# realtime_tools does.
MAX_REALTIME_PRIORITY = 98
SAFE_ACTIONS = ("hold", "zero", "damping")
MODELS = (*MODEL_KINDS, URDF_PATH_MODEL)
TIMING_MODES = ("lockstep", "realtime")
REFERENCE_SOURCES = ("cycloid", "bag")
MODEL_KNOWLEDGE = ("exact", "nominal")
DEFAULT_JOINTS = model_joint_names(DEFAULT_MODEL)


def refusal(spec: ParameterSpec, value: Any) -> str:
    """Why ``value`` is not acceptable for ``spec`` beyond what its ROS descriptor
    states (rclpy refuses a wrong type or a value out of range itself): a string not
    among its choices, a double array with a non-finite item. Empty if acceptable."""
    return spec.descriptor_gap_refusal(value)


def joint_refusal(joint: str, joints: Sequence[str]) -> str:
    """Why a controller cannot control ``joint`` of an arm with ``joints``, or ``""``."""
    if not joint:
        return "parameter 'joint' is required (the joint this node controls)"
    if joint in joints:
        return ""
    near = difflib.get_close_matches(joint, joints, n=1)
    hint = f" (did you mean {near[0]!r}?)" if near else ""
    return (f"joint {joint!r} is not a joint of the arm{hint}; its joints: {list(joints)} "
            "(parameter joint_names)")


def law_params(controller_type: str) -> tuple[ParameterSpec, ...]:
    """The law's parameters plus the chapter 5 inertia estimate's, as ``ParameterSpec``."""
    types = law_types()
    if controller_type not in types:
        raise ValueError(f"unknown controller_type {controller_type!r}; known: "
                         f"{sorted(types)}")
    specs = types[controller_type].parameters + inertia_parameter_specs()
    return tuple(specs)


def _period(what: str) -> ParameterSpec:
    return ParameterSpec("control_period", 0.001, f"{what}, s; the scenario's "
                         "timing.control_period_s, the same for every node of an arm",
                         1e-6, 10.0, read_only=True)


def _record_depth(topics: str) -> ParameterSpec:
    return ParameterSpec("record_depth", TELEMETRY_DEPTH, f"keep-last depth of the {topics} "
                         "writers: how many steps a passive reader (recorder, collector) may fall "
                         "behind without a loss", 1, MAX_RECORD_DEPTH, read_only=True)


def model_param() -> ParameterSpec:
    """The arm model, read first: the joint names' default is its joints."""
    return ParameterSpec("model", DEFAULT_MODEL, "arm model: puma560_2link (thesis eq. 4.1), "
                         "puma560 (six joints), ur5, panda (example-robot-data's URDFs) or "
                         "urdf (the file urdf_path)", choices=MODELS,
                         read_only=True)


def _model_params(what: str) -> tuple[ParameterSpec, ...]:
    defaults = Puma560Params()
    return (
        *(ParameterSpec(f"model_params.{name}", float(getattr(defaults, name)),
                        f"{what} constant {name} of eq. 4.1 (SI; puma560_2link only)", -1e6, 1e6,
                        read_only=True)
          for name in Puma560Params.__dataclass_fields__),
        ParameterSpec("payload_offset", list(NO_OFFSET), "payload position in frame {6} "
                      "(puma560) or the URDF arm's payload frame, m", read_only=True),
        ParameterSpec("friction", False, "the table's joint friction (puma560), the URDF's "
                      "damping and friction (URDF arms)", read_only=True),
    )


def realtime_priority_param() -> ParameterSpec:
    """The ``realtime_priority`` parameter every node process declares."""
    return ParameterSpec("realtime_priority", 0, "SCHED_FIFO priority of every thread of this "
                         "process (1 to 98; 0 keeps the default scheduler): for the realtime "
                         "mode, see docs/ros_interface.md", 0, MAX_REALTIME_PRIORITY,
                         read_only=True)


def guard_params() -> tuple[ParameterSpec, ...]:
    """What a controller refuses (core/guard.py, docs/reliability.md): the plausibility
    bounds of its inputs and results, and how long it waits for a state before it reports
    the plant lost. A state stamped more than one control period after the plant's clock is
    refused (``future_stamp``): that rule has no parameter."""
    return (
        *(replace(spec, read_only=True) for spec in bounds_specs()),
        ParameterSpec("state_timeout", 2.0, "an active controller without a state for this long "
                      "reports the plant lost (WARN), s", 1e-3, 3600.0, read_only=True),
    )


# --- joint_controller --------------------------------------------------------------------

def controller_params() -> tuple[ParameterSpec, ...]:
    """A joint controller's own parameters (its law's come from ``controller_law_params``)."""
    return (
        ParameterSpec("joint", "", "name of the joint this node controls (required), one "
                      "of joint_names", read_only=True),
        ParameterSpec("joint_names", list(DEFAULT_JOINTS), "the arm's joints, model order "
                      "(default: the default model's); joint must be one of them",
                      read_only=True),
        ParameterSpec("controller_type", "thesis_adaptive", "law type, a key of law_types()",
                      choices=tuple(sorted(law_types())), read_only=True),
        _period("dt the law integrates over, checked against the state stamps"),
        ParameterSpec("autostart", False, "configure and activate at start-up (a managed node "
                      "otherwise waits in 'unconfigured' for its lifecycle transitions)",
                      read_only=True),
        ParameterSpec("extra_subscribers", 0, "readers (recorder, collector) of "
                      "~/controller_state, and of <joint>/effort besides the plant, that must "
                      "have matched before the first answer", 0, 100, read_only=True),
        _record_depth("~/controller_state"),
        *guard_params(),
        *state_interface_params(),
    )


# A joint controller's state inputs, and its tolerance on a hardware stream's stamp
# intervals (a fraction of the control period; beyond half a period an early and a late
# sample would overlap).
STATE_INTERFACES = ("per_joint", "joint_states")
PLANT_INTERFACES = ("per_joint", "ros2_control")
DEFAULT_JITTER = 0.25
MAX_JITTER = 0.45


def state_source_params() -> tuple[ParameterSpec, ...]:
    """Where a controller's state comes from, and the rules of a hardware stream
    (runtime/hardware_stamps.py, docs/ros2_control.md)."""
    return (
        ParameterSpec("state_interface", "per_joint", "per_joint: <joint>/joint_state of this "
                      "package's plant; joint_states: a joint_state_broadcaster's joint_states "
                      "(all joints, any order; real stamps)", choices=STATE_INTERFACES,
                      read_only=True),
        ParameterSpec("stamp_jitter", DEFAULT_JITTER, "joint_states: a state this close to "
                      "the next control instant, a fraction of control_period, is stepped over "
                      "the nominal period", 0.01, MAX_JITTER, read_only=True),
    )


def state_interface_params() -> tuple[ParameterSpec, ...]:
    """A joint controller's state source (``state_source_params``) and its joint's URDF
    limits (the fields of ``core.guard.JointLimits``)."""
    return (
        *state_source_params(),
        *(replace(spec, read_only=True) for spec in specs_of(JointLimits, prefix="limits.")),
    )


def controller_law_params(controller_type: str) -> tuple[ParameterSpec, ...]:
    """The law's parameters and the chapter 5 inertia estimate's; the coupled joint is
    fixed at start-up (the controller subscribes to its state then)."""
    coupled = ParameterSpec("inertia_estimate.coupled_joint", "", "joint whose previous angle "
                            "the inertia estimate uses (chapter 5); empty: decentralized",
                            read_only=True)
    return tuple(coupled if p.name == coupled.name else p for p in law_params(controller_type))


# --- plant_sim ------------------------------------------------------------------------

def _arm_file_params() -> tuple[ParameterSpec, ...]:
    return (
        ParameterSpec("urdf_path", "", "model urdf: the URDF file of a serial chain of "
                      "revolute joints (docs/arms.md)", read_only=True),
        ParameterSpec("locked_joints", "{}", "model urdf: joints locked out of the arm, a "
                      "YAML/JSON mapping of joint name to position, rad or m",
                      read_only=True),
    )


def _armature_param() -> ParameterSpec:
    return ParameterSpec("armature", "", "URDF arms: armature of the joints the file gives "
                         "none, kg m^2, a number or a YAML/JSON mapping of joint name to "
                         "number; empty: the arm's (0.1 for ur5 and panda, 0 for a URDF file)",
                         read_only=True)


def plant_arm_params() -> tuple[ParameterSpec, ...]:
    """What fixes the plant's joints, which the node reads first: the model and, for a
    URDF file, the file and the joints locked out of the arm
    (``plant_sim.plant_config.default_joint_names``)."""
    return (model_param(), *_arm_file_params())


def plant_params(model: str = DEFAULT_MODEL, joint_names: Sequence[str] | None = None
                 ) -> tuple[ParameterSpec, ...]:
    """Parameters read once ``model`` (``model_param``) is known, before the joint count;
    ``joint_names`` the arm's (default: the model's own). The URDF file's two come first,
    for the node to read them with the model (``plant_arm_params``)."""
    names = model_joint_names(model) if joint_names is None else joint_names
    return (
        *_arm_file_params(),
        ParameterSpec("joint_names", list(names), "joints, model order "
                      "(default: the model's)", read_only=True),
        *_model_params("model"),
        _armature_param(),
        ParameterSpec("engine", DEFAULT_ENGINE, "what integrates the arm: pinocchio (this "
                      "package's RK4) or mujoco (MuJoCo's RK4; not puma560_2link)",
                      choices=ENGINES, read_only=True),
        ParameterSpec("joint_limits", False, "engine mujoco: MuJoCo's joint limit "
                      "constraints at the URDF's position limits", read_only=True),
        ParameterSpec("timing_mode", "lockstep", "lockstep (sim time, deterministic) or "
                      "realtime (wall-clock timer, zero-order hold)", choices=TIMING_MODES,
                      read_only=True),
        ParameterSpec("interface", "per_joint", "per_joint: <joint>/joint_state out, "
                      "<joint>/effort in; ros2_control: joint_states out as "
                      "joint_state_broadcaster, effort_controller/commands in as a "
                      "JointGroupEffortController", choices=PLANT_INTERFACES, read_only=True),
        ParameterSpec("state_readers", 0, "ros2_control: the controllers reading "
                      "joint_states that must have matched before the first step, besides "
                      "extra_subscribers; 0 = one per joint (1: the computed-torque node)",
                      0, 1000, read_only=True),
        _period("control period: the spacing of the state stamps"),
        ParameterSpec("plant_substeps", 4, "RK4 substeps per period", 1, 1000, read_only=True),
        ParameterSpec("plant_step", "auto", "RK4 period: compiled (plant_sim/_puma_rk4.c), "
                      "python, or auto (compiled where it was built); the same results",
                      choices=HELD_STEP_IMPLEMENTATIONS, read_only=True),
        ParameterSpec("duration", 3.0, "run length, s; 0 = until stopped", 0.0, 1e7,
                      read_only=True),
        ParameterSpec("miss_rate", 0.0, "injected deadline misses: late fraction of the steps, "
                      "at which the previous period's torque is held (plant_sim.misses)", 0.0, 1.0,
                      read_only=True),
        ParameterSpec("miss_seed", 0, "seed of the injected misses", 0, MAX_MISS_SEED,
                      read_only=True),
        ParameterSpec("miss_burst", 0.0, "mean run of injected late steps, periods (>= 1); "
                      "0 = independent draws", 0.0, 1e9, read_only=True),
        ParameterSpec("effort_delay", 0.0, "each effort takes effect this long after the state "
                      "it answers, s (plant_sim.stepper)", 0.0, 10.0, read_only=True),
        ParameterSpec("effort_application", "period", "realtime only: each effort applied "
                      "over the whole period, or from its arrival within it, the previous "
                      "torque holding until then (plant_sim.realtime_loop); lockstep ignores "
                      "it", choices=EFFORT_APPLICATIONS, read_only=True),
        ParameterSpec("position_resolution", 0.0, "encoder quantum of the published "
                      "<joint>/joint_state positions, rad; 0 = ideal (core.sensors)", 0.0,
                      1.0, read_only=True),
        ParameterSpec("velocity_sensor", "ideal", "the published <joint>/joint_state "
                      "velocity: ideal, backward_difference or filtered",
                      choices=VELOCITY_SOURCES, read_only=True),
        ParameterSpec("position_noise_std", 0.0, "Gaussian noise on the published "
                      "<joint>/joint_state positions, rad", 0.0, 1.0, read_only=True),
        ParameterSpec("sensor_seed", 0, "seed of the position noise", 0, MAX_SENSOR_SEED,
                      read_only=True),
        ParameterSpec("payload_kg", 0.0, "initial payload, kg", 0.0, 1e4, read_only=True),
        ParameterSpec("gravity_scale", 1.0, "initial gravity multiplier", -100.0, 100.0,
                      read_only=True),
        ParameterSpec("disturbances", "[]", "disturbance schedule: a YAML/JSON list of scenario "
                      "disturbance entries", read_only=True),
        ParameterSpec("effort_timeout", 1.0, "wall time without a joint's effort after which "
                      "its controller counts as missing (lockstep: sim time pauses; realtime: the "
                      "safe action), s", 1e-3, 3600.0),
        ParameterSpec("state_resend_period", 0.25, "lockstep: while a joint's effort for the "
                      "current step is missing, republish the joint states this often (a sample "
                      "sent while discovery completes is lost), s", 1e-3, 3600.0),
        ParameterSpec("controller_loss_timeout", 10.0, "lockstep: how long sim time stays "
                      "paused for a controller that gave no effort within effort_timeout before "
                      "the run ends (state controller_lost), s", 1e-3, 3600.0),
        ParameterSpec("safe_action", "hold", "torque of a joint whose controller is missing "
                      "(realtime) or in conflict: hold the last, zero, or damping",
                      choices=SAFE_ACTIONS),
        ParameterSpec("damping_gain", 10.0, "damping safe action -gain * qdot, N m s/rad",
                      0.0, 1e6),
        ParameterSpec("autostart", True, "start stepping once the graph is ready (else wait "
                      "for ~/start)", read_only=True),
        ParameterSpec("extra_subscribers", 0, "readers (recorder, collector) that joint_states, "
                      "applied_effort and disturbance must have matched before the first step",
                      0, 100),
        _record_depth("joint_states, applied_effort, disturbance and clock"),
        ParameterSpec("ack_every_steps", 0, "lockstep back-pressure: every so many steps wait "
                      "until all readers acknowledged joint_states; 0 = off", 0, 10**6),
        ParameterSpec("ack_timeout", 1.0, "bound of one back-pressure wait, s", 1e-3, 60.0),
    )


def plant_node_params(arm: Mapping[str, Any] | None = None) -> tuple[ParameterSpec, ...]:
    """``model_param`` and ``plant_params`` of the arm that the values of
    ``plant_arm_params`` name (``None``: the default model's)."""
    return _arm_node_params(plant_params, arm)


def _arm_node_params(params: Any, arm: Mapping[str, Any] | None) -> tuple[ParameterSpec, ...]:
    """``model_param`` and ``params(model, joint_names)`` of the arm that the values of
    ``plant_arm_params`` name (``None``: the default model's)."""
    names = None if arm is None else default_joint_names(arm)
    return (model_param(), *params(DEFAULT_MODEL if arm is None else arm["model"], names))


def plant_joint_params(n: int) -> tuple[ParameterSpec, ...]:
    """Per-joint arrays, sized by the joint count."""
    return (
        ParameterSpec("effort_limits", [0.0] * n, "actuator limit per joint, N m; 0 = none"),
        ParameterSpec("initial_positions", [0.0] * n, "initial angles, rad", read_only=True),
        ParameterSpec("initial_velocities", [0.0] * n, "initial speeds, rad/s", read_only=True),
    )


# --- reference_generator --------------------------------------------------------------

def reference_params() -> tuple[ParameterSpec, ...]:
    """Parameters read before the joints are known."""
    return (
        ParameterSpec("joints", list(DEFAULT_JOINTS), "joints to publish", read_only=True),
        ParameterSpec("source", "cycloid", "where the reference comes from",
                      choices=REFERENCE_SOURCES, read_only=True),
        _period("spacing of the horizon's points"),
        ParameterSpec("duration", 3.0, "length of the motion from t = 0, s: after it the "
                      "reference holds its last point (zero velocity and acceleration); 0 = the "
                      "source's own", 0.0, 1e7),
        ParameterSpec("horizon", 1.0, "how far the rolling horizon reaches ahead of the plant's "
                      "clock, s", 1e-3, 3600.0, read_only=True),
        ParameterSpec("horizon_chunk", 0.02, "time covered by one message of the horizon, s "
                      "(short: a controller takes each in between two steps)", 1e-6, 3600.0,
                      read_only=True),
        ParameterSpec("cycloid.period", 1.0, "cycloid motion time p, s", 1e-6, 1e6),
        ParameterSpec("cycloid.t0", 0.0, "cycloid start time, s", -1e6, 1e6),
        ParameterSpec("bag.path", "", "bag to take the reference from (source = bag)",
                      read_only=True),
        ParameterSpec("bag.topic", "/joint_states", "topic of that bag (source = bag)",
                      read_only=True),
    )


def reference_joint_params(joints: Sequence[str]) -> tuple[ParameterSpec, ...]:
    params = []
    for joint in joints:
        params.append(ParameterSpec(f"cycloid.{joint}.start", 0.0, f"{joint} start angle, rad",
                                    -100.0, 100.0))
        params.append(ParameterSpec(f"cycloid.{joint}.goal", 0.0, f"{joint} goal angle, rad",
                                    -100.0, 100.0))
    return tuple(params)


# --- computed_torque_controller -------------------------------------------------------

def computed_torque_params(model: str = DEFAULT_MODEL,
                           joint_names: Sequence[str] | None = None
                           ) -> tuple[ParameterSpec, ...]:
    """Parameters read once ``model`` (``model_param``) is known, before the joint count;
    ``joint_names`` the arm's (default: the model's own). The arm's options are the
    plant's (``plant_params``) but the engine: the controller's model is the Pinocchio
    (or eq. 4.1) arm, whichever engine steps the plant."""
    names = model_joint_names(model) if joint_names is None else joint_names
    return (
        *_arm_file_params(),
        ParameterSpec("joint_names", list(names), "joints, model order "
                      "(default: the model's)", read_only=True),
        *_model_params("the controller's model"),
        _armature_param(),
        ParameterSpec("model_knowledge", "exact", "exact: told the payload/gravity schedule; "
                      "nominal: no payload, nominal gravity", choices=MODEL_KNOWLEDGE,
                      read_only=True),
        ParameterSpec("payload_kg", 0.0, "initial payload the exact model assumes, kg", 0.0, 1e4,
                      read_only=True),
        ParameterSpec("gravity_scale", 1.0, "initial gravity multiplier the exact model assumes",
                      -100.0, 100.0, read_only=True),
        ParameterSpec("disturbances", "[]", "the plant's disturbance schedule (YAML list); the "
                      "exact model follows its payload and gravity events", read_only=True),
        _period("control period (checked against the state stamps)"),
        ParameterSpec("autostart", False, "configure and activate at start-up (a managed node "
                      "otherwise waits in 'unconfigured')", read_only=True),
        _record_depth("~/<joint>/controller_state"),
        *guard_params(),
        *state_source_params(),
    )


def computed_torque_node_params(arm: Mapping[str, Any] | None = None
                                ) -> tuple[ParameterSpec, ...]:
    """``model_param`` and ``computed_torque_params`` of the arm that the values of
    ``plant_arm_params`` name (``None``: the default model's)."""
    return _arm_node_params(computed_torque_params, arm)


def computed_torque_joint_params(n: int) -> tuple[ParameterSpec, ...]:
    """Per-joint arrays, sized by the joint count."""
    return (
        ParameterSpec("natural_frequency", [30.0] * n, "error dynamics natural frequency per "
                      "joint, rad/s", read_only=True),
        ParameterSpec("damping_ratio", [1.0] * n, "error dynamics damping ratio per joint",
                      read_only=True),
        ParameterSpec("effort_limits", [0.0] * n, "effort clamp per joint, N m; 0 = none",
                      read_only=True),
        *joint_limits_arrays(n),
    )


def joint_limits_arrays(n: int) -> tuple[ParameterSpec, ...]:
    """The joint controller's ``limits.*`` (``core.guard.JointLimits``) as arrays of one
    entry per joint, for a node that serves ``n`` joints (each entry's range is checked
    when the node builds the joint's limits)."""
    return tuple(replace(spec, default=[spec.default] * n, type=None, min_value=None,
                         max_value=None, read_only=True,
                         description=f"{spec.description}; one entry per joint, in "
                         f"{spec.min_value:g} to {spec.max_value:g}")
                 for spec in specs_of(JointLimits, prefix="limits."))
