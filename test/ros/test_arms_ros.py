"""The URDF arms over ROS: the Panda's 7 controller processes, both arms in one process,
MuJoCo and a URDF path in one process; every run equals the offline one, byte for byte."""

from __future__ import annotations

import json

import pytest
from numpy.testing import assert_array_equal

from adaptive_joint_ctrl.bringup.run import BringUp
from adaptive_joint_ctrl.bringup.supervision import executable
from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.core.simulation import simulate
from adaptive_joint_ctrl.interface.topics import controller_node_name
from adaptive_joint_ctrl.output.run_files import write_metrics_json, write_timeseries_csv
from adaptive_joint_ctrl.testing import run_in_one_executor
from plant_sim.urdf_arm import ARM_CONFIGS, arm_urdf_path

EXACT = ("t", "theta_r", "theta", "thetadot", "effort", "applied_effort", "external_torque",
         "r", "k_i", "k_p", "k_d", "k_f")


@pytest.mark.parametrize("name", ["ur5_drop", "panda_drop"])
def test_lockstep_in_one_process_equals_the_offline_run(context, executor, name):
    """The drop scenarios cut to 0.3 s, their events moved into the run."""
    random, drop = load_scenario(name).raw["disturbances"]
    scenario = load_scenario(name, {"timing.duration_s": 0.3, "disturbances": [
        dict(random, t_start_s=0.05, t_end_s=0.2), dict(drop, t_s=0.15)]})
    offline = simulate(scenario)
    _, collector, online = run_in_one_executor(scenario, context, executor,
                                               {"plant_sim": {"extra_subscribers": 1}})
    assert len(online.t) == scenario.timing.n_steps
    for column in EXACT:
        assert_array_equal(getattr(online, column), getattr(offline, column), column)
    assert collector.bad_messages == 0


@pytest.mark.slow
@pytest.mark.timeout(900)
@pytest.mark.skipif(executable("plant_sim") is None,
                    reason="executables not installed (pip install -e .)")
def test_slow_panda_p3_seven_controller_processes_write_the_offline_files(domain_id,
                                                                          tmp_path):
    """Slow (the whole 5 s of panda_p3, 5000 lockstep steps over 9 processes): BringUp
    starts the reference generator, 7 joint_controller processes and the plant; the
    run's files are the offline run's, byte for byte. No bag: the bag's equality is
    test_puma6_ros's, and on a loaded machine bag_record may not finish writing 5000
    steps within the bring-up's stop wait."""
    scenario = load_scenario("panda_p3")
    bringup = BringUp(scenario, tmp_path / "ros", record_bag=False, timeout_s=900.0,
                      log=print)
    online = bringup.run()
    controllers = {controller_node_name(j) for j in scenario.joint_names}
    assert controllers <= set(bringup.exit_codes) and len(controllers) == 7
    failed = {name: code for name, code in bringup.exit_codes.items() if code != 0}
    assert not failed, failed
    offline = simulate(scenario)
    write_files(offline, tmp_path / "offline")
    write_files(online, tmp_path / "online")
    assert_same_files(tmp_path)


PARITY_CASES = {
    "ur5_p3 on mujoco, its limits on": ("ur5_p3", {"plant.engine": "mujoco",
                                                   "plant.joint_limits": True}),
    "puma6_p3 on mujoco": ("puma6_p3", {"plant.engine": "mujoco"}),
    "the panda as a URDF path": ("panda_p3", {
        "plant.model": str(arm_urdf_path("panda")),
        "plant.locked_joints": dict(ARM_CONFIGS["panda"].locked_joints),
        "plant.armature": 0.1}),
}


@pytest.mark.parametrize("case", PARITY_CASES)
def test_lockstep_of_mujoco_and_of_a_urdf_path_equals_the_offline_run(context, executor,
                                                                       tmp_path, case):
    """0.3 s of each in one process: the plant node steps the offline runner's arm on its
    engine (params_files.plant_values), and both runs' files are the same bytes, their
    metrics naming the engine."""
    name, overrides = PARITY_CASES[case]
    scenario = load_scenario(name, {"timing.duration_s": 0.3, **overrides})
    offline = simulate(scenario)
    nodes, collector, online = run_in_one_executor(scenario, context, executor,
                                                   {"plant_sim": {"extra_subscribers": 1}})
    plant_model = nodes["plant_sim"].stepper.model
    assert type(plant_model) is type(scenario.model)
    assert plant_model.engine == scenario.model.engine
    assert getattr(plant_model, "joint_limits", False) == getattr(scenario.model,
                                                                  "joint_limits", False)
    assert collector.bad_messages == 0
    write_files(offline, tmp_path / "offline")
    write_files(online, tmp_path / "online")
    assert_same_files(tmp_path)
    metrics = json.loads((tmp_path / "online" / "metrics.json").read_text())
    assert metrics["engine"] == scenario.model.engine


