"""Stamp window: no stamp sequence (jumps, duplicates, far future, far past, restarts) stops the output.

Property tests drive StampWindow, WandStabilizer and SimulationDriver with random stamp sequences and a
node clock that may step, then check that a run of ordinary stamps near the clock is followed again
within a bounded number of messages, and that nothing non-finite comes out on the way.
"""
from __future__ import annotations

import math
from enum import Enum

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from bubble_ros.core.driver import SimulationDriver
from bubble_ros.core.errors import FilmError
from bubble_ros.core.model import Control
from bubble_ros.core.timeline import StampVerdict, StampWindow, StampWindowParams
from bubble_ros.input.bodies import BodySelector, BodySelectorConfig
from bubble_ros.input.errors import InputError
from bubble_ros.input.skeleton import JOINT_INDEX, JOINT_NAMES, make_frame
from bubble_ros.input.stabilizer import StabilizerConfig, WandStabilizer

NS = 1_000_000_000
MS = 1_000_000
PERIOD = 33_333_333                 # a 30 Hz camera
YEAR = 365 * 86400 * NS
NOW0 = 1_750_000_000 * NS           # the node clock at the start (2025)
PARAMS = StampWindowParams(future_margin_s=2.0, reset_gap_s=0.5)
MARGIN, GAP = 2 * NS, NS // 2
RESUME = 8                          # ordinary messages after the random sequence

LEFT_CAM, RIGHT_CAM = np.array([-0.3, 0.25, 2.15]), np.array([0.3, 0.25, 2.15])
LEFT0, RIGHT0 = np.array([-0.35, 0.0, 1.3]), np.array([0.35, 0.0, 1.3])


class Jump(Enum):
    """One event of a random stamp sequence."""

    NORMAL = "normal"           # the clock minus a small latency
    DUPLICATE = "duplicate"     # the previous stamp again
    LATE = "late"               # a little before the previous stamp (up to a bit beyond the reset gap)
    AHEAD = "ahead"             # ahead of the clock, within the margin
    FAR_FUTURE = "far_future"   # beyond the margin, up to ten years
    FAR_PAST = "far_past"       # somewhere in 1970..1980
    RESTART = "restart"         # a restarted source: a burst of 1970 stamps from ~1 s
    CLOCK_STEP = "clock_step"   # the node clock itself steps (NTP) by up to a year either way
    ANY = "any"                 # any 63-bit value, negative included


EVENTS = st.lists(st.tuples(st.sampled_from(list(Jump)), st.floats(0.0, 1.0), st.integers(1, 6),
                            st.integers(-(2**62), 2**62), st.booleans()), max_size=25)


def stamp_sequence(events, clocked: bool) -> tuple[list[tuple[int, int | None, bool]], int]:
    """(stamp, node clock or None, flag) per message, and the clock at the end."""
    now, prev, out = NOW0, NOW0, []
    for kind, u, n, anything, flag in events:
        now += int(u * 100 * MS)
        if kind is Jump.CLOCK_STEP:
            now += int((2.0 * u - 1.0) * YEAR)
            continue
        stamps = {
            Jump.NORMAL: [now - int(u * 50 * MS)],
            Jump.DUPLICATE: [prev],
            Jump.LATE: [prev - 1 - int(u * 0.6 * NS)],
            Jump.AHEAD: [now + int(u * MARGIN)],
            Jump.FAR_FUTURE: [now + MARGIN + 1 + int(u * 10 * YEAR)],
            Jump.FAR_PAST: [int(u * 10 * YEAR)],
            Jump.RESTART: [NS + int(u * NS) + k * PERIOD for k in range(n)],
            Jump.ANY: [anything],
        }[kind]
        for s in stamps:
            out.append((s, now if clocked else None, flag))
            prev = s
    return out, now


def resume_sequence(now: int, clocked: bool) -> list[tuple[int, int | None]]:
    """Ordinary 30 Hz stamps just behind a clock that goes on from `now`."""
    return [(now + (k + 1) * PERIOD - 5 * MS, now + (k + 1) * PERIOD if clocked else None) for k in range(RESUME)]


def first_output(outputs: list) -> int:
    """Index of the first message with output; every later one must have output too."""
    first = next((i for i, o in enumerate(outputs) if o), len(outputs))
    assert first < len(outputs), "output never resumed"
    assert all(outputs[first + 1:]), f"output stopped again after resuming: {outputs}"
    return first


# ---------------------------------------------------------------------------------------- StampWindow
def test_params_are_validated():
    for bad in ({"future_margin_s": 0.0}, {"future_margin_s": math.nan}, {"reset_gap_s": -1.0},
                {"reset_gap_s": math.inf}, {"future_margin_s": "2"}, {"reset_gap_s": True}):
        with pytest.raises(FilmError, match=next(iter(bad))):
            StampWindowParams(**bad)
    with pytest.raises(InputError, match="future_margin_s"):
        StabilizerConfig(future_margin_s=0.0)
    with pytest.raises(InputError, match="reset_gap_s"):
        StabilizerConfig(reset_gap_s=1e9)
    assert StabilizerConfig(future_margin_s=5.0, reset_gap_s=1.0).stamp_window() == StampWindowParams(5.0, 1.0)


