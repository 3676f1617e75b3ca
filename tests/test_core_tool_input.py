"""Wand input checks (checked_control) and how the wire follows the wands: bounded tip speed, bounded stretch."""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra import numpy as hnp

from bubble_ros.core.errors import FilmError
from bubble_ros.core.model import Control
from bubble_ros.core.tools import Ring, Rope, ToolKind, ToolParams, _follow_pair, checked_control

DT = 0.02
VECTOR_FIELDS = ("left", "right", "left_velocity", "right_velocity")
BAD_NUMBERS = (math.nan, math.inf, -math.inf, 1e300, -1e300)
STRETCH_TOL = 1e-6


def _stretch(rope: Rope) -> np.ndarray:
    """Segment length / rest length of every segment of the closed rope."""
    p = rope.points
    return np.linalg.norm(np.diff(np.concatenate([p, p[:1]]), axis=0), axis=1) / rope.rest


def _rope_state(rope: Rope) -> tuple:
    return (rope.points.copy(), rope.prev.copy(), rope.left.copy(), rope.right.copy(),
            rope.left_velocity.copy(), rope.right_velocity.copy(), rope.point_velocity.copy())


def _ring_state(ring: Ring) -> tuple:
    return (ring.points.copy(), ring.center.copy(), ring.normal.copy(), ring.e1.copy(), ring.velocity.copy(),
            ring.point_velocity.copy())


def _same(a: tuple, b: tuple) -> bool:
    return len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def _ok_control(**overrides) -> Control:
    values = dict(left=np.array([-0.35, 0.0, 1.3]), right=np.array([0.35, 0.0, 1.3]),
                  left_velocity=np.array([0.1, 0.0, 0.0]), right_velocity=np.array([0.0, -0.2, 0.0]))
    values.update(overrides)
    return Control(**values)


@pytest.fixture(scope="module")
def settled_rope() -> Rope:
    return Rope(ToolParams())


@pytest.fixture
def rope(settled_rope: Rope) -> Rope:
    return copy.deepcopy(settled_rope)


# ------------------------------------------------------------------------------------------ checked_control

def test_defaults_of_the_new_tool_fields():
    p = ToolParams()
    assert (p.workspace_radius, p.max_input_speed, p.max_rope_stretch, p.max_tip_speed) == (20.0, 1000.0, 0.02, 15.0)


def test_checked_control_returns_new_float64_arrays_and_mutates_nothing():
    left = [-0.35, 0, 1]                                 # a list of ints and floats
    right = np.array([1, 2, 3], dtype=np.int32)
    lv = np.array([0.5, 0.25, 0.0], dtype=np.float32)
    rv = np.array([0.0, 1.0, 2.0])
    control = Control(left=left, right=right, left_velocity=lv, right_velocity=rv, left_tracked=np.bool_(False))
    before = copy.deepcopy(control)
    out = checked_control(control, ToolParams())
    for name in VECTOR_FIELDS:
        a = getattr(out, name)
        assert isinstance(a, np.ndarray) and a.dtype == np.float64 and a.shape == (3,)
        assert np.array_equal(a, np.asarray(getattr(before, name), np.float64))
        assert a is not getattr(control, name) and not np.shares_memory(a, np.asarray(getattr(control, name)))
    assert out.left_tracked is False and out.right_tracked is True
    assert control.left == before.left and control.left_tracked == before.left_tracked
    for name in ("right", "left_velocity", "right_velocity"):
        assert np.array_equal(getattr(control, name), getattr(before, name))
        assert getattr(control, name).dtype == getattr(before, name).dtype
    out.right[0] = 99.0                                  # the copy is independent of the input
    assert rv[0] == 0.0 and right[0] == 1


@pytest.mark.parametrize("field", VECTOR_FIELDS)
@pytest.mark.parametrize("bad", BAD_NUMBERS)
@pytest.mark.parametrize("tracked", [True, False])
def test_non_finite_or_huge_values_name_the_field(field, bad, tracked):
    for component in range(3):
        v = np.array([0.1, 0.2, 0.3])
        v[component] = bad
        control = _ok_control(**{field: v}, left_tracked=tracked, right_tracked=tracked)
        with pytest.raises(FilmError, match=rf"control\.{field}\b"):
            checked_control(control, ToolParams())


