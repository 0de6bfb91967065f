"""Figure 5.1 (ch5_est_p1) against an independent forward-Euler reading of the thesis.

``independent_fig51.py`` (beside this file) is a from-scratch, pure-Python closed loop
written from the thesis's equations; it imports nothing from the package. The package's
default rule is forward Euler (``AdaptiveLawConfig.integration``), under which figure 5.1
runs to the end at 1 ms: its max errors must agree with the independent run within 5 %
(they agree to about 1e-12). Under the other two rules both loops diverge, at the same
step.
"""

import independent_fig51 as independent
import pytest

from adaptive_joint_ctrl.core.scenario import load_scenario
from adaptive_joint_ctrl.core.simulation import simulate

RULES = {"backward": "euler_backward", "trapezoid": "trapezoidal"}


def test_the_default_rule_reproduces_figure_5_1_as_the_independent_loop_does():
    log, diverged = independent.simulate("forward")
    assert diverged is None
    theirs = independent.metrics(log)
    result = simulate(load_scenario("ch5_est_p1"))
    assert result.diverged_at_s is None
    ours = result.metrics()
    for name, joint in (("joint1", "shoulder"), ("joint2", "elbow")):
        mine, other = ours[joint], theirs[name]
        assert 1e3 * mine.max_abs_error_rad == pytest.approx(other["max_abs_error_mrad"],
                                                             rel=0.05)
        assert 1e3 * mine.rms_error_rad == pytest.approx(other["rms_error_mrad"], rel=0.05)
        assert mine.max_abs_effort == pytest.approx(other["max_abs_effort_Nm"], rel=0.05)
        assert mine.effort_total_variation == pytest.approx(other["effort_tv_Nm"], rel=0.05)


@pytest.mark.parametrize("rule", sorted(RULES))
def test_the_other_rules_diverge_at_the_same_time(rule):
    _, diverged = independent.simulate(rule)
    scenario = load_scenario("ch5_est_p1")
    result = simulate(scenario.with_overrides(
        {f"controller.joints.{j}.integration": RULES[rule] for j in scenario.joint_names}))
    assert diverged is not None and result.diverged_at_s is not None
    assert diverged == pytest.approx(result.diverged_at_s, abs=2e-3)