def test_the_rules_one_by_one():
    w = StampWindow(PARAMS)
    assert set(w.counters) == {v.value for v in StampVerdict} and not any(w.counters.values())
    assert w.check(NOW0, NOW0) is StampVerdict.ACCEPTED
    assert w.check(NOW0, NOW0) is StampVerdict.DUPLICATE
    assert w.check(NOW0 - GAP, NOW0) is StampVerdict.BACKWARDS               # the gap itself: a late sample
    assert w.check(NOW0 + 10 * YEAR, NOW0) is StampVerdict.FUTURE
    assert w.last_ns == NOW0                                                  # rejected: unchanged
    assert w.check(NOW0 + MARGIN, NOW0) is StampVerdict.ACCEPTED              # exactly the margin: accepted
    assert w.check(NOW0 + 10 * YEAR, None) is StampVerdict.ACCEPTED           # offline: no future check
    assert w.check(NS, NOW0) is StampVerdict.RESYNC                           # 1970: the past is never rejected
    assert w.last_ns == NS
    assert w.check(NS + PERIOD, NOW0) is StampVerdict.ACCEPTED
    assert w.counters == {"accepted": 4, "duplicate": 1, "backwards": 1, "future": 1, "resync": 1}


def test_a_short_step_back_resyncs_on_the_second_rising_stamp():
    """A late sample is rejected; two rising stamps behind the last one are a new timeline (a clock
    stepped back by less than the reset gap), so the output does not stall for the whole step."""
    w = StampWindow(PARAMS)
    w.check(NOW0)
    assert w.check(NOW0 - 300 * MS) is StampVerdict.BACKWARDS
    assert w.check(NOW0 - 300 * MS + PERIOD) is StampVerdict.RESYNC
    assert w.check(NOW0 - 300 * MS + 2 * PERIOD) is StampVerdict.ACCEPTED
    # interleaved late samples of another source never take over: each is rejected
    w = StampWindow(PARAMS)
    for k in range(20):
        assert w.check(NOW0 + k * PERIOD) is StampVerdict.ACCEPTED
        assert w.check(NOW0 + k * PERIOD - 100 * MS) is StampVerdict.BACKWARDS


@settings(max_examples=100, deadline=None, derandomize=True)
@given(events=EVENTS, clocked=st.booleans())
def test_window_always_resumes(events, clocked):
    w = StampWindow(PARAMS)
    seq, now = stamp_sequence(events, clocked)
    for stamp, clock, _ in seq:
        before = w.last_ns
        v = w.check(stamp, clock)
        assert (v is StampVerdict.FUTURE) == (clock is not None and stamp > clock + MARGIN)
        if v.accepted:
            assert w.last_ns == stamp
            assert v is StampVerdict.RESYNC or before is None or stamp > before
            assert v is StampVerdict.ACCEPTED or stamp < before
        else:
            assert w.last_ns == before
    assert sum(w.counters.values()) == len(seq)
    verdicts = [w.check(s, c) for s, c in resume_sequence(now, clocked)]
    first = first_output([v.accepted for v in verdicts])
    assert first <= 1, verdicts
    assert all(v is StampVerdict.ACCEPTED for v in verdicts[first + 1:])


# ------------------------------------------------------------------------------------- WandStabilizer
def skeleton(stamp: int, k: int = 0, body: int = 1):
    pos = np.zeros((len(JOINT_NAMES), 3))
    pos[:, 2] = 2.5
    wobble = np.array([0.02 * math.sin(0.3 * k), 0.0, 0.0])
    pos[JOINT_INDEX["wrist_left"]], pos[JOINT_INDEX["wrist_right"]] = LEFT_CAM + wobble, RIGHT_CAM - wobble
    return make_frame(stamp, body, pos)


def _finite(estimate) -> bool:
    return all(np.all(np.isfinite(a)) for hand in (estimate.left, estimate.right)
               for a in (hand.position, hand.velocity, hand.raw_position, hand.smoothed_position))


def test_stabilizer_follows_a_future_stamp_and_a_restart():
    s = WandStabilizer(StabilizerConfig())
    for k in range(10):
        assert s.update(skeleton(NOW0 + k * PERIOD, k), NOW0 + k * PERIOD) is not None
    t = NOW0 + 10 * PERIOD
    assert s.update(skeleton(t + 10 * YEAR), t) is None and s.counters["stamp_future"] == 1
    assert s.update(skeleton(t + PERIOD, 11), t + PERIOD) is not None             # not locked out
    assert s.hold(t + 10 * YEAR, t) is None and s.counters["stamp_future"] == 2
    e = s.update(skeleton(NS, 12), t + 2 * PERIOD)                                # restarted source, 1970
    assert e is not None and e.left.tracked and s.counters["stamp_resync"] == 1
    for k in range(1, 5):
        assert s.update(skeleton(NS + k * PERIOD, 12 + k), t + (2 + k) * PERIOD) is not None
    assert s.last_stamp_ns == NS + 4 * PERIOD


