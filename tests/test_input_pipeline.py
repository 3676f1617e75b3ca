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
