"""Arms from URDF (UR5, Panda, any path) and MuJoCo as a second engine.

Independent answers: Pinocchio's own load of the same URDF file (mass matrix, gravity),
MuJoCo's own parse of it (mass matrix, gravity, and its RK4 against ours over whole
scenarios).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import yaml
from numpy.testing import assert_allclose

from adaptive_joint_ctrl.core.controller_specs import load_controller_specs
from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.core.simulation import simulate
from adaptive_joint_ctrl.output.run_files import metrics_dict
from adaptive_joint_ctrl.tools import arm_scenarios
from plant_sim.model import PlantConditions
from plant_sim.models import build_arm_model, model_joint_names
from plant_sim.stepper import PlantStepper
from plant_sim.urdf_arm import ARM_CONFIGS, UrdfArm, arm_urdf_path

ARMS = ("ur5", "panda")
N_POSES = 10
# The cross-check's bound on the joint angles, rad, over a whole scenario.
ENGINE_TOLERANCE_RAD = 1e-6
# The Panda driven open loop by a recorded torque is chaotic: rounding differences grow
# about a hundredfold every 0.5 s (test_the_pandas_open_loop_amplifies_rounding_...), and
# pass the tolerance after about 3 s whatever the engine. The closed loop bounds them.
OPEN_LOOP_HORIZON_S = {"panda_p3": 2.5}


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(25)


def independent(kind: str, payload_kg: float, gravity_scale: float
                ) -> tuple[pin.Model, pin.Data]:
    """The URDF loaded by Pinocchio here, fingers locked, the 0.1 kg m^2 armature, the
    payload at the payload frame and gravity scaled: none of plant_sim's code."""
    full = pin.buildModelFromUrdf(str(arm_urdf_path(kind)))
    locked = [full.getJointId(n) for n in ARM_CONFIGS[kind].locked_joints]
    model = pin.buildReducedModel(full, locked, pin.neutral(full)) if locked else full
    model.armature = np.full(model.nv, 0.1)
    frame = model.frames[model.getFrameId(ARM_CONFIGS[kind].payload_frame)]
    model.inertias[frame.parentJoint] = model.inertias[frame.parentJoint] + pin.Inertia(
        payload_kg, frame.placement.translation, np.zeros((3, 3)))
    model.gravity.linear = gravity_scale * model.gravity.linear
    return model, model.createData()


@pytest.mark.parametrize("kind", ARMS)
def test_mass_matrix_and_gravity_equal_an_independent_load(kind, rng):
    arm = build_arm_model(kind)
    conditions = PlantConditions(2.5, 0.8)
    model, data = independent(kind, 2.5, 0.8)
    for _ in range(N_POSES):
        q = rng.uniform(*np.array(arm.qlim).T)
        expected = pin.crba(model, data, q)
        expected = np.triu(expected) + np.triu(expected, 1).T
        assert_allclose(np.array(arm.mass_matrix(q, conditions)), expected, rtol=0,
                        atol=1e-12)
        assert_allclose(arm.gravity_torque(q, conditions),
                        pin.computeGeneralizedGravity(model, data, q), rtol=0, atol=1e-12)


@pytest.mark.parametrize("kind", [*ARMS, "puma560"])
def test_mujoco_reads_the_same_mass_matrix_and_gravity(kind, rng):
    arm = build_arm_model(kind, engine="mujoco")
    for payload in (0.0, 2.0):
        conditions = PlantConditions(payload, 0.7)
        for _ in range(N_POSES):
            q = rng.uniform(-1.0, 1.0, arm.n_joints)
            assert_allclose(arm.mujoco_mass_matrix(q, conditions),
                            arm.pinocchio_arm.mass_matrix_array(q, conditions), atol=1e-10)
            assert_allclose(arm.mujoco_gravity_torque(q, conditions),
                            arm.pinocchio_arm.gravity_torque(q, conditions), atol=1e-10)


def test_the_urdf_gives_names_limits_and_damping():
    ur5, panda = build_arm_model("ur5"), build_arm_model("panda", friction=True)
    assert ur5.joint_names == ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                               "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")
    assert panda.joint_names == tuple(f"panda_joint{j}" for j in range(1, 8))
    assert model_joint_names("panda") == panda.joint_names
    assert panda.effort_limits == (87.0,) * 4 + (12.0,) * 3
    assert ur5.effort_limits == (150.0,) * 3 + (28.0,) * 3
    assert panda.velocity_limits == (2.175,) * 4 + (2.61,) * 3
    assert panda.qlim[3] == (-3.0718, -0.0698)
    assert panda.damping == (0.003,) * 7 and panda.coulomb == (0.0,) * 7
    assert panda.friction_torque([1.0] * 7) == pytest.approx((0.003,) * 7)
    assert build_arm_model("panda", friction=False).friction_torque([1.0] * 7) == (0.0,) * 7
    assert panda.armature == (0.1,) * 7