@pytest.mark.parametrize("bad", [None, "abc", "1 2 3", b"123", 1.0, [1.0, 2.0], [1, 2, 3, 4], [[1.0, 2.0, 3.0]],
                                 np.zeros((1, 3)), np.zeros((3, 1)), np.zeros(0), np.zeros((3, 3)),
                                 np.array(0.5), np.zeros(3, complex), np.zeros(3, bool), np.array(["1", "2", "3"]),
                                 np.zeros(3, "datetime64[s]"), np.array([1.0, None, 2.0], dtype=object),
                                 ["1", "2", "3"], [1.0, "x", 2.0], [10 ** 400, 0, 0], {"x": 1}, (v for v in "abc"),
                                 [True, False, True], object()])
@pytest.mark.parametrize("field", VECTOR_FIELDS)
def test_wrong_types_and_shapes_name_the_field(field, bad):
    with pytest.raises(FilmError, match=rf"control\.{field}\b"):
        checked_control(_ok_control(**{field: bad}), ToolParams())


class _Hostile:
    """An object whose every conversion to an array fails in an unusual way."""

    def __array__(self, *args, **kwargs):
        raise ZeroDivisionError("no array for you")

    def __len__(self):
        raise RuntimeError("no length either")

    def __repr__(self):
        raise KeyError("and no repr")


def test_hostile_objects_and_non_controls_give_film_error():
    with pytest.raises(FilmError, match=r"control\.left"):
        checked_control(_ok_control(left=_Hostile()), ToolParams())
    for not_a_control in (None, "control", 3, [1, 2, 3], _Hostile()):
        with pytest.raises(FilmError, match="control"):
            checked_control(not_a_control, ToolParams())
    for flag in ("yes", None, 1, 0.0, np.array([True])):
        with pytest.raises(FilmError, match=r"control\.right_tracked"):
            checked_control(_ok_control(right_tracked=flag), ToolParams())


def test_array_subclasses_come_back_as_plain_arrays():
    masked = np.ma.masked_array([0.1, 0.2, 0.3], mask=[False, True, False])
    out = checked_control(_ok_control(left=masked, right=np.array([0.0, 1.0, 2.0])[::1]), ToolParams())
    assert type(out.left) is np.ndarray and np.array_equal(out.left, [0.1, 0.2, 0.3])


def test_long_double_overflow_and_huge_integers_are_rejected_quietly():
    big = np.array([np.longdouble(10) ** 400, 0, 0], dtype=np.longdouble)
    with pytest.raises(FilmError, match=r"control\.left"):
        checked_control(_ok_control(left=big), ToolParams())
    with pytest.raises(FilmError, match=r"control\.right_velocity"):
        checked_control(_ok_control(right_velocity=np.array([2 ** 63 - 1, 0, 0], dtype=np.int64)), ToolParams())


def test_workspace_radius_and_max_input_speed():
    p = ToolParams(max_input_speed=100.0)
    checked_control(_ok_control(left=np.array([0.0, 19.99, 0.0]), right_velocity=np.array([0.0, 0.0, -99.9])), p)
    with pytest.raises(FilmError, match=r"control\.left\b.*workspace_radius"):
        checked_control(_ok_control(left=np.array([12.0, 12.0, 12.0])), p)         # 20.8 m from the origin
    with pytest.raises(FilmError, match=r"control\.right\b.*workspace_radius"):
        checked_control(_ok_control(right=np.array([0.0, 0.0, -20.01]), right_tracked=False), p)
    with pytest.raises(FilmError, match=r"control\.left_velocity.*max_input_speed"):
        checked_control(_ok_control(left_velocity=np.array([60.0, 60.0, 60.0])), p)  # 104 m/s
    with pytest.raises(FilmError, match=r"control\.right_velocity.*max_input_speed"):
        checked_control(_ok_control(right_velocity=np.array([-100.5, 0.0, 0.0])), p)
    wide = ToolParams(workspace_radius=100.0, max_input_speed=500.0)
    out = checked_control(_ok_control(left=np.array([12.0, 12.0, 12.0]),
                                      left_velocity=np.array([60.0, 60.0, 60.0])), wide)
    assert np.array_equal(out.left, [12.0, 12.0, 12.0])


