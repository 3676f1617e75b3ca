"""Rates and diagnostics: the stabilizer's rate limit, the simulator's newest-wins input, warning levels.

Unit tests of nodes/rates.py first (no ROS), then stabilizer + simulator as processes under a 1 kHz
skeleton flood, with a stalled (SIGSTOP) simulator, and the diagnostics of silent / rejected input.
Assertions are on stamps and counters only; waits have timeouts but nothing is timed.
"""
from __future__ import annotations

import signal

import numpy as np
import pytest

from bubble_ros.nodes.rates import MIN_STAMP_FRACTION, RateError, RateLimiter, RecordedPacing, SequenceGaps

MS = 1_000_000


# --- nodes/rates.py ----------------------------------------------------------------------------------

def test_rate_limiter_publishes_at_most_one_per_period_newest_wins():
    lim = RateLimiter(50.0)  # 20 ms
    assert lim.offer("a", 0, 0) == "a"
    assert lim.offer("b", 1 * MS, 1 * MS) is None and lim.pending
    assert lim.offer("c", 12 * MS, 2 * MS) is None and lim.coalesced == 1  # b replaced by c
    assert lim.due(19 * MS) is None
    assert lim.next_due_ns == 20 * MS
    assert lim.due(20 * MS) == "c" and not lim.pending
    assert lim.offer("d", 40 * MS, 45 * MS) == "d"  # a period after the last publish: at once
    assert (lim.published, lim.coalesced) == (3, 1)


def test_rate_limiter_spaces_stamps_after_a_stall_and_follows_a_resync():
    lim = RateLimiter(50.0)
    assert lim.offer(1, 100 * MS, 0) == 1
    # a stall: the clock moved on, the queued samples are barely newer in stamp
    assert lim.offer(2, 101 * MS, 50 * MS) is None
    assert lim.due(60 * MS) is None  # stamp only 1 ms after the last one
    assert lim.offer(3, 100 * MS + int(20 * MS * MIN_STAMP_FRACTION), 61 * MS) == 3
    # stamps a period apart pass however bunched they arrive (a camera's queue after a stall)
    assert [lim.offer(k, 200 * MS + k * 20 * MS, 62 * MS + k) for k in range(1, 4)] == [1, 2, 3]
    # stamps jump back (a re-synchronised upstream clock): not blocked
    assert lim.offer(4, 5 * MS, 200 * MS) == 4
    # the node clock jumps back (sim time restarted): not blocked either
    assert lim.offer(5, 20 * MS, 10 * MS) == 5


def test_recorded_pacing_sends_at_the_recorded_spacing_scaled_and_loops():
    """bag_player's and the bag source's pacing: offsets from the first log time against the clock since the
    first take, times the speed; every message once, in order; a loop starts over on a fresh clock."""
    pace = RecordedPacing([1000 * MS, 1000 * MS, 1010 * MS, 1040 * MS])  # two at once, then +10, +40 ms
    assert list(pace.take(5 * MS)) == [0, 1]  # the clock starts here
    assert list(pace.take(14 * MS)) == [] and list(pace.take(15 * MS)) == [2]
    assert not pace.at_end(loop=False)
    assert list(pace.take(25 * MS, speed=2.0)) == [3]  # 20 ms elapsed x 2 = 40 ms of the recording
    assert pace.done and pace.at_end(loop=False)
    assert not pace.at_end(loop=True) and not pace.done  # starts over
    assert list(pace.take(500 * MS)) == [0, 1] and list(pace.take_next(5)) == [2, 3] and pace.done
    assert list(RecordedPacing([]).take(0)) == [] and RecordedPacing([]).at_end(loop=False)


@pytest.mark.parametrize("rate", [0.0, -1.0, float("inf"), float("nan")])
def test_rate_limiter_rejects_bad_rates(rate):
    with pytest.raises(RateError):
        RateLimiter(rate)