def test_a_urdf_path_is_a_model_and_bad_ones_are_refused(tmp_path):
    path = str(arm_urdf_path("ur5"))
    arm = build_arm_model(path, armature={"elbow_joint": 0.5})
    assert arm.joint_names == build_arm_model("ur5").joint_names
    assert arm.armature == (0.0, 0.0, 0.5, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="panda_finger_joint1 is JointModelP"):
        build_arm_model(str(arm_urdf_path("panda")))
    with pytest.raises(ValueError, match="no URDF file"):
        build_arm_model(str(tmp_path / "missing.urdf"))
    with pytest.raises(ValueError, match="names no joint"):
        UrdfArm(path, {"gripper": 0.0})
    with pytest.raises(ValueError, match="eq. 4.1 constants"):
        build_arm_model("ur5", params={"a1": 1.0})
    with pytest.raises(ValueError, match="locks its own joints"):
        build_arm_model("panda", locked_joints={"panda_joint7": 0.0})
    with pytest.raises(ValueError, match="joints are"):
        build_arm_model("ur5", joint_names=["a"] * 6)
    with pytest.raises(ValueError, match="engine must be pinocchio"):
        build_arm_model("puma560_2link", engine="mujoco")
    with pytest.raises(ValueError, match="unknown plant engine"):
        build_arm_model("ur5", engine="bullet")
    with pytest.raises(ValueError, match="need engine mujoco"):
        build_arm_model("ur5", joint_limits=True)


def test_a_drake_rotor_inertia_in_the_urdf_is_the_armature(tmp_path):
    text = arm_urdf_path("ur5").read_text(encoding="utf-8")
    extension = ('<transmission name="t"><joint name="elbow_joint"/><actuator name="m">'
                 '<drake:rotor_inertia value="2e-5"/><drake:gear_ratio value="100"/>'
                 '</actuator></transmission></robot>')
    text = text.replace('<robot name="ur5"', '<robot xmlns:drake="http://drake.mit.edu" '
                        'name="ur5"').replace("</robot>", extension)
    path = tmp_path / "ur5_rotor.urdf"
    path.write_text(text, encoding="utf-8")
    assert build_arm_model(str(path), armature=0.1).armature[2] == pytest.approx(0.2)


