"""runner.spin_until: spin once, then test, until the predicate holds or the timeout passes."""
from __future__ import annotations

import pytest

rclpy = pytest.importorskip("rclpy")

from bubble_ros.nodes.runner import spin_until  # noqa: E402


class CountingExecutor:
    """Stands in for an rclpy executor: counts spin_once calls and the timeouts they were given."""

    def __init__(self) -> None:
        self.timeouts: list[float] = []

    def spin_once(self, timeout_sec: float) -> None:
        self.timeouts.append(timeout_sec)


def test_spins_before_each_test_of_the_predicate_and_stops_when_it_holds():
    executor, tests = CountingExecutor(), []

    def third_time() -> bool:
        tests.append(len(executor.timeouts))  # how many spins preceded this test
        return len(tests) == 3

    assert spin_until(executor, third_time, 60.0, step_s=0.01) is True
    assert tests == [1, 2, 3]
    assert executor.timeouts == [0.01, 0.01, 0.01]


def test_a_timeout_returns_the_predicates_last_value():
    executor = CountingExecutor()
    assert spin_until(executor, lambda: 0, 0.0) is False  # no time: no spin, one test
    assert executor.timeouts == []
    tests = []
    assert spin_until(executor, lambda: tests.append(1), 0.02, step_s=0.001) is False
    assert len(executor.timeouts) >= 1 and len(tests) == len(executor.timeouts) + 1  # tested once more at the end


@pytest.mark.ros
def test_a_bare_node_is_spun_by_the_global_executor_so_its_callbacks_run():
    rclpy.init()  # the default context: the one rclpy.spin_once's global executor waits on
    try:
        node = rclpy.create_node("spin_until_test")
        fired = []
        node.create_timer(0.01, lambda: fired.append(1))
        assert spin_until(node, lambda: len(fired) >= 3, 30.0)
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