_any_value = st.one_of(
    st.none(), st.text(max_size=5), st.binary(max_size=5), st.booleans(),
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-10 ** 500, 10 ** 500),
    st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10 ** 400, 10 ** 400),
                       st.text(max_size=2), st.none(), st.booleans()), max_size=5),
    hnp.arrays(st.one_of(hnp.scalar_dtypes(), hnp.byte_string_dtypes(), hnp.unicode_string_dtypes()),
               hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4)),
    hnp.arrays(st.sampled_from([np.float16, np.float32, np.float64, np.longdouble, np.int8, np.uint64]), (3,)),
)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(field=st.sampled_from(VECTOR_FIELDS + ("left_tracked", "right_tracked")), value=_any_value)
def test_any_input_gives_a_checked_control_or_a_film_error(field, value):
    control = _ok_control(**{field: value})
    try:
        out = checked_control(control, ToolParams())
    except FilmError as exc:
        assert field in str(exc)
        return
    for name in VECTOR_FIELDS:
        a = getattr(out, name)
        assert a.dtype == np.float64 and a.shape == (3,) and np.all(np.isfinite(a))
    assert isinstance(out.left_tracked, bool) and isinstance(out.right_tracked, bool)
    assert np.linalg.norm(out.left) <= 20.0 and np.linalg.norm(out.right) <= 20.0
    assert np.linalg.norm(out.left_velocity) <= 1000.0 and np.linalg.norm(out.right_velocity) <= 1000.0


# ------------------------------------------------------------------------------- wires keep their state

@pytest.mark.parametrize("field", VECTOR_FIELDS)
@pytest.mark.parametrize("bad", BAD_NUMBERS)
@pytest.mark.parametrize("tracked", [True, False])
def test_rope_update_rejects_bad_input_and_keeps_its_state(rope, field, bad, tracked):
    for _ in range(3):                                   # a rope in motion, not just at rest
        rope.update(_ok_control(left=np.array([-0.3, 0.1, 1.35])), DT)
    before = _rope_state(rope)
    with pytest.raises(FilmError, match=rf"control\.{field}\b"):
        rope.update(_ok_control(**{field: np.array([0.0, bad, 0.0])}, left_tracked=tracked,
                                right_tracked=tracked), DT)
    assert _same(before, _rope_state(rope))
    assert all(np.all(np.isfinite(a)) for a in before)
    rope.update(_ok_control(), DT)                       # and it carries on
    assert np.all(np.isfinite(rope.points))


@pytest.mark.parametrize("field", VECTOR_FIELDS)
@pytest.mark.parametrize("bad", BAD_NUMBERS)
def test_ring_update_rejects_bad_input_and_keeps_its_state(field, bad):
    ring = Ring(ToolParams(kind=ToolKind.SINGLE_RING))
    ring.update(_ok_control(right_velocity=np.array([0.0, 3.0, 0.0])), DT)
    before = _ring_state(ring)
    with pytest.raises(FilmError, match=rf"control\.{field}\b"):
        ring.update(_ok_control(**{field: np.array([bad, 0.0, 0.0])}), DT)
    assert _same(before, _ring_state(ring))
    assert all(np.all(np.isfinite(a)) for a in before)


@pytest.mark.parametrize("dt", [0.0, -0.02, math.nan, math.inf, None, "0.02", True])
def test_bad_frame_dt_is_a_film_error_and_changes_nothing(rope, dt):
    ring = Ring(ToolParams(kind=ToolKind.SINGLE_RING))
    for wire, state in ((rope, _rope_state), (ring, _ring_state)):
        before = state(wire)
        with pytest.raises(FilmError, match="dt"):
            wire.update(_ok_control(), dt)
        assert _same(before, state(wire))


def test_a_wand_at_1e300_then_ordinary_frames_keep_the_rope_finite(rope):
    """Measured defect 1: before, a wand at 1e300 m left the rope non-finite and later frames raised LinAlgError."""
    with pytest.raises(FilmError, match=r"control\.left"):
        rope.update(_ok_control(left=np.array([1e300, 0.0, 1.3])), DT)
    for _ in range(20):
        rope.update(_ok_control(), DT)
    assert np.all(np.isfinite(rope.points)) and np.all(np.isfinite(rope.prev))


def test_start_tips_are_checked_and_clamped_to_the_span():
    with pytest.raises(FilmError, match=r"tool\.left0"):
        Rope(ToolParams(left0=(30.0, 0.0, 0.0)))
    with pytest.raises(FilmError, match=r"tool\.right0"):
        Ring(ToolParams(kind=ToolKind.SINGLE_RING, right0=(0.0, math.nan, 1.0)))
    rope = Rope(ToolParams(left0=(-1.5, 0.0, 1.3), right0=(1.5, 0.0, 1.3)))
    assert rope.tip_distance() == pytest.approx(rope.max_span, rel=1e-12)
    assert np.allclose(0.5 * (rope.left + rope.right), [0.0, 0.0, 1.3])
    assert _stretch(rope).max() <= 1.02 + STRETCH_TOL