def test_rate_limiter_random_offers_keep_the_spacing():
    rng = np.random.default_rng(7)
    lim = RateLimiter(60.0)
    now, stamp, out = 0, 0, []
    for _ in range(10000):  # offers (a flood with jittered stamps) and timer ticks, on a monotone clock
        now += int(rng.exponential(0.5) * MS)
        if rng.random() < 0.5:
            stamp += int(rng.exponential(1.0) * MS)
            got = lim.offer((now, stamp), stamp, now)
        else:
            got = lim.due(now)
        if got is not None:
            out.append((now, got[1]))
    clocks, stamps = np.array(out).T
    assert len(out) > 100 and lim.coalesced > 1000
    d_clock, d_stamp = np.diff(clocks), np.diff(stamps)
    assert np.all((d_stamp >= lim.period_ns) | ((d_clock >= lim.period_ns) & (d_stamp >= lim.min_stamp_ns)))
    assert len(out) <= (stamps[-1] - stamps[0]) / lim.min_stamp_ns + 1


def test_sequence_gaps_count_skips_and_restart_on_a_new_publisher():
    gaps = SequenceGaps()
    assert [gaps.observe(s) for s in (1, 2, 5, 6, 10)] == [0, 0, 2, 0, 3]
    assert gaps.observe(1) == 0 and gaps.restarts == 1  # a restarted publisher numbers from 1 again
    assert gaps.observe(3) == 1 and gaps.observe(None) == 0
    assert gaps.skipped == 6


@pytest.mark.ros
def test_health_levels_and_messages():
    from bubble_ros.nodes.health import CounterDelta, Health, Level, describe_counts

    health = Health("bubble_ros/test")
    assert health.level is Level.OK and health.message() == "running"
    health.warn("w")
    health.error("e")
    assert health.level is Level.ERROR and health.message() == "e; w"
    msg = health.report(5, {"n": 1})
    assert msg.status[0].level == bytes([Level.ERROR]) and not health.problems
    delta = CounterDelta()
    assert delta.since_last({"a": 2, "b": 0}) == {"a": 2}
    assert delta.since_last({"a": 2, "b": 3}) == {"b": 3}
    assert describe_counts({"out_of_volume": 2, "stamp_backwards": 40}) == "40 stamp backwards, 2 out of volume"


# --- processes ----------------------------------------------------------------------------------------

FRAME_NS = 20 * MS  # the scenes' frame_dt


def _scene(tmp_path, particles: int = 500):
    from bubble_ros.apps.bench_flood import light_scene

    return light_scene(particles, tmp_path)


@pytest.fixture
def flooder(ros_domain):
    from bubble_ros.apps.bench_flood import Flooder

    f = Flooder(ros_domain)
    yield f
    f.close()


def _values(flooder, name: str) -> dict[str, float]:
    out = {}
    for key, text in flooder.latest(name).items():
        try:
            out[key] = float(text)
        except ValueError:
            continue
    return out


def _ready(flooder, sim, stab) -> None:
    node = flooder.node
    assert flooder.spin_until(lambda: node.count_publishers("/bubble/film/mesh") > 0, 120), sim.log()
    assert flooder.spin_until(lambda: node.count_subscribers("/bubble/skeleton") > 0
                              and node.count_publishers("/bubble/wands") > 0
                              and node.count_subscribers("/bubble/wands") >= 2, 60), stab.log()