def test_the_payload_sits_at_the_tool_frame():
    panda = build_arm_model("panda")
    q = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
    empty, loaded = PlantConditions(0.0), PlantConditions(1.0)
    tcp = panda.model.getFrameId("panda_hand_tcp")
    data = panda.model.createData()
    pin.framesForwardKinematics(panda.model, data, np.array(q))
    jacobian = pin.computeFrameJacobian(panda.model, data, np.array(q), tcp,
                                        pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
    weight = jacobian.T @ np.array([0.0, 0.0, 9.81])
    added = np.array(panda.gravity_torque(q, loaded)) - panda.gravity_torque(q, empty)
    assert_allclose(added, weight, atol=1e-12)


def test_generated_files_are_up_to_date():
    assert arm_scenarios.stale_files() == []
    for name in arm_scenarios.scenario_names():
        path = arm_scenarios.SCENARIO_DIR / f"{name}.yaml"
        assert yaml.safe_load(path.read_text(encoding="utf-8")) == \
            arm_scenarios.scenario_raw(name)


@pytest.mark.parametrize("name", ["panda_p3", "puma6_p1"])
def test_the_improved_law_takes_the_inertia_rule_on_its_ceilings_too(name):
    """On the thesis shoulder (s = 1) the rule gives the variant's own defaults; on an
    arm (a URDF arm, the six-joint PUMA), the thesis law's gains of the scenario and both
    ceilings times s_j, in the arm's comparison file."""
    from adaptive_joint_ctrl.core import gain_scaling
    from adaptive_joint_ctrl.core.improved import DEFAULT_GAIN_CEILING, DEFAULT_RATE_CEILING
    shoulder = gain_scaling.improved_law_gains(load_scenario("sim1_p1"))["shoulder"]
    assert (shoulder["gain_ceiling"], shoulder["rate_ceiling"]) == (DEFAULT_GAIN_CEILING,
                                                                    DEFAULT_RATE_CEILING)
    scenario = load_scenario(name)
    gains = gain_scaling.improved_law_gains(scenario)
    for name, s in zip(scenario.joint_names, gain_scaling.inertia_scales(scenario)):
        own = dict(gains[name])
        assert own.pop("gain_ceiling") == pytest.approx(DEFAULT_GAIN_CEILING * s, rel=5e-3)
        assert own.pop("rate_ceiling") == pytest.approx(DEFAULT_RATE_CEILING * s, rel=5e-3)
        assert own == scenario.raw["controller"]["joints"][name]
    specs = {spec.name: spec for spec in
             load_controller_specs(model=scenario.model_kind)}
    assert specs["improved"].type == "improved_adaptive"
    assert dict(specs["improved"].joints) == gains


@pytest.mark.parametrize("kind", ARMS)
def test_motions_keep_within_the_urdf_limits(kind):
    share = arm_scenarios.check_motion(arm_scenarios.ARMS[kind])
    assert max(share) < 1.0
    scenario = load_scenario(f"{kind}_p3")
    assert scenario.plant_effort_limits == scenario.model.effort_limits
    too_fast = arm_scenarios.ArmCases(**{**arm_scenarios.ARMS[kind].__dict__,
                                         "payload_kg": 60.0})
    with pytest.raises(ValueError, match="effort limit"):
        arm_scenarios.check_motion(too_fast)


@pytest.mark.parametrize("name", ["ur5_p3", "panda_p3", "ur5_drop", "panda_drop"])
def test_thesis_law_runs_every_scenario_to_the_end(name):
    scenario = load_scenario(name)
    result = simulate(scenario)
    assert result.diverged_at_s is None and len(result.t) == scenario.timing.n_steps
    assert max(m.max_abs_error_rad for m in result.metrics().values()) < 0.02
    assert metrics_dict(result)["engine"] == "pinocchio"


def open_loop(scenario, model, torque: np.ndarray, speed_rad_s: float = 0.0) -> np.ndarray:
    """The joint angles of ``model`` driven by ``torque`` (one row per step), no limits,
    from the scenario's start pose at ``speed_rad_s`` on every joint."""
    n = model.n_joints
    start = list(scenario.initial_state()[:n]) + [speed_rad_s] * n
    stepper = PlantStepper(model, scenario.schedule(), (None,) * n,
                           scenario.timing.control_period_s, scenario.timing.plant_substeps,
                           start)
    angles = []
    for row in torque:
        angles.append(stepper.positions())
        stepper.advance(row.tolist())
    return np.array(angles)


@pytest.mark.parametrize("name", ["ur5_p3", "panda_p3", "puma6_p3"])
def test_engines_agree_over_the_whole_scenario_in_closed_loop(name):
    scenario = load_scenario(name)
    mujoco = scenario.with_overrides({"plant.engine": "mujoco"})
    ours, theirs = simulate(scenario), simulate(mujoco)
    assert theirs.engine == "mujoco" and metrics_dict(theirs)["engine"] == "mujoco"
    assert len(theirs.t) == len(ours.t) == scenario.timing.n_steps
    assert np.max(np.abs(theirs.theta - ours.theta)) < ENGINE_TOLERANCE_RAD
    # Open loop on the closed loop's torque: the same again, where the open loop is not
    # chaotic (below).
    torque = ours.applied_effort + ours.external_torque
    pinocchio_path = open_loop(scenario, scenario.model, torque)
    assert np.array_equal(pinocchio_path, ours.theta)
    mujoco_path = open_loop(scenario, mujoco.model, torque)
    horizon = int(OPEN_LOOP_HORIZON_S.get(name, scenario.timing.duration_s)
                  / scenario.timing.control_period_s)
    assert np.max(np.abs(mujoco_path - pinocchio_path)[:horizon]) < ENGINE_TOLERANCE_RAD


def test_the_pandas_open_loop_amplifies_rounding_past_the_tolerance():
    """Why the Panda's open-loop cross-check stops at 2.5 s: Pinocchio against itself,
    from a start at 1e-17 rad/s instead of at rest, parts by more than the tolerance by the
    end of the scenario."""
    scenario = load_scenario("panda_p3")
    torque = simulate(scenario).applied_effort
    ours = open_loop(scenario, scenario.model, torque)
    shifted = open_loop(scenario, scenario.model, torque, speed_rad_s=1e-17)
    gap = np.max(np.abs(ours - shifted), axis=1)
    assert gap[int(OPEN_LOOP_HORIZON_S["panda_p3"] / 0.001)] < ENGINE_TOLERANCE_RAD
    assert gap[-1] > ENGINE_TOLERANCE_RAD


def panda_urdf_path_scenario(overrides: dict | None = None):
    """panda_p3 with its arm given as a URDF path: the file of the known arm, the fingers
    locked by name and the armature set, as a user's own arm would be."""
    return load_scenario("panda_p3", {
        "plant.model": str(arm_urdf_path("panda")),
        "plant.locked_joints": dict(ARM_CONFIGS["panda"].locked_joints),
        "plant.armature": {name: 0.1 for name in model_joint_names("panda")},
        **(overrides or {})})


def node_stepper(scenario):
    """The plant node's stepper from the scenario's plant parameters, as the node builds
    it (the specs' defaults under the params file's values)."""
    from adaptive_joint_ctrl.interface.parameters import (
        plant_arm_params,
        plant_joint_params,
        plant_node_params,
    )
    from adaptive_joint_ctrl.interface.params_files import plant_values
    from plant_sim.plant_config import build_stepper

    values = plant_values(scenario)
    arm = {spec.name: spec.default for spec in plant_arm_params()} | values
    specs = (*plant_node_params(arm), *plant_joint_params(len(scenario.joint_names)))
    cfg = {spec.name: spec.default for spec in specs} | values
    assert tuple(cfg["joint_names"]) == scenario.joint_names
    return build_stepper(cfg, scenario.joint_names)


NODE_CASES = {
    "ur5_p3 on mujoco, its limits on": lambda: load_scenario(
        "ur5_p3", {"plant.engine": "mujoco", "plant.joint_limits": True}),
    "puma6_p3 on mujoco": lambda: load_scenario("puma6_p3", {"plant.engine": "mujoco"}),
    "the panda as a URDF path": panda_urdf_path_scenario,
    "the panda as a URDF path on mujoco": lambda: panda_urdf_path_scenario(
        {"plant.engine": "mujoco"}),
}


@pytest.mark.parametrize("case", NODE_CASES)
def test_the_plant_node_steps_the_offline_runners_arm(case):
    """The plant node's parameters (params_files.plant_values) build the arm the offline
    runner steps: the same class, engine, joints, armature and joint limits, and the same
    held step to the last bit."""
    scenario = NODE_CASES[case]()
    model = node_stepper(scenario).model
    assert type(model) is type(scenario.model)
    assert model.engine == scenario.model.engine
    assert model.joint_names == scenario.joint_names
    assert np.array_equal(model.model.armature, scenario.model.model.armature)
    assert getattr(model, "joint_limits", False) == getattr(scenario.model, "joint_limits",
                                                            False)
    conditions = PlantConditions(scenario.initial_conditions.payload_kg)
    x = scenario.initial_state()
    u = tuple(np.linspace(-2.0, 2.0, len(x) // 2))
    ours = model.held_step_function(conditions)(x, u, 0.001, 4)
    assert ours == scenario.model.held_step_function(conditions)(x, u, 0.001, 4)


def test_a_urdf_path_reaches_the_node_as_an_absolute_path(tmp_path, monkeypatch):
    """The plant node may run in another directory than the scenario was read in."""
    from adaptive_joint_ctrl.interface.params_files import plant_values
    (tmp_path / "arm.urdf").write_bytes(arm_urdf_path("ur5").read_bytes())
    monkeypatch.chdir(tmp_path)
    values = plant_values(load_scenario("ur5_p3", {"plant.model": "arm.urdf",
                                                   "plant.armature": 0.1}))
    assert values["model"] == "urdf" and values["urdf_path"] == str(tmp_path / "arm.urdf")
    assert yaml.safe_load(values["armature"]) == 0.1
    assert "engine" not in values and "locked_joints" not in values


@pytest.mark.parametrize("change,refusal", [
    ({"model": "urdf"}, "^model 'urdf' needs urdf_path"),
    ({"urdf_path": "/tmp/arm.urdf"}, "^urdf_path is for model 'urdf'"),
    ({"locked_joints": "[1, 2]"}, "^locked_joints must map joint names to positions"),
    ({"armature": "{a: fast}"}, "^armature must be a number or map joint names"),
    ({"engine": "mujoco"}, "the puma560_2link model .* engine must be pinocchio"),
])
def test_the_plant_node_refuses_a_misfit_arm_in_one_line(change, refusal):
    from adaptive_joint_ctrl.interface.parameters import plant_joint_params, plant_node_params
    from plant_sim.plant_config import build_stepper
    specs = (*plant_node_params(), *plant_joint_params(2))
    cfg = {spec.name: spec.default for spec in specs} | change
    with pytest.raises(ValueError, match=refusal) as error:
        build_stepper(cfg, ("shoulder", "elbow"))
    assert "\n" not in str(error.value)


def controller_model(scenario):
    """The computed-torque node's model of the arm from the scenario's parameters
    (params_files.computed_torque_values), as the node builds it."""
    from adaptive_joint_ctrl.interface.parameters import (
        computed_torque_joint_params,
        computed_torque_node_params,
        plant_arm_params,
    )
    from adaptive_joint_ctrl.interface.params_files import computed_torque_values
    from plant_sim.plant_config import arm_from_params

    values = computed_torque_values(scenario)
    arm = {spec.name: spec.default for spec in plant_arm_params()} | values
    specs = (*computed_torque_node_params(arm),
             *computed_torque_joint_params(len(scenario.joint_names)))
    cfg = {spec.name: spec.default for spec in specs} | values
    assert tuple(cfg["joint_names"]) == scenario.joint_names
    return arm_from_params(cfg, scenario.joint_names)


CONTROLLER_CASES = {
    "ur5_p3 on mujoco, its armature set": lambda: load_scenario(
        "ur5_p3", {"plant.engine": "mujoco", "plant.armature": 0.2}),
    "puma6_p3 on mujoco": lambda: load_scenario("puma6_p3", {"plant.engine": "mujoco"}),
    "the panda as a URDF path": panda_urdf_path_scenario,
    "the panda as a URDF path on mujoco": lambda: panda_urdf_path_scenario(
        {"plant.engine": "mujoco"}),
    "the thesis arm, its constants changed": lambda: load_scenario(
        "sim3_drop", {"plant.params.a1": 3.0}),
}


@pytest.mark.parametrize("case", CONTROLLER_CASES)
def test_the_computed_torque_node_inverts_the_offline_controllers_model(case):
    """The node's parameters build the model the offline computed torque inverts: the
    plant's Pinocchio (or eq. 4.1) arm with the plant's options, whatever the engine,
    to the last bit of its mass matrix and bias torque."""
    from adaptive_joint_ctrl.core.controller_specs import with_controller
    from adaptive_joint_ctrl.core.scenario import arm_controller_builders

    scenario = CONTROLLER_CASES[case]()
    if scenario.model_kind in (*ARMS, "puma560"):
        scenario, _ = with_controller(scenario, "computed_torque")
    else:
        scenario = scenario.with_overrides({"controller": {"type": "computed_torque"}})
    offline = arm_controller_builders()["computed_torque"](scenario).model
    model = controller_model(scenario)
    assert getattr(model, "engine", "pinocchio") == "pinocchio"
    conditions = PlantConditions(scenario.initial_conditions.payload_kg)
    x = scenario.initial_state()
    n = len(x) // 2
    q = tuple(np.asarray(x[:n]) + np.linspace(-0.3, 0.3, n))
    qd = tuple(np.linspace(-1.0, 1.0, n))
    assert np.array_equal(model.mass_matrix(q, conditions),
                          offline.mass_matrix(q, conditions))
    assert np.array_equal(model.bias_torque(q, qd, conditions),
                          offline.bias_torque(q, qd, conditions))


def test_mujoco_joint_limits_stop_a_joint_at_its_range():
    """Joint 4 pushed towards its upper limit for 0.5 s: through it without MuJoCo's limit
    constraints (the default, as the Pinocchio engine), stopped at it with them."""
    x = tuple(load_scenario("panda_p3").initial_state())
    push = (0.0, 0.0, 0.0, 40.0, 0.0, 0.0, 0.0)
    final = {}
    for limits in (False, True):
        step = build_arm_model("panda", engine="mujoco", joint_limits=limits
                               ).held_step_function(PlantConditions())
        state = x
        for _ in range(500):
            state = step(state, push, 0.001, 4)
        final[limits] = state[3]
    upper = build_arm_model("panda").qlim[3][1]
    assert final[False] > upper + 0.1
    assert final[True] < upper + 0.02