# --------------------------------------------------------------------------------- the rope keeps a length

def test_rope_at_rest_is_unchanged_by_the_limits(settled_rope):
    # the limits only act beyond 2 % stretch: at rest the rope sags by gravity 0.83 % at most
    assert _stretch(settled_rope).max() < 1.01
    loose = Rope(ToolParams(max_rope_stretch=1.0, max_tip_speed=1000.0))
    assert np.array_equal(loose.points, settled_rope.points)


def test_wands_three_metres_apart_do_not_stretch_the_rope(rope):
    """Measured defect 2: before, wands 3 m apart stretched the top strand to 3.75x (max segment 3.84x)."""
    p = rope.params
    for _ in range(150):
        rope.update(_ok_control(left=np.array([-1.5, 0.0, 1.3]), right=np.array([1.5, 0.0, 1.3])), DT)
        assert _stretch(rope).max() <= 1.0 + p.max_rope_stretch + STRETCH_TOL
        assert rope.tip_distance() <= rope.max_span * (1 + 1e-12)
    assert rope.max_span == pytest.approx(p.wire_top_length * (1 + p.max_rope_stretch))
    assert rope.tip_distance() == pytest.approx(rope.max_span, rel=1e-9)
    assert np.allclose(0.5 * (rope.left + rope.right), [0.0, 0.0, 1.3])     # both pulled in symmetrically
    assert np.all(np.isfinite(rope.points))


@pytest.mark.parametrize("stretch", [0.0, 0.02, 0.2])
def test_wands_crossing_and_coinciding_keep_the_stretch_bound(stretch):
    rope = Rope(ToolParams(max_rope_stretch=stretch))
    worst = 0.0
    for k in range(120):
        s = 0.45 * math.cos(math.pi * k / 30)             # through each other and back twice, up to 2.4 m/s
        rope.update(_ok_control(left=np.array([-s, 0.05 * math.sin(k / 7), 1.3]),
                                right=np.array([s, 0.0, 1.3 + 0.1 * math.sin(k / 5)])), DT)
        worst = max(worst, _stretch(rope).max())
    for _ in range(30):                                   # and held at the same point
        rope.update(_ok_control(left=np.array([0.0, 0.0, 1.2]), right=np.array([0.0, 0.0, 1.2])), DT)
        worst = max(worst, _stretch(rope).max())
    assert rope.tip_distance() == pytest.approx(0.0, abs=1e-12)
    assert worst <= 1.0 + stretch + STRETCH_TOL
    assert np.all(np.isfinite(rope.points))


def test_a_ten_metre_per_second_flick_is_followed_exactly_and_stops_dead(rope):
    """Before, this flick stretched a rope segment by 30 %."""
    left0, right0 = rope.left.copy(), rope.right.copy()
    v = np.array([0.0, 10.0, 0.0])
    for k in range(60):
        off = v * DT * min(k + 1, 10)                     # 0.2 s at 10 m/s, then a dead stop
        control = _ok_control(left=left0 + off, right=right0 + off, left_velocity=v, right_velocity=v)
        rope.update(control, DT)
        assert np.array_equal(rope.left, control.left) and np.array_equal(rope.right, control.right)
        assert np.array_equal(rope.points[0], control.left) and np.array_equal(rope.points[rope.half], control.right)
        expected = v if k < 10 else np.zeros(3)
        assert np.allclose(rope.left_velocity, expected, atol=1e-9)
        assert np.allclose(rope.tip_velocity()[1], expected, atol=1e-9)
        assert _stretch(rope).max() <= 1.02 + STRETCH_TOL


# ------------------------------------------------------------------------------ tips at a bounded speed

