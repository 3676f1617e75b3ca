"""Stabilizer + simulator as processes: a far-future skeleton and a restarted (1970) source never stop them."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

import bubble_ros.io.messages as conv
from conftest import REPO
from test_graph_processes import Probe, _light_default_scene

pytestmark = [pytest.mark.ros, pytest.mark.slow]

NS = 1_000_000_000
PERIOD = 33_333_333
TEN_YEARS = 10 * 365 * 86400 * NS
LEFT_CAM, RIGHT_CAM = np.array([-0.3, 0.25, 2.15]), np.array([0.3, 0.25, 2.15])


class Feeder(Probe):
    """The Probe, also publishing Skeleton messages of one visitor at 30 Hz with chosen stamps."""

    def __init__(self, domain: int) -> None:
        super().__init__(domain)
        from bubble_ros_msgs.msg import Skeleton

        from bubble_ros.nodes import qos

        self.skeleton_pub = self.node.create_publisher(Skeleton, qos.SKELETON, qos.SKELETON_QOS)
        self.k = 0

    def now_ns(self) -> int:
        return self.node.get_clock().now().nanoseconds

    def send(self, stamp_ns: int) -> None:
        from bubble_ros.input.skeleton import JOINT_INDEX, JOINT_NAMES, make_frame

        pos = np.zeros((len(JOINT_NAMES), 3))
        pos[:, 2] = 2.5
        wobble = np.array([0.05 * np.sin(0.2 * self.k), 0.03 * np.cos(0.2 * self.k), 0.0])
        pos[JOINT_INDEX["wrist_left"]], pos[JOINT_INDEX["wrist_right"]] = LEFT_CAM + wobble, RIGHT_CAM + wobble
        self.skeleton_pub.publish(conv.skeleton_to_msg(make_frame(int(stamp_ns), 1, pos), "camera"))
        self.k += 1

    def feed_until(self, stamp_of, predicate, timeout: float) -> bool:
        """Publish skeletons stamped stamp_of(i) at ~30 Hz until predicate() (or timeout)."""
        ok = False
        for i in range(int(timeout * NS / PERIOD)):
            self.send(stamp_of(i))
            ok = self.spin_until(predicate, PERIOD / NS)
            if ok:
                return True
        return ok


@pytest.fixture
def feeder(ros_domain):
    f = Feeder(ros_domain)
    yield f
    f.close()


def _stamps(msgs) -> list[int]:
    return [conv.stamp_to_ns(m.header.stamp) for m in msgs]


def _count(msgs, lo: int, hi: int) -> int:
    return sum(1 for s in _stamps(msgs) if lo <= s < hi)


def test_far_future_stamp_and_restart_to_1970_do_not_stop_the_graph(node_procs, feeder, tmp_path):
    sim = node_procs("simulator", args=["--ros-args", "--params-file", str(REPO / "config" / "simulator.yaml")],
                     scene=str(_light_default_scene(tmp_path)))
    stab = node_procs("stabilizer", args=["--ros-args", "--params-file", str(REPO / "config" / "stabilizer.yaml")],
                      hold_after_s=0.5)
    p = feeder
    assert p.spin_until(lambda: p.node.count_publishers("/bubble/film/topology") > 0, 120), sim.log()
    assert p.spin_until(lambda: p.node.count_subscribers("/bubble/skeleton") >= 1, 60), stab.log()
    logs = lambda: stab.log() + sim.log()  # noqa: E731

    def flowing(lo: int, hi: int, wands: int = 10, meshes: int = 5):
        return lambda: _count(p.wands, lo, hi) >= wands and _count(p.meshes, lo, hi) >= meshes

    # 1. ordinary stamps from the clock (the simulator compiles on its first wands: generous timeout)
    t1 = p.now_ns()
    assert p.feed_until(lambda i: p.now_ns(), flowing(t1, t1 + TEN_YEARS // 2), 180), logs()

    # 2. one skeleton ten years ahead, then ordinary stamps again: followed at once
    p.send(p.now_ns() + TEN_YEARS)
    t2 = p.now_ns()
    assert p.feed_until(lambda i: p.now_ns(), flowing(t2, t2 + TEN_YEARS // 2), 60), logs()

    # 3. silence: held wands go on from the last accepted stamp, never ahead of the clock
    p.wands.clear()
    t3 = p.now_ns()
    assert p.spin_until(lambda: _count(p.wands, t3 - 2 * NS, t3 + 60 * NS) >= 10, 60), logs()
    held = [w for w in p.wands if not w.left.tracked]
    assert held and max(_stamps(held)) <= p.now_ns(), "held wands stamped ahead of the clock"

    # 4. a restarted source on a 1970 timeline (1 s, 1.033 s, ...): followed after a resync
    assert p.feed_until(lambda i: NS + i * PERIOD, flowing(0, 1000 * NS), 60), logs()

    # 5. back to the clock (a jump forward), and the far-future stamp never went downstream
    t5 = p.now_ns()
    assert p.feed_until(lambda i: p.now_ns(), flowing(t5, t5 + TEN_YEARS // 2), 60), logs()
    assert max(_stamps(p.wands) + _stamps(p.meshes)) < p.now_ns() + 60 * NS
    for mesh in p.meshes[-20:]:
        positions = conv.read_float32(mesh.positions, 3)
        assert positions.size and np.all(np.isfinite(positions))
    for proc in (stab, sim):
        assert proc.stop() == 0, proc.log()


def test_restarted_synthetic_publisher_is_followed_again(node_procs, feeder):
    """Synthetic stamps come from the node clock, so a restarted publisher continues the timeline the
    running stabilizer knows (it used to restart in 1970 and be rejected forever)."""
    from bubble_ros_msgs.msg import Skeleton

    from bubble_ros.nodes import qos

    p = feeder
    skeletons: list = []
    p.node.create_subscription(Skeleton, qos.SKELETON, skeletons.append, qos.SKELETON_QOS)
    stab = node_procs("stabilizer", hold_after_s=60.0)
    assert p.spin_until(lambda: p.node.count_publishers("/bubble/wands") > 0, 60), stab.log()
    # a 1 s script looped at twice the speed: loops and the speed scaling keep the stamps on the clock
    first = node_procs("skeleton_publisher", source="synthetic", gesture="straight", loop=True, duration_s=1.0,
                       speed=2.0, wait_for_subscribers_s=0.0)
    assert p.spin_until(lambda: len(p.wands) >= 60, 60), first.log() + stab.log()
    assert first.stop() == 0, first.log()
    before = max(_stamps(p.wands))
    n_skeletons = len(skeletons)
    second = node_procs("skeleton_publisher", source="synthetic", gesture="straight", loop=True,
                        wait_for_subscribers_s=0.0)
    assert p.spin_until(lambda: sum(1 for s in _stamps(p.wands) if s > before) >= 30, 60), second.log() + stab.log()
    stamps = _stamps(skeletons)
    assert all(b > a for a, b in itertools.pairwise(stamps[:n_skeletons])), "synthetic stamps not rising"
    assert max(stamps) <= p.now_ns(), "synthetic stamps ahead of the clock"
    assert min(stamps) > p.now_ns() - 600 * NS, "synthetic stamps are not from the node clock"
