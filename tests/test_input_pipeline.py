"""HandInput end to end on synthetic streams, and configs from flat parameter mappings."""
import numpy as np
import pytest

from bubble_ros.input.bodies import BodySelectorConfig
from bubble_ros.input.errors import InputError
from bubble_ros.input.filters import FilterMethod
from bubble_ros.input.pipeline import HandInput
from bubble_ros.input.synthetic import Gesture, SyntheticSource


def test_second_visitor_never_takes_the_wands_and_lost_frames_hold():
    # the selector forgets a driver unseen longer than its timeout (then the next body may drive, by design);
    # a timeout above the noise model's longest body loss (30 frames, 1 s) keeps this about brief losses
    hi = HandInput(selector=BodySelectorConfig(timeout_s=1.5))
    ids, held = set(), 0
    for s in SyntheticSource(Gesture.BOTH_CIRCLE, seed=1, second_visitor=True):
        e = hi.step(s.noisy, s.truth.stamp_ns)
        assert e is not None
        ids.add(e.body_id)
        if not any(f.body_id == 1 for f in s.noisy):
            held += 1
            assert not e.left.tracked and not e.right.tracked
    assert ids == {1}
    assert held > 0
    assert hi.counters["body_switch"] == 0 and hi.counters["body_switch"] == hi.selector.counters["switch"]


def test_empty_scene_gives_nothing_until_someone_appears():
    hi = HandInput()
    assert hi.step([], 1) is None


def test_configs_round_trip_through_flat_parameters():
    """The nodes build these configs from flat ROS parameters with bubble_ros.config."""
    from bubble_ros.config import build_config, flatten, nest
    from bubble_ros.input.bodies import BodySelectorConfig
    from bubble_ros.input.stabilizer import RotationInput, StabilizerConfig

    flat = flatten(StabilizerConfig())
    assert None not in flat.values()              # every field can be declared as a typed ROS parameter
    flat.update({"method": "bspline_foaw", "bspline.pull_time_s": 0.1, "camera_rotation": "quaternion",
                 "camera_quaternion_xyzw": [0.0, 0.0, 0.0, 2.0]})
    cfg = build_config(StabilizerConfig, nest(flat))
    assert cfg.method is FilterMethod.BSPLINE_FOAW and cfg.bspline.pull_time_s == 0.1   # exact: copied
    assert cfg.camera_rotation is RotationInput.QUATERNION
    np.testing.assert_allclose(cfg.rotation(), np.eye(3), rtol=1e-12, atol=1e-12)
    with pytest.raises(InputError, match="pull_time_s"):
        build_config(StabilizerConfig, nest({"bspline.pull_time_s": -1.0}))
    assert build_config(BodySelectorConfig, {"switch_margin_m": 0.5}).switch_margin_m == 0.5


def _one_body(stamp_ns: int):
    from bubble_ros.input.skeleton import JOINT_NAMES, make_frame

    return make_frame(stamp_ns, 1, np.tile(np.array([0.1, 0.0, 2.5], np.float32), (len(JOINT_NAMES), 1)))


def test_hold_timer_holds_only_after_silence_one_period_per_firing_and_never_ahead_of_the_clock():
    from bubble_ros.input.pipeline import HoldConfig

    hi = HandInput(hold=HoldConfig(hold_after_s=1.0, hold_rate_hz=10.0))
    ms = 1_000_000
    assert hi.tick(5_000 * ms) is None                        # nobody seen yet
    assert hi.offer(_one_body(1_000 * ms), now_ns=1_000 * ms).left.tracked
    assert hi.tick(1_999 * ms) is None                        # silent for less than hold_after_s
    held = hi.tick(2_000 * ms)
    assert held.stamp_ns == 1_100 * ms and not held.left.tracked and not held.right.tracked
    assert hi.tick(2_100 * ms).stamp_ns == 1_200 * ms         # one period past the last accepted stamp
    # a camera stamping ahead of its arrival: the held stamp is clamped to the clock, never ahead of it
    hi.offer(_one_body(9_000 * ms), now_ns=8_000 * ms)
    assert hi.tick(9_050 * ms).stamp_ns == 9_050 * ms
    assert hi.tick(9_050 * ms) is None                        # nothing new at the same time
    assert hi.tick(9_100 * ms).stamp_ns == 9_100 * ms


def test_timer_firings_with_tick_hold_as_the_node_would_and_offer_restarts_the_silence():
    from bubble_ros.input.pipeline import HoldConfig

    hi = HandInput(hold=HoldConfig(hold_after_s=0.5, hold_rate_hz=10.0))
    ms = 1_000_000
    assert hi.timer_firings(1_000 * ms) == []                 # starts the clock
    hi.offer(_one_body(1_000 * ms), now_ns=1_000 * ms)
    fired = hi.timer_firings(1_840 * ms)                      # from one period before the first that can hold
    assert fired == [1_400 * ms, 1_500 * ms, 1_600 * ms, 1_700 * ms, 1_800 * ms]
    held = [hi.tick(t) for t in fired]
    assert held[0] is None and [e.stamp_ns for e in held[1:]] == [1_100 * ms, 1_200 * ms, 1_300 * ms, 1_400 * ms]
    hi.offer(_one_body(1_840 * ms), now_ns=1_840 * ms)        # the visitor is back
    assert all(hi.tick(t) is None for t in hi.timer_firings(2_300 * ms))   # silent for less than 0.5 s again
    assert hi.offer(_one_body(2_300 * ms), now_ns=2_300 * ms).left.tracked
