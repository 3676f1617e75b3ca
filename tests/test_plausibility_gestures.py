"""The scenes' own visitors through the hand pipeline: the film moves about as fast as the visitor's hands."""
from __future__ import annotations

import numpy as np
import pytest

from bubble_ros.apps.bench_plausibility import run_gesture
from bubble_ros.input.stabilizer import StabilizerConfig

PARTICLES = 600


@pytest.fixture(scope="module")
def up_down():
    """fig10e's up_down visitor for 7 s: the right wrist is lost for 0.3 s near 6.4 s while the hand moves on."""
    return run_gesture("fig10e", PARTICLES, 7.0)


def test_a_reacquired_hand_does_not_whip_the_film(up_down):
    """Before the stabiliser's reacquisition glide the held wand jumped 0.2 m onto the re-found hand, the rope
    tip followed at 10 m/s and the film reached 16 m/s (springs 30× their rest length) under a 0.1 m/s hand."""
    ratio, when = up_down.hand_ratio_max()
    assert up_down.report.frames == 350 and up_down.report.error is None
    assert ratio < 2.0, f"film p99 {ratio:.2f}× the visitor's hands at t = {when:.2f} s"
    assert up_down.report.stretch_max < 10.0
    glide = StabilizerConfig().reacquire_speed_mps                  # the wand may glide this much faster
    assert up_down.wand_speed_max() < glide + 2.0 * up_down.hand_speed_max + 0.5


def test_the_true_hand_speed_is_the_gestures(up_down):
    """The yardstick itself: the synthetic visitor's wrists move at ordinary hand speeds, never zero throughout."""
    assert 0.3 < up_down.hand_speed_max < 3.0
    assert np.count_nonzero(up_down.hand_speed > 0.05) > 100