@pytest.mark.parametrize("jump_left, jump_right", [
    ([0.0, 2.0, 0.0], [0.0, 2.0, 0.0]),      # both wands jump together (a glitch of the tracking frame)
    ([0.0, 0.0, -1.0], [0.0, 0.0, -1.0]),
    ([1.2, 0.0, 0.0], [0.0, 0.0, 0.0]),      # one wand jumps through the other, within the span
    ([0.5, 0.3, -0.2], [0.0, 0.0, 0.0]),
    ([-2.0, 0.0, 0.0], [0.0, 0.0, 0.0]),     # one wand jumps out of reach of the other
    ([1.2, -1.0, 0.8], [0.0, 0.0, 0.0]),
])
def test_a_teleport_is_caught_up_at_max_tip_speed(rope, jump_left, jump_right):
    """Measured defect 3: before, a 1-2 m jump moved the wire at 50-100 m/s in one frame."""
    vmax = rope.params.max_tip_speed
    target_left, target_right = rope.left + jump_left, rope.right + jump_right
    reachable = np.linalg.norm(target_right - target_left) <= rope.max_span
    caught_up = None
    for k in range(40):
        left, right = rope.left.copy(), rope.right.copy()
        rope.update(_ok_control(left=target_left, right=target_right), DT)
        for tip, was, velocity in ((rope.left, left, rope.left_velocity), (rope.right, right, rope.right_velocity)):
            assert np.linalg.norm(tip - was) <= vmax * DT * (1 + 1e-9)
            assert np.allclose(velocity, (tip - was) / DT, atol=1e-9)
        assert rope.tip_distance() <= rope.max_span * (1 + 1e-12)
        assert _stretch(rope).max() <= 1.02 + STRETCH_TOL
        assert np.allclose(rope.point_velocity[[0, rope.half]], [rope.left_velocity, rope.right_velocity])
        if caught_up is None and np.array_equal(rope.left, target_left) and np.array_equal(rope.right, target_right):
            caught_up = k + 1
    if reachable:                                        # the tips land on the wands at max_tip_speed
        longest = max(np.linalg.norm(jump_left), np.linalg.norm(jump_right))
        assert caught_up == math.ceil(longest / (vmax * DT) - 1e-9)
    else:                                                # out of reach: the tips end symmetric about the wands
        assert caught_up is None
        assert rope.tip_distance() == pytest.approx(rope.max_span, rel=1e-9)
        assert np.allclose(0.5 * (rope.left + rope.right), 0.5 * (target_left + target_right), atol=1e-9)
    assert np.all(np.isfinite(rope.points))


def test_two_metre_teleport_is_caught_up_in_seven_frames(rope):
    start_left, start_right = rope.left.copy(), rope.right.copy()
    jump = np.array([0.0, 2.0, 0.0])
    path = []
    for _ in range(8):
        rope.update(_ok_control(left=start_left + jump, right=start_right + jump), DT)
        path.append(rope.left[1] - start_left[1])
        assert np.allclose(rope.right - start_right, rope.left - start_left)
    assert np.allclose(path, [0.3, 0.6, 0.9, 1.2, 1.5, 1.8, 2.0, 2.0])        # 15 m/s x 0.02 s a frame
    assert np.array_equal(rope.left_velocity, np.zeros(3))


def test_untracked_tip_holds_and_has_no_velocity(rope):
    rope.update(_ok_control(left=rope.left + [0.0, 0.1, 0.0]), DT)
    held = rope.left.copy()
    rope.update(_ok_control(left=np.array([5.0, 5.0, 5.0]), left_tracked=False), DT)
    assert np.array_equal(rope.left, held) and np.array_equal(rope.left_velocity, np.zeros(3))


def test_ring_centre_catches_up_at_max_tip_speed():
    p = ToolParams(kind=ToolKind.SINGLE_RING, ring_radius=0.2)
    ring = Ring(p)
    start = ring.center.copy()
    target = start + np.array([0.0, 0.0, 1.0])
    for _ in range(5):
        was = ring.center.copy()
        ring.update(_ok_control(right=target, right_velocity=np.array([0.0, 0.0, 50.0])), DT)
        step = np.linalg.norm(ring.center - was)
        assert step <= p.max_tip_speed * DT * (1 + 1e-12)
        assert np.linalg.norm(ring.velocity) <= p.max_tip_speed * (1 + 1e-12)
        assert np.allclose(np.linalg.norm(ring.points - ring.center, axis=1), 0.2)
    assert np.array_equal(ring.center, target)              # 1 m in 4 frames of 0.3 m
    # on the wand: the reported velocity, its magnitude capped at max_tip_speed
    assert np.allclose(ring.velocity, [0.0, 0.0, 15.0])
    ring.update(_ok_control(right=target, right_velocity=np.array([0.0, 3.0, 4.0])), DT)
    assert np.array_equal(ring.velocity, [0.0, 3.0, 4.0])
    assert np.allclose(ring.tip_velocity()[0], [0.0, 3.0, 4.0])
    ring.update(_ok_control(right=target + 5.0, right_tracked=False), DT)
    assert np.array_equal(ring.center, target) and np.array_equal(ring.velocity, np.zeros(3))


