"""SimulationDriver counters: a clock jump is one event, an ordinary gap counts the frames it skipped.

ROS-free: the driver is stepped with stamps directly (no node clock unless a test passes one).
"""
from __future__ import annotations

import numpy as np
import pytest

from bubble_ros.core.driver import SimulationDriver
from bubble_ros.core.errors import FilmError
from bubble_ros.core.model import Control

NS = 1_000_000_000
YEAR = 365 * 86400 * NS
WALL = 1_750_000_000 * NS           # a wall-clock stamp (2025)
LEFT0, RIGHT0 = np.array([-0.35, 0.0, 1.3]), np.array([0.35, 0.0, 1.3])


@pytest.fixture(scope="module")
def film():
    """One small film for the module (each test drives it on with a fresh driver)."""
    from bubble_ros.core.hard_cases import prepare_scene
    from bubble_ros.core.simulation import Simulation

    return Simulation(prepare_scene("default", particles=120))


def _rest() -> Control:
    return Control(left=LEFT0.copy(), right=RIGHT0.copy())


def _run(driver: SimulationDriver, stamps: list[int], now_ns: int | None = None) -> None:
    for stamp in stamps:
        driver.on_control(stamp, _rest(), now_ns)


def test_a_jump_of_years_is_one_clock_jump_not_skipped_frames(film):
    d = SimulationDriver(film, max_catchup_frames=5)
    bag = [NS + k * d.frame_ns for k in range(4)]              # a bag's 1970 stamps
    live = [WALL + k * d.frame_ns for k in range(4)]            # then wall-clock stamps, 55 years later
    _run(d, bag + live, now_ns=WALL)
    assert d.counters.clock_jumps == 1
    assert d.counters.skipped_frames == 0
    assert d.counters.frames == 3 + 5 + 3                       # the jump still steps its catch-up frames
    assert d.frame_stamp_ns == live[-1]                         # and the clock follows the new timeline
    assert d.counters.resyncs == 0 and d.counters.rejected_future == 0


def test_an_ordinary_gap_still_counts_its_skipped_frames(film):
    d = SimulationDriver(film, max_catchup_frames=5)
    gap_frames = NS // d.frame_ns                               # a 1 s pause (50 frames of 20 ms)
    _run(d, [WALL, WALL + d.frame_ns, WALL + d.frame_ns + NS])
    assert d.counters.clock_jumps == 0
    assert d.counters.skipped_frames == gap_frames - 5
    assert d.frame_stamp_ns == WALL + d.frame_ns + NS


def test_the_jump_horizon_is_the_window_future_margin_unless_given(film):
    assert SimulationDriver(film).jump_horizon_ns == 2 * NS
    d = SimulationDriver(film, max_catchup_frames=5, jump_horizon_s=0.5)
    _run(d, [WALL, WALL + d.frame_ns, WALL + d.frame_ns + NS])  # 1 s > 0.5 s: a jump now
    assert (d.counters.clock_jumps, d.counters.skipped_frames) == (1, 0)
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(FilmError):
            SimulationDriver(film, jump_horizon_s=bad)


def test_many_jumps_keep_skipped_frames_bounded_by_the_ordinary_gaps(film):
    """Day-long mix: 1970 bag stamps and wall-clock ones alternating, with 0.3 s gaps in between."""
    d = SimulationDriver(film, max_catchup_frames=5)
    stamps = []
    for cycle in range(6):                                          # odd cycles: wall clock, even: 1970
        base = (WALL if cycle % 2 else NS) + cycle * YEAR // 100
        stamps += [base + k * 15 * d.frame_ns for k in range(3)]   # 0.3 s apart: 10 frames skipped each
    _run(d, stamps)
    assert d.counters.clock_jumps == 3                              # forward to the wall clock
    assert d.counters.resyncs == 2                                  # back to 1970
    assert d.counters.skipped_frames == 6 * 2 * (15 - 5)
