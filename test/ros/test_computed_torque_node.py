"""computed_torque_controller with plant_sim and reference_generator in one EventsExecutor:
lockstep parity with the offline ``computed_torque`` run."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from adaptive_joint_ctrl.bringup.collector import RunCollector, result_from_record
from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.core.simulation import simulate
from adaptive_joint_ctrl.interface.params_files import node_values
from adaptive_joint_ctrl.interface.topics import PLANT_NODE, REFERENCE_NODE
from adaptive_joint_ctrl.nodes.computed_torque_controller import ComputedTorqueControllerNode
from adaptive_joint_ctrl.nodes.reference_generator import ReferenceGeneratorNode
from adaptive_joint_ctrl.testing import overrides
from plant_sim.plant_sim_node import PlantSimNode

SHARED_WITH_PLANT = ("joint_names", "payload_kg", "gravity_scale", "disturbances",
                     "control_period")


def _nodes(scenario, context, knowledge):
    # The thesis scenario's params files give the plant and reference; the controller
    # takes the plant's schedule so that the exact model knows the payload drop.
    params = node_values(scenario)
    plant = dict(params[PLANT_NODE], extra_subscribers=1)
    controller = {key: plant[key] for key in SHARED_WITH_PLANT}
    controller.update(model_knowledge=knowledge, autostart=True)
    return [
        ReferenceGeneratorNode(REFERENCE_NODE, context=context,
                               parameter_overrides=overrides(params[REFERENCE_NODE])),
        ComputedTorqueControllerNode(context=context,
                                     parameter_overrides=overrides(controller)),
        PlantSimNode(PLANT_NODE, context=context, parameter_overrides=overrides(plant)),
    ]


@pytest.mark.parametrize("knowledge, controller_type", [
    ("exact", "computed_torque"), ("nominal", "computed_torque_nominal")])
def test_lockstep_parity_with_the_offline_run(knowledge, controller_type, context,
                                              executor):
    # sim3_drop: the payload drops at 1.5 s, which the exact model must follow.
    scenario = load_scenario("sim3_drop", {"timing.duration_s": 1.6})
    offline = simulate(scenario.with_overrides({"controller": {"type": controller_type}}))
    collector = RunCollector(
        scenario.joint_names, scenario.timing.control_period_ns, context=context,
        controller_states={j: f"computed_torque_controller/{j}/controller_state"
                           for j in scenario.joint_names})
    nodes = _nodes(scenario, context, knowledge)
    for node in (collector, *nodes):
        executor.add_node(node)
    executor.spin_until_future_complete(collector.done, timeout_sec=120.0)
    assert collector.done.done(), "the run did not finish in time"
    online = result_from_record(collector.record, scenario)
    assert len(online.t) == len(offline.t) == scenario.timing.n_steps
    assert_allclose(online.theta, offline.theta, rtol=0, atol=1e-9)
    assert_allclose(online.effort, offline.effort, rtol=1e-9, atol=1e-9)
    assert_allclose(online.k_i, offline.k_i, rtol=1e-9, atol=1e-9)  # bias torque slot
    assert collector.bad_messages == 0
    controller = nodes[1]
    assert controller.diagnostics.counters["steps"] == scenario.timing.n_steps
    assert not controller.diagnostics.counters.any_bad()
    if knowledge == "exact":
        assert np.abs(online.error).max() < 3e-4
    else:
        assert np.abs(online.error).max() > 1e-2


def test_record_depth_sizes_the_controller_state_writers(context):
    """As joint_controller's: a realtime run that is recorded keeps the whole run."""
    from adaptive_joint_ctrl.interface.topics import TELEMETRY_DEPTH

    node = ComputedTorqueControllerNode(context=context, parameter_overrides=overrides(
        {"record_depth": 5001, "autostart": True}))
    assert {pub.qos_profile.depth for pub in node._state_pubs.values()} == {5001}
    default = ComputedTorqueControllerNode("ct_default", context=context,
                                           parameter_overrides=overrides({"autostart": True}))
    assert {pub.qos_profile.depth for pub in default._state_pubs.values()} == {
        TELEMETRY_DEPTH}


def test_refuses_mismatched_arrays(context):
    with pytest.raises(ValueError, match="natural_frequency needs 2 values"):
        ComputedTorqueControllerNode(context=context, parameter_overrides=overrides(
            {"natural_frequency": [30.0]}))


@pytest.mark.parametrize("law_type", ["pid", "seraji1989", "improved_adaptive"])
def test_joint_controller_offers_the_baselines_as_controller_type(law_type, context):
    """The registry entries become joint_controller parameters with their descriptors."""
    from adaptive_joint_ctrl.core.controllers import law_types
    from adaptive_joint_ctrl.nodes.joint_controller import JointControllerNode

    node = JointControllerNode("shoulder_controller", context=context,
                               parameter_overrides=overrides({
                                   "joint": "shoulder", "controller_type": law_type}))
    try:
        for spec in law_types()[law_type].parameters:
            assert node.get_parameter(spec.name).value == spec.default
        name = law_types()[law_type].parameters[0].name
        refused = node.set_parameters(overrides({name: -5.0}))[0]
        assert not refused.successful
    finally:
        node.destroy_node()