def test_ring_follows_an_ordinary_flick_exactly():
    p = ToolParams(kind=ToolKind.SINGLE_RING)
    ring = Ring(p)
    c0 = ring.center.copy()
    v = np.array([10.0, 0.0, 0.0])
    for k in range(10):
        control = _ok_control(right=c0 + v * DT * (k + 1), right_velocity=v)
        ring.update(control, DT)
        assert np.array_equal(ring.center, control.right) and np.array_equal(ring.velocity, v)


# ------------------------------------------------------------------------------------------- properties

_cube = st.tuples(*[st.floats(-1.5, 1.5)] * 3)
_frame = st.tuples(st.sampled_from(["walk", "walk", "walk", "teleport"]), _cube, _cube,
                   st.booleans(), st.booleans(), st.floats(0.0, 0.2))


@settings(max_examples=40, deadline=None, derandomize=True)
@given(frames=st.lists(_frame, min_size=1, max_size=40), stretch=st.sampled_from([0.0, 0.02, 0.1]))
def test_random_wand_paths_and_teleports_keep_the_rope_bounded(settled_rope, frames, stretch):
    rope = copy.deepcopy(settled_rope)
    if stretch != rope.params.max_rope_stretch:
        rope = Rope(ToolParams(max_rope_stretch=stretch))
    vmax = rope.params.max_tip_speed
    centre = np.array([0.0, 0.0, 1.3])
    left, right = rope.left.copy(), rope.right.copy()
    for kind, a, b, left_lost, right_lost, step in frames:
        if kind == "teleport":                            # anywhere in the 3 m cube
            left, right = centre + a, centre + b
        else:                                             # a walk of up to 0.2 m (10 m/s) per frame, kept in the cube
            left = centre + np.clip(left - centre + step * np.array(a) / 1.5, -1.5, 1.5)
            right = centre + np.clip(right - centre + step * np.array(b) / 1.5, -1.5, 1.5)
        was_left, was_right = rope.left.copy(), rope.right.copy()
        reported = [(p - q) / DT * min(1.0, 1.0 / max(np.linalg.norm(p - q), 1e-9)) for p, q in
                    ((left, was_left), (right, was_right))]      # a tracker's velocity, at most 50 m/s
        rope.update(Control(left=left, right=right, left_velocity=reported[0], right_velocity=reported[1],
                            left_tracked=not left_lost, right_tracked=not right_lost), DT)
        assert np.all(np.isfinite(rope.points)) and np.all(np.isfinite(rope.prev))
        assert _stretch(rope).max() <= 1.0 + stretch + STRETCH_TOL
        assert rope.tip_distance() <= rope.max_span * (1 + 1e-9)
        for tip, was, velocity in ((rope.left, was_left, rope.left_velocity),
                                   (rope.right, was_right, rope.right_velocity)):
            assert np.linalg.norm(tip - was) / DT <= vmax * (1 + 1e-9)
            assert np.linalg.norm(velocity) <= vmax * (1 + 1e-9)
        assert np.array_equal(rope.points[0], rope.left) and np.array_equal(rope.points[rope.half], rope.right)


_point = st.tuples(*[st.floats(-3.0, 3.0)] * 3).map(np.array)


@settings(max_examples=400, deadline=None, derandomize=True)
@given(a=_point, offset=_point, ta=_point, tb=_point, span=st.floats(0.05, 2.0), step=st.floats(1e-3, 1.0),
       b_still=st.booleans())
def test_tip_pair_moves_keep_both_the_span_and_the_step(a, offset, ta, tb, span, step, b_still):
    size = np.linalg.norm(offset)
    b = a + (offset * (span / size) * 0.999 if size > span else offset)      # the tips start within the span
    tb = b.copy() if b_still else tb
    a1, b1 = _follow_pair(a, b, ta, tb, span, step)
    assert np.linalg.norm(a1 - a) <= step * (1 + 1e-9) and np.linalg.norm(b1 - b) <= step * (1 + 1e-9)
    assert np.linalg.norm(b1 - a1) <= span * (1 + 1e-9)
    if np.linalg.norm(tb - ta) <= span and max(np.linalg.norm(ta - a), np.linalg.norm(tb - b)) <= step:
        assert np.array_equal(a1, ta) and np.array_equal(b1, tb)                 # within reach: exact
