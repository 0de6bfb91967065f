"""Seeded deadline misses (plant_sim.misses): the burst model's statistics, the held
torque at a late step, the controller that still ran, and the scenario keys."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.core.simulation import ClosedLoop, simulate
from plant_sim.misses import MissModel

MISSES = {"timing.miss_rate": 0.2, "timing.miss_seed": 7, "timing.miss_burst": 3.0,
          "timing.duration_s": 0.5}


def draws(model: MissModel, n: int) -> np.ndarray:
    return np.array([model.late() for _ in range(n)])


def runs_of(late: np.ndarray) -> np.ndarray:
    """Lengths of the runs of True in ``late``."""
    edges = np.diff(np.concatenate(([0], late.astype(int), [0])))
    return np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)


@pytest.mark.parametrize("rate, burst, mean_run", [
    (0.2, 5.0, 5.0), (0.05, 2.0, 2.0), (0.3, None, 1 / 0.7), (0.5, 1.0, 1.0)])
def test_stationary_rate_and_mean_burst(rate, burst, mean_run):
    """Over 200 000 steps the late fraction is the rate and the late runs have the mean
    length asked for (independent draws: 1 / (1 - rate)); a seeded sequence, so the
    tolerances are checked once, not sampled."""
    late = draws(MissModel(rate, seed=3, burst=burst), 200_000)
    assert late.mean() == pytest.approx(rate, rel=0.03)
    assert runs_of(late).mean() == pytest.approx(mean_run, rel=0.03)


def test_runs_are_geometric():
    """The chain leaves a late run with probability 1 / B per step: runs of length L
    come with frequency (1 - 1/B)^(L-1) / B."""
    runs = runs_of(draws(MissModel(0.2, seed=11, burst=4.0), 400_000))
    for length in (1, 2, 4):
        expected = (1 - 0.25) ** (length - 1) * 0.25
        assert np.mean(runs == length) == pytest.approx(expected, rel=0.05)


def test_the_seed_fixes_the_sequence_and_reset_restarts_it():
    a, b = MissModel(0.3, seed=5, burst=2.0), MissModel(0.3, seed=5, burst=2.0)
    first = draws(a, 500)
    np.testing.assert_array_equal(first, draws(b, 500))
    assert not np.array_equal(first, draws(MissModel(0.3, seed=6, burst=2.0), 500))
    a.reset()
    np.testing.assert_array_equal(first, draws(a, 500))
    assert not draws(MissModel(0.0, seed=5), 1000).any()
    assert draws(MissModel(1.0, seed=5, burst=3.0), 1000).all()


@pytest.mark.parametrize("rate, seed, burst, word", [
    (1.5, 0, None, "miss_rate"), (-0.1, 0, None, "miss_rate"), (float("nan"), 0, None,
                                                                  "miss_rate"),
    (0.1, 1.5, None, "miss_seed"), (0.1, -1, None, "miss_seed"),
    (0.1, 0, 0.5, "miss_burst"), (0.9, 0, 2.0, "too short")])
def test_bad_parameters_are_refused_by_name(rate, seed, burst, word):
    with pytest.raises(ValueError, match=word):
        MissModel(rate, seed, burst)


def test_scenario_keys_are_checked_where_the_file_is_read():
    with pytest.raises(ValueError, match="miss_rate"):
        load_scenario("sim1_p1", {"timing.miss_rate": 2.0})
    with pytest.raises(ValueError, match="miss_burst"):
        load_scenario("sim1_p1", {"timing.miss_rate": 0.1, "timing.miss_burst": 0.0})
    timing = load_scenario("sim1_p1", MISSES).timing
    assert (timing.miss_rate, timing.miss_seed, timing.miss_burst) == (0.2, 7, 3.0)
    assert load_scenario("sim1_p1").timing.miss_rate == 0.0


def test_a_late_step_applies_the_held_torque_and_the_controller_still_ran():
    scenario = load_scenario("sim1_p1", MISSES)
    result = simulate(scenario)
    loop = ClosedLoop(scenario)
    late = []
    for _ in range(scenario.timing.n_steps):
        loop.step()
        late.append(loop.plant.last_step_late)
    late = np.array(late)
    assert loop.plant.late_steps == int(late.sum()) > 0
    # The sequence of late steps is the miss model's alone, not the run's.
    np.testing.assert_array_equal(late, draws(scenario.timing.miss_model(), len(late)))
    held = np.vstack([np.zeros((1, 2)), result.applied_effort[:-1]])
    np.testing.assert_array_equal(result.applied_effort[late], held[late])
    np.testing.assert_array_equal(result.applied_effort[~late], result.effort[~late])
    # The controller answered every step, late or not: its effort differs from what the
    # plant held, and its integrals went on (K_i moves at the late steps too).
    assert np.all(result.effort[late] != result.applied_effort[late])
    later = np.flatnonzero(late[1:]) + 1
    assert np.all(result.k_i[later] != result.k_i[later - 1])
    # Until the first late step the run is the run without misses.
    clean = simulate(load_scenario("sim1_p1", {"timing.duration_s": 0.5}))
    first = int(np.argmax(late))
    np.testing.assert_array_equal(result.theta[: first + 1], clean.theta[: first + 1])
    assert not np.array_equal(result.theta[first + 1:], clean.theta[first + 1:])


def test_the_same_seed_gives_the_same_run_and_another_seed_another():
    first, again = (simulate(load_scenario("sim1_p1", MISSES)) for _ in range(2))
    np.testing.assert_array_equal(first.theta, again.theta)
    np.testing.assert_array_equal(first.applied_effort, again.applied_effort)
    other = simulate(load_scenario("sim1_p1", {**MISSES, "timing.miss_seed": 8}))
    assert not np.array_equal(first.theta, other.theta)
    assert_allclose(first.theta_r, other.theta_r, rtol=0, atol=0)