@pytest.mark.ros
@pytest.mark.slow
def test_flood_is_rate_limited_and_a_stalled_simulator_resumes_at_the_newest_wand(node_procs, flooder, tmp_path):
    max_rate = 50.0
    sim = node_procs("simulator", scene=str(_scene(tmp_path)), diagnostics_period_s=0.5)
    stab = node_procs("stabilizer", max_rate_hz=max_rate, hold_after_s=60.0, diagnostics_period_s=0.5)
    _ready(flooder, sim, stab)
    got = flooder.got
    # Warm-up at a camera rate until the film answers, then a quiet moment: the counters' offset
    # (wands published before the simulator's reader matched) is fixed from here on.
    for _ in range(240):  # at most 120 s: the film's first frames load its kernels
        flooder.spin(0.5, 30.0)
        if len(got.mesh_stamps) >= 5:
            break
    assert len(got.mesh_stamps) >= 5, sim.log() + stab.log()
    flooder.spin(1.5)
    offset = _values(flooder, "bubble_ros/stabilizer")["published"] - sum(
        _values(flooder, "bubble_ros/simulator")[k] for k in ("wand_messages", "skipped_messages"))

    flooder.spin(2.0, 1000.0)
    sim.proc.send_signal(signal.SIGSTOP)  # a simulator stalled mid-flood (a long step, a swapped-out process)
    try:
        wands_before = len(got.wand_stamps)
        flooder.spin(1.0, 1000.0)
        stalled_wands = len(got.wand_stamps) - wands_before
        newest_wand = got.wand_stamps[-1]
        meshes_before = len(got.mesh_stamps)
    finally:
        sim.proc.send_signal(signal.SIGCONT)
    flooder.spin(1.5, 1000.0)
    sent = flooder.sent

    stab_v = _values(flooder, "bubble_ros/stabilizer")
    # 1. Every skeleton went to the filter, but the wands are rate limited (newest wins) ...
    assert sent > 1000 and stab_v["skeletons"] > 2 * stab_v["published"] and stab_v["coalesced"] > 0, stab_v
    # ... and consecutive wand stamps are at least the limiter's spacing apart.
    spacing = np.diff(np.array(got.wand_stamps, dtype=np.int64))
    min_spacing = int(1e9 / max_rate * MIN_STAMP_FRACTION)
    assert spacing.size > 50 and spacing.min() >= min_spacing - 1, np.sort(spacing)[:10]
    # 2. The stalled simulator never saw most of the wands published meanwhile, and after SIGCONT its
    #    mesh is at the newest wand within a few meshes (a deep queue would replay the whole stall).
    assert stalled_wands >= 10, stalled_wands
    after = got.mesh_stamps[meshes_before:]
    caught_up = [i for i, s in enumerate(after) if s >= newest_wand - 3 * FRAME_NS]
    assert caught_up and caught_up[0] <= 3, (after[:8], newest_wand)
    # 3. Counters add up: every published wand was either handled or counted as skipped.
    def balanced() -> bool:
        s, m = _values(flooder, "bubble_ros/stabilizer"), _values(flooder, "bubble_ros/simulator")
        return s.get("published", -1) - m.get("wand_messages", 0) - m.get("skipped_messages", 0) == offset
    assert flooder.spin_until(balanced, 30), (_values(flooder, "bubble_ros/stabilizer"),
                                              _values(flooder, "bubble_ros/simulator"), offset)
    assert _values(flooder, "bubble_ros/simulator")["skipped_messages"] >= stalled_wands - 2
    # 4. No backlog at the end: the newest mesh is within a few frames of the newest wand.
    assert flooder.spin_until(lambda: got.mesh_stamps[-1] >= got.wand_stamps[-1] - 3 * FRAME_NS, 30)
    for proc in (stab, sim):
        assert proc.stop() == 0, proc.log()


def _wand_pair(stamp_ns: int):
    from bubble_ros.input.stabilizer import WandEstimate, WandState
    from bubble_ros.io import messages as conv

    def state(y: float) -> WandState:
        p = np.array([0.0, y, 1.3])
        return WandState(p, np.zeros(3), p, p, True)
    return conv.wands_to_msg(WandEstimate(stamp_ns, 1, state(-0.3), state(0.3)), "world")