def ct_scenario(name: str, overrides: dict):
    """``name`` cut to 0.2 s with ``overrides``, under the comparison's computed torque
    of its arm (a URDF path takes the known arm's gains: the same joints)."""
    from adaptive_joint_ctrl.core.controller_specs import with_controller
    scenario, _ = with_controller(load_scenario(name, {"timing.duration_s": 0.2}),
                                  "computed_torque")
    return scenario.with_overrides(overrides)


CT_CASES = {
    "ur5_p3 on mujoco, its armature set": ("ur5_p3", {"plant.engine": "mujoco",
                                                      "plant.armature": 0.2}),
    "the panda as a URDF path": ("panda_p3", {
        "plant.model": str(arm_urdf_path("panda")),
        "plant.locked_joints": dict(ARM_CONFIGS["panda"].locked_joints),
        "plant.armature": 0.1}),
}


def write_files(result, directory) -> None:
    directory.mkdir()
    write_timeseries_csv(result, directory / "timeseries.csv")
    write_metrics_json(result, directory / "metrics.json")


def assert_same_files(tmp_path) -> None:
    for file in ("timeseries.csv", "metrics.json"):
        assert (tmp_path / "online" / file).read_bytes() == \
            (tmp_path / "offline" / file).read_bytes(), file


@pytest.mark.parametrize("case", CT_CASES)
def test_computed_torque_in_one_process_writes_the_offline_files(context, executor,
                                                                 tmp_path, case):
    """The computed-torque node inverts the offline controller's model of the arm (the
    plant's options, on Pinocchio whatever the plant's engine): 0.2 s of lockstep give
    the offline run's files, byte for byte."""
    from adaptive_joint_ctrl.bringup.collector import RunCollector, result_from_record
    from adaptive_joint_ctrl.interface.params_files import node_values
    from adaptive_joint_ctrl.interface.system import controller_states
    from adaptive_joint_ctrl.interface.topics import (
        COMPUTED_TORQUE_NODE,
        PLANT_NODE,
        REFERENCE_NODE,
    )
    from adaptive_joint_ctrl.nodes.computed_torque_controller import (
        ComputedTorqueControllerNode,
    )
    from adaptive_joint_ctrl.nodes.reference_generator import ReferenceGeneratorNode
    from adaptive_joint_ctrl.testing import overrides
    from plant_sim.plant_sim_node import PlantSimNode

    scenario = ct_scenario(*CT_CASES[case])
    params = node_values(scenario)
    params[PLANT_NODE]["extra_subscribers"] = 1
    collector = RunCollector(scenario.joint_names, scenario.timing.control_period_ns,
                             context=context, controller_states=controller_states(scenario))
    nodes = [ReferenceGeneratorNode(REFERENCE_NODE, context=context,
                                    parameter_overrides=overrides(params[REFERENCE_NODE])),
             ComputedTorqueControllerNode(context=context, parameter_overrides=overrides(
                 params[COMPUTED_TORQUE_NODE])),
             PlantSimNode(PLANT_NODE, context=context,
                          parameter_overrides=overrides(params[PLANT_NODE]))]
    for node in (collector, *nodes):
        executor.add_node(node)
    executor.spin_until_future_complete(collector.done, timeout_sec=120.0)
    assert collector.done.done(), "the run did not finish in time"
    assert getattr(nodes[1].controller.model, "engine", "pinocchio") == "pinocchio"
    assert collector.bad_messages == 0
    write_files(simulate(scenario), tmp_path / "offline")
    write_files(result_from_record(collector.record, scenario), tmp_path / "online")
    assert_same_files(tmp_path)


@pytest.mark.skipif(executable("computed_torque_controller") is None,
                    reason="executables not installed (pip install -e .)")
def test_bringup_of_computed_torque_on_a_urdf_path_writes_the_offline_files(domain_id,
                                                                            tmp_path):
    """adaptive-joint-run's bring-up (a process per node) of computed torque on an arm
    given as a URDF path: the run's files are the offline run's, byte for byte."""
    scenario = ct_scenario(*CT_CASES["the panda as a URDF path"])
    bringup = BringUp(scenario, tmp_path / "ros", record_bag=False, timeout_s=300.0,
                      log=print)
    online = bringup.run()
    failed = {name: code for name, code in bringup.exit_codes.items() if code != 0}
    assert not failed, failed
    write_files(simulate(scenario), tmp_path / "offline")
    write_files(online, tmp_path / "online")
    assert_same_files(tmp_path)
