"""Every test module may use the ROS fixtures: domain_id, context, executor.

Test tiers: each test is marked by what it needs, so ``make test-fast`` can leave out the
tests that start ROS participants, network namespaces or builds.

- ``ros``: starts rclpy participants or node processes (everything under ``test/ros/``,
  every test using the ROS fixtures, and the bag tests that run the executables);
- ``hosts``: builds network namespaces (root only);
- ``slow``: builds the package, runs benchmark scripts, starts a Dask cluster, or runs
  whole-scenario runs (every scenario's outcome, the arms, their comparison and one's
  own arm, the sweeps and the miss study, the six-joint figures, the laws' targets, runs
  written as bags and animations).
"""

from pathlib import Path

import pytest

pytest_plugins = ["adaptive_joint_ctrl.testing"]

_ROS_FIXTURES = {"domain_id", "context", "executor"}
_MODULE_TIERS = {
    "test_bag_bringup": ("ros",),
    "test_bag_legacy": ("ros",),
    "test_bag_record": ("ros",),
    "test_bag_reference_node": ("ros",),
    "test_bag_replay": ("ros",),
    "test_netns_hosts": ("hosts",),
    "test_across_hosts": ("hosts", "ros"),
    "test_packaging": ("slow",),
    "test_executors": ("slow",),
    "test_arms": ("slow",),
    "test_arm_comparison": ("slow",),
    "test_own_arm": ("slow",),
    "test_scenarios": ("slow",),
    "test_miss_study": ("slow",),
    "test_bag_io": ("slow",),
    "test_animation": ("slow",),
    "test_sweeps": ("slow",),
    "test_puma6": ("slow",),
    "test_adrc": ("slow",),
    "test_bag_incomplete": ("slow",),
    "test_benchmark_scripts": ("slow", "ros"),
}


def _tiers(item: pytest.Item) -> set[str]:
    path = Path(str(item.fspath))
    tiers = set(_MODULE_TIERS.get(path.stem, ()))
    if path.parent.name == "ros" or _ROS_FIXTURES & set(getattr(item, "fixturenames", ())):
        tiers.add("ros")
    return tiers


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        for tier in _tiers(item):
            item.add_marker(tier)