@pytest.mark.ros
@pytest.mark.slow
def test_diagnostics_warn_while_input_is_missing_or_rejected(node_procs, flooder, tmp_path):
    from bubble_ros_msgs.msg import WandPair

    from bubble_ros.nodes import qos

    sim = node_procs("simulator", scene=str(_scene(tmp_path, 300)), diagnostics_period_s=0.3, input_timeout_s=60.0)
    stab = node_procs("stabilizer", diagnostics_period_s=0.3, input_timeout_s=1.0, no_visitor_s=0.5)
    assert flooder.spin_until(lambda: flooder.node.count_publishers("/bubble/film/mesh") > 0, 120), sim.log()
    # No skeleton at all: the stabilizer says ERROR and names the missing input.
    assert flooder.spin_until(lambda: any(s.level[0] == 2 and "no skeleton input" in s.message
                                          for s in flooder.statuses("bubble_ros/stabilizer")), 30), stab.log()

    # Only far-future wand stamps: the simulator rejects every one and keeps saying so.
    wands = flooder.node.create_publisher(WandPair, qos.WANDS, qos.WANDS_QOS)
    assert flooder.spin_until(lambda: wands.get_subscription_count() >= 2, 30)
    def feed(seconds: float) -> None:
        for _ in range(int(seconds * 30)):
            wands.publish(_wand_pair(flooder.now_ns() + 3600 * 10**9))
            flooder.spin(1 / 30)

    def rejects(s) -> bool:
        return s.level[0] >= 1 and "rejected" in s.message and "future" in s.message

    start = flooder.now_ns()
    for _ in range(20):
        feed(0.5)
        if any(rejects(s) for s in flooder.statuses("bubble_ros/simulator", since_ns=start)):
            break
    start = flooder.now_ns() + 400_000_000  # from the next full period on, every report says so
    feed(2.5)
    rejecting = flooder.statuses("bubble_ros/simulator", since_ns=start)
    assert len(rejecting) >= 3, sim.log()
    assert all(rejects(s) for s in rejecting), \
        ([(s.level, s.message) for s in rejecting], {kv.key: kv.value for kv in rejecting[-1].values})
    values = {kv.key: kv.value for kv in rejecting[-1].values}
    assert int(values["rejected_future"]) >= 60 and int(values["frames"]) == 0, values
    # diagnostics are stamped with the node clock (same host clock as ours), not with the rejected input
    stamps = flooder.diagnostics_stamps("bubble_ros/simulator", start)
    assert stamps and all(start - 10**9 <= s <= flooder.now_ns() for s in stamps), (start, stamps)

    # Skeletons with one stamp over and over: the stabilizer warns about duplicates, and nobody is tracked.
    stamp = flooder.now_ns()
    since = flooder.now_ns()
    for _ in range(60):
        flooder.publish_one(stamp)
        flooder.spin(1 / 30)
    flooder.spin(0.7)
    statuses = flooder.statuses("bubble_ros/stabilizer", since_ns=since)
    assert any(s.level[0] == 1 and "stamp duplicate" in s.message for s in statuses), \
        [(s.level, s.message) for s in statuses]
    assert any("no visitor tracked" in s.message for s in statuses), [(s.level, s.message) for s in statuses]
    for proc in (stab, sim):
        assert proc.stop() == 0, proc.log()


@pytest.mark.ros
def test_simulator_health_in_process(ros_domain, tmp_path):
    """The simulator's health checks on direct callbacks: OK while stepping, WARN on rejected stamps,
    ERROR when the tool is dry; every report keeps the established values."""
    import rclpy
    from rclpy.parameter import Parameter

    from bubble_ros.nodes.simulator import SimulatorNode

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    node = SimulatorNode(context=context, parameter_overrides=[Parameter("scene", value=str(_scene(tmp_path, 300)))])
    reports: list = []
    node.diag_pub.publish = reports.append
    try:
        t0 = node.get_clock().now().nanoseconds
        for k in range(6):
            node.on_wands(_wand_pair(t0 + k * FRAME_NS), None)
        node.on_diagnostics()
        node.on_wands(_wand_pair(t0 + 3600 * 10**9), None)
        node.on_diagnostics()
        node.on_diagnostics()  # a quiet period while the last input was rejected is still a warning
        node.driver.simulation.solution.level = 0.0
        node.on_diagnostics()
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
    ok, future, quiet, dry = (r.status[0] for r in reports)
    assert (ok.level[0], ok.message) == (0, "simulating")
    assert future.level[0] == 1 and "1 stamp in the future" in future.message
    assert quiet.level[0] == 1 and "last wand message was rejected (stamp in the future" in quiet.message
    assert dry.level[0] == 2 and dry.message.startswith("tool dry")
    keys = {kv.key for kv in ok.values}
    assert {"particles", "films", "frames", "simulated_s", "solution_level", "skipped_frames", "rejected_backwards",
            "failures", "callback_s", "frames_stepped", "substeps", "skipped_messages", "real_time_factor"} <= keys
    assert int({kv.key: kv.value for kv in ok.values}["frames"]) == 5
    assert all(r.header.stamp.sec >= t0 // 10**9 for r in reports)  # node clock, not the far-future input
