"""Replay equals live when a visitor is lost: the same bag through the stabilizer node (its real rcl timers on
sim time) and through bubble_replay gives the same wand messages, the held ones and the rate-limited ones."""
from __future__ import annotations

import numpy as np
import pytest
import rclpy
from bubble_ros_msgs.msg import Skeleton, WandPair
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message

from bubble_ros.apps.bubble_replay import ReplayPipeline, replay_messages
from bubble_ros.input.bodies import BodySelectorConfig
from bubble_ros.input.pipeline import HandInput, HoldConfig
from bubble_ros.input.stabilizer import StabilizerConfig
from bubble_ros.input.synthetic import Gesture, SyntheticSource
from bubble_ros.io import messages as conv
from bubble_ros.io.bags import BagReader, BagWriter
from bubble_ros.nodes import qos

HOLD_AFTER_S = 1.0
MAX_RATE_HZ = 60.0
CAMERA_HZ = 90.0           # faster than max_rate_hz: the node's rate limiter and rate timer coalesce
LOST_S = (2.0, 4.6)        # the visitor leaves the camera's view for 2.6 s (> the hold), then returns
LATENCY_NS = 7_345_678     # arrival (bag log time) after the camera stamp, not on the hold timer's grid


def write_lost_visitor_bag(path) -> int:
    """A 6 s synthetic skeleton bag whose only visitor is missing during LOST_S; returns the message count."""
    source = SyntheticSource(Gesture.BOTH_CIRCLE, seed=3, duration_s=6.0, rate_hz=CAMERA_HZ)
    count = 0
    with BagWriter(path) as writer:
        writer.add_topic(qos.SKELETON, "bubble_ros_msgs/msg/Skeleton")
        for sample in source:
            t_s = (sample.truth.stamp_ns - source.start_ns) * 1e-9
            if LOST_S[0] <= t_s < LOST_S[1]:
                continue
            for frame in sample.noisy:
                msg = serialize_message(conv.skeleton_to_msg(frame, "camera"))
                writer.write(qos.SKELETON, frame.stamp_ns + LATENCY_NS, msg)
                count += 1
    return count


def live_wands(bag, domain: int) -> tuple[list[WandPair], int]:
    """The bag into the stabilizer node on sim time, the clock stepped to each message's arrival and to every
    due time rcl reports for the node's timers (a continuous clock, as wall time): (published, coalesced)."""
    from rosgraph_msgs.msg import Clock

    from bubble_ros.nodes.stabilizer import StabilizerNode

    messages = [m for m in BagReader(bag) if m.topic == qos.SKELETON]
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = None
    try:
        node = StabilizerNode(context=context, parameter_overrides=[
            Parameter("use_sim_time", value=True), Parameter("hold_after_s", value=HOLD_AFTER_S),
            Parameter("max_rate_hz", value=MAX_RATE_HZ)])
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        sent: list[WandPair] = []
        node.pub.publish = sent.append
        node.diag_pub.publish = lambda msg: None
        callbacks = {sub.topic_name: sub.callback for sub in node.subscriptions}

        def clock_to(now_ns: int) -> None:
            callbacks["/clock"](Clock(clock=conv.ns_to_stamp(now_ns)))
            for _ in range(10):   # every timer due now, in the executor's order
                if not any(t.is_ready() for t in node.timers if not t.is_canceled()):
                    break
                executor.spin_once(timeout_sec=0.0)

        def next_due(now_ns: int) -> int | None:
            dues = [now_ns + max(t.time_until_next_call(), 0) for t in node.timers if not t.is_canceled()]
            return min(dues, default=None)

        now_ns = messages[0].stamp_ns
        clock_to(now_ns)
        for m in messages:
            for _ in range(100_000):
                due = next_due(now_ns)
                if due is None or due > m.stamp_ns:
                    break
                now_ns = due
                clock_to(now_ns)
            now_ns = m.stamp_ns
            clock_to(now_ns)
            callbacks[qos.SKELETON](deserialize_message(m.data, Skeleton))
        executor.remove_node(node)
        return sent, node.limiter.coalesced
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.shutdown(context=context)


def replayed_wands(bag) -> tuple[list[WandPair], int]:
    pipeline = ReplayPipeline(None, StabilizerConfig(), BodySelectorConfig(), HoldConfig(HOLD_AFTER_S), MAX_RATE_HZ)
    skeletons = [m for m in BagReader(bag) if m.topic == qos.SKELETON]
    wands = [deserialize_message(data, WandPair) for topic, _, data in replay_messages(pipeline, skeletons)
             if topic == qos.WANDS]
    return wands, pipeline.limiter.coalesced


def _pose(w) -> list[float]:
    return [w.pose.position.x, w.pose.position.y, w.pose.position.z]


def test_replay_equals_live_when_the_visitor_is_lost(tmp_path, ros_domain):
    bag = tmp_path / "lost"
    n = write_lost_visitor_bag(bag)
    (live, live_coalesced), (offline, offline_coalesced) = live_wands(bag, ros_domain), replayed_wands(bag)
    held = [m for m in live if not m.left.tracked and not m.right.tracked]
    # the hold timer fills the loss after hold_after_s at 30 Hz (less a tick or two at its edges)
    expected_held = (LOST_S[1] - LOST_S[0] - HOLD_AFTER_S) * 30.0
    assert abs(len(held) - expected_held) <= 3, (len(held), expected_held)
    tracked = [m for m in live if m.left.tracked or m.right.tracked]   # a 90 Hz camera thinned, newest wins
    assert live_coalesced > 0 and len(tracked) + live_coalesced == n
    gaps = np.diff([conv.stamp_to_ns(m.header.stamp) for m in tracked])
    assert gaps.min() >= 0.5e9 / MAX_RATE_HZ     # RateLimiter: never closer than MIN_STAMP_FRACTION of a period
    assert offline_coalesced == live_coalesced
    assert [conv.stamp_to_ns(m.header.stamp) for m in offline] == [conv.stamp_to_ns(m.header.stamp) for m in live]
    assert [(m.left.tracked, m.right.tracked) for m in offline] == [(m.left.tracked, m.right.tracked) for m in live]
    for side in ("left", "right"):
        np.testing.assert_allclose([_pose(getattr(m, side)) for m in offline],
                                   [_pose(getattr(m, side)) for m in live], rtol=0, atol=1e-9)


def test_timer_firings_are_the_multiples_of_the_period_after_the_hold():
    hands = HandInput(hold=HoldConfig(hold_after_s=0.1, hold_rate_hz=10.0))
    period = hands.hold.period_ns
    assert period == 100_000_000
    assert hands.timer_firings(5 * period) == []          # the first call starts the clock
    assert hands.timer_firings(9 * period) == []          # no skeleton yet: no firing can hold
    hands.last_arrival_ns = 9 * period + 1
    # from one period before the first that can hold, up to and including now
    assert hands.timer_firings(12 * period) == [10 * period, 11 * period, 12 * period]
    assert hands.timer_firings(12 * period) == []         # each firing once
    assert hands.timer_firings(11 * period) == []         # a clock gone back restarts there


def test_hold_config_rejects_values_outside_the_node_parameter_ranges():
    from bubble_ros.input.errors import InputError

    with pytest.raises(InputError, match="hold_rate_hz"):
        HoldConfig(hold_rate_hz=0.0)
    with pytest.raises(InputError, match="hold_after_s"):
        HoldConfig(hold_after_s=float("nan"))