@settings(max_examples=60, deadline=None, derandomize=True)
@given(events=EVENTS, clocked=st.booleans())
def test_stabilizer_always_resumes(events, clocked):
    s = WandStabilizer(StabilizerConfig())
    seq, now = stamp_sequence(events, clocked)
    for k, (stamp, clock, as_hold) in enumerate(seq):
        e = s.hold(stamp, clock) if as_hold else s.update(skeleton(stamp, k), clock)
        if e is not None:
            assert e.stamp_ns == stamp and _finite(e)
            assert clock is None or stamp <= clock + MARGIN
    estimates = [s.update(skeleton(st_, k), c) for k, (st_, c) in enumerate(resume_sequence(now, clocked))]
    first = first_output([e is not None for e in estimates])
    assert first <= 1
    for e in estimates[first:]:
        assert _finite(e) and e.left.tracked and e.right.tracked


def test_selector_forgets_a_far_future_bystander():
    """A bystander's frame stamped ten years ahead must not keep the wands away from the visitor."""
    sel = BodySelector(BodySelectorConfig(timeout_s=0.5, switch_margin_m=0.3, switch_time_s=0.5))
    near, far = np.zeros((len(JOINT_NAMES), 3)), np.zeros((len(JOINT_NAMES), 3))
    near[:] = [0.0, 0.0, 2.5]
    far[:] = [1.5, 0.0, 3.5]
    assert sel.offer(make_frame(NOW0, 1, near))
    sel.offer(make_frame(NOW0 + 10 * YEAR, 2, far))           # expires the visitor: the bystander drives
    assert sel.offer(make_frame(NOW0 + PERIOD, 1, near))      # the next ordinary frame takes the wands back
    assert all(sel.offer(make_frame(NOW0 + k * PERIOD, 1, near)) for k in range(2, 30))


# ----------------------------------------------------------------------------------- SimulationDriver
@pytest.fixture(scope="module")
def film():
    """One small film for the whole module (a fresh driver per example drives it on, like a long day)."""
    from bubble_ros.core.hard_cases import prepare_scene
    from bubble_ros.core.simulation import Simulation

    return Simulation(prepare_scene("default", particles=120))


def _control(k: int) -> Control:
    d = np.array([0.0, 0.03 * math.sin(0.2 * k), 0.02 * math.cos(0.2 * k)])
    return Control(left=LEFT0 + d, right=RIGHT0 + d)


def _film_ok(result) -> bool:
    p = result.snapshot.positions
    return p.shape[0] > 0 and bool(np.all(np.isfinite(p)))


def test_driver_follows_a_far_future_stamp_and_a_restart(film):
    d = SimulationDriver(film)
    t0 = film.time
    assert d.on_control(NOW0, _control(0), NOW0) is None                  # fixes the origin
    r = d.on_control(NOW0 + 3 * d.frame_ns, _control(1), NOW0)
    assert r.frames_stepped == 3 and r.stamp_ns == NOW0 + 3 * d.frame_ns
    assert d.on_control(NOW0 + 10 * YEAR, _control(2), NOW0) is None
    assert d.counters.rejected_future == 1 and d.frame_stamp_ns == NOW0 + 3 * d.frame_ns
    r = d.on_control(NOW0 + 4 * d.frame_ns, _control(3), NOW0)
    assert r.frames_stepped == 1                                          # no frames skipped for the future one
    r = d.on_control(NS, _control(4), NOW0)                               # a restarted upstream, 1970
    assert d.counters.resyncs == 1 and r.frames_stepped == 1 and r.stamp_ns == NS and _film_ok(r)
    assert film.time - t0 == pytest.approx(5 * film.scene.frame_dt)        # the film went on, not reset
    r = d.on_control(NS + 2 * d.frame_ns, _control(5), NOW0)
    assert r.frames_stepped == 2 and r.stamp_ns == NS + 2 * d.frame_ns
    assert d.counters.rejected_backwards == 0 and d.counters.skipped_frames == 0


@settings(max_examples=50, deadline=None, derandomize=True)
@given(events=EVENTS, clocked=st.booleans())
def test_driver_always_resumes_and_the_film_stays_finite(film, events, clocked):
    d = SimulationDriver(film, max_catchup_frames=1)
    seq, now = stamp_sequence(events, clocked)
    last_frame = None
    for k, (stamp, clock, _) in enumerate(seq):
        resyncs = d.counters.resyncs
        r = d.on_control(stamp, _control(k), clock)
        if r is None:
            continue
        assert _film_ok(r) and r.stamp_ns <= stamp
        assert clock is None or r.stamp_ns <= clock + MARGIN
        # mesh stamps rise between resyncs
        assert last_frame is None or d.counters.resyncs > resyncs or r.stamp_ns > last_frame
        last_frame = r.stamp_ns
    results = [d.on_control(s, _control(k), c) for k, (s, c) in enumerate(resume_sequence(now, clocked))]
    # <= 2 messages for the window to accept, + 1 when the first accepted stamp is less than a frame
    # (20 ms) past the film's last frame
    assert first_output([r is not None for r in results]) <= 2
    assert all(_film_ok(r) for r in results if r is not None)
