"""Hard film cases: deterministic wand gestures (one Control per frame) and a harness that measures plausibility.

Gestures are built relative to the scene's rest wand tips (`tool.left0/right0`) in a tool frame: `across`
(left tip to right tip), `up` (+z) and `normal` (up × across, the film normal of the two-wand tool; the
ring normal of the single ring). Every velocity in a Control is the exact derivative of its position path
(left limit at a frame, so a one-frame jump reports jump / frame_dt). ROS-free: numpy (and the core) only.
"""
from __future__ import annotations

import dataclasses
import math
import time as _time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np
import yaml

from bubble_ros.core.errors import FilmError
from bubble_ros.core.model import Control, FilmState
from bubble_ros.core.params import PHYSICS_ALIASES, Physics
from bubble_ros.core.scene import Scene, load_scene, scene_from_mapping
from bubble_ros.core.tools import ToolKind, ToolParams

GRAVITY_MS2 = abs(Physics().g[2])   # m/s²: the gravity allowance is g × min(age of the oldest film, GRAVITY_CAP_S)
GRAVITY_CAP_S = 0.2           # s of free fall the allowance grows to: g/(air_drag rate 5 1/s) ≈ 2 m/s, the
                              # fastest a film can fall edge-on through air (face-on it sinks at cm/s)
TRAILING_S = 0.5              # s of wand-speed history the allowance takes its maximum over
SETTLE_S = 0.2                # s at the start the summary ratio ignores (the film leaves its meshed shape)
SPEED_FLOOR = 0.05            # m/s: the allowance never drops below this (a film at rest in a fresh frame)
BAD_MAGNITUDE = 1e6           # |value| above this (m or m/s) makes a Control field bad, as does non-finite
BAD_VALUES = (math.nan, math.inf, -math.inf, 1e300)
CONTROL_VECTORS = ("left", "right", "left_velocity", "right_velocity")
CLOSED_GAP_M = 0.11           # blow_and_close: closed wand tips, as input.synthetic.CLOSED_WRIST_GAP_M
BILLOW_MIN_WAND_SPEED = 0.05  # m/s along the normal: frames slower than this do not count towards the billow


class HardCase(Enum):
    """Named hard cases of the film benchmark and tests."""

    SWEEP = "sweep"                              # both wands along the film normal at a given speed
    TELEPORT = "teleport"                        # one wand jumps 1-2 m in one frame, then holds
    FLICK = "flick"                              # 10 m/s for 0.1 s, then a dead stop
    FIGURE_EIGHT = "figure_eight"                # both wands trace a figure-eight at 2 m/s peak for 20 s
    CROSSING = "crossing"                        # the wands cross through each other and coincide a while
    PULL_APART = "pull_apart"                    # the wands are pulled 3 m apart
    LOST = "lost"                                # tracking lost 5 s (positions frozen), regained 1.5 m away
    BAD_VALUES = "bad_values"                    # NaN, ±inf, 1e300 in each Control field, between valid frames
    BLOW_AND_CLOSE_LOOP = "blow_and_close_loop"  # sweep open, close (< 0.15 m) to pinch a bubble, reopen; 120 s


# ------------------------------------------------------------------------------------------ tool frame
@dataclass(frozen=True)
class ToolFrame:
    """Rest wand tips and the unit axes gestures are expressed in (world frame, z up)."""

    left0: np.ndarray
    right0: np.ndarray
    across: np.ndarray
    up: np.ndarray
    normal: np.ndarray

    @property
    def tip_distance(self) -> float:
        """Rest distance between the wand tips, m."""
        return float(np.linalg.norm(self.right0 - self.left0))


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if not n > 1e-12:
        raise FilmError(f"cannot normalise the zero vector {v!r}")
    return v / n


def tool_frame(tool: ToolParams) -> ToolFrame:
    """The tool frame of a ToolParams: across = left0→right0, up = +z, normal = film normal at rest."""
    left0, right0 = np.asarray(tool.left0, float), np.asarray(tool.right0, float)
    up = np.array([0.0, 0.0, 1.0])
    d = right0 - left0
    if tool.kind is ToolKind.SINGLE_RING:
        normal = _unit(np.asarray(tool.ring_normal0, float))
        across = d - normal * float(d @ normal)
        if np.linalg.norm(across) < 1e-9:
            across = np.cross(up, normal) if abs(normal[2]) < 0.99 else np.array([1.0, 0.0, 0.0])
        return ToolFrame(left0, right0, _unit(across), up, normal)
    across = d - up * float(d @ up)
    across = _unit(across) if np.linalg.norm(across) > 1e-9 else np.array([1.0, 0.0, 0.0])
    return ToolFrame(left0, right0, across, up, _unit(np.cross(up, across)))


# ------------------------------------------------------------------------------------------ paths
def _mj(tau: float) -> float:
    """Minimum-jerk 0→1 on tau∈[0,1]."""
    tau = min(max(tau, 0.0), 1.0)
    return tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)


def _mj_rate(tau: float) -> float:
    """d/dtau of the minimum-jerk profile (0 outside [0,1])."""
    if tau <= 0.0 or tau >= 1.0:
        return 0.0
    return 30.0 * tau * tau * (1.0 - tau) ** 2


def _mj_integral(tau: float) -> float:
    """∫_0^tau of the minimum-jerk profile (0.5 at tau = 1); tau clamped to [0, 1]."""
    tau = min(max(tau, 0.0), 1.0)
    return tau ** 4 * (2.5 - 3.0 * tau + tau * tau)


PathFn = Callable[[float], np.ndarray]


@dataclass
class _Segment:
    t0: float
    t1: float
    pos: PathFn
    vel: PathFn


class Track:
    """Piecewise wand offset (world vector from the rest tip) with its exact velocity; held after the end."""

    def __init__(self, frame_dt: float) -> None:
        self.frame_dt = float(frame_dt)
        self.segments: list[_Segment] = []
        self._p = np.zeros(3)
        self._v = np.zeros(3)
        self._t = 0.0

    @property
    def end_s(self) -> float:
        """Time the last segment ends, s."""
        return self._t

    def _grid(self, duration: float) -> float:
        """Duration rounded to whole frames (at least one), so jumps and stops land on frames."""
        return max(round(duration / self.frame_dt), 1) * self.frame_dt

    def _add(self, duration: float, pos: PathFn, vel: PathFn) -> Track:
        t0, t1 = self._t, self._t + duration
        self.segments.append(_Segment(t0, t1, pos, vel))
        self._p, self._v, self._t = np.array(pos(t1), float), np.array(vel(t1), float), t1
        return self

    def hold(self, duration: float) -> Track:
        """Stand still."""
        p = self._p.copy()
        return self._add(self._grid(duration), lambda t: p, lambda t: np.zeros(3))

    def hold_until(self, t_end: float) -> Track:
        """Stand still until t_end (no-op if already past it)."""
        return self.hold(t_end - self._t) if t_end - self._t >= 0.5 * self.frame_dt else self

    def min_jerk(self, target: Sequence[float] | np.ndarray, duration: float) -> Track:
        """Minimum-jerk move to target (zero speed and acceleration at both ends)."""
        a, b, t0, T = self._p.copy(), np.asarray(target, float), self._t, self._grid(duration)
        return self._add(T, lambda t: a + (b - a) * _mj((t - t0) / T),
                         lambda t: (b - a) * (_mj_rate((t - t0) / T) / T))

    def linear(self, target: Sequence[float] | np.ndarray, duration: float) -> Track:
        """Constant-velocity move to target (a one-frame linear move is a jump)."""
        a, b, t0, T = self._p.copy(), np.asarray(target, float), self._t, self._grid(duration)
        vel = (b - a) / T
        return self._add(T, lambda t: a + vel * (t - t0), lambda t: vel)

    def velocity_ramp(self, v_to: Sequence[float] | np.ndarray, duration: float) -> Track:
        """Blend the velocity to v_to with a minimum-jerk profile over duration (0 = instant step)."""
        a, v0, v1, t0 = self._p.copy(), self._v.copy(), np.asarray(v_to, float), self._t
        if duration <= 0.0:
            self._v = v1.copy()
            return self
        T = self._grid(duration)
        return self._add(T, lambda t: a + v0 * (t - t0) + (v1 - v0) * (T * _mj_integral((t - t0) / T)),
                         lambda t: v0 + (v1 - v0) * _mj((t - t0) / T))

    def cruise(self, duration: float) -> Track:
        """Keep the current velocity."""
        a, v, t0 = self._p.copy(), self._v.copy(), self._t
        return self._add(self._grid(duration), lambda t: a + v * (t - t0), lambda t: v)

    def stop(self) -> Track:
        """Dead stop: the velocity drops to zero at once (position continuous)."""
        self._v = np.zeros(3)
        return self

    def custom(self, duration: float, pos: PathFn, vel: PathFn) -> Track:
        """A segment of given offset and velocity functions of absolute time."""
        return self._add(self._grid(duration), pos, vel)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(offset, velocity) at time t: the segment containing t in (t0, t1] (left limit at boundaries)."""
        for s in self.segments:
            if t <= s.t1 + 1e-9:
                tt = max(t, s.t0)
                return np.array(s.pos(tt), float), np.array(s.vel(tt), float)
        return self._p.copy(), np.zeros(3)


def _pad(tracks: Iterable[Track], t_end: float | None = None) -> None:
    """Hold every track until the latest end (or t_end)."""
    tracks = list(tracks)
    end = max(tr.end_s for tr in tracks) if t_end is None else t_end
    for tr in tracks:
        tr.hold_until(end)


def _frames(duration: float, frame_dt: float) -> int:
    return max(int(round(duration / frame_dt)), 1)


def controls_from_tracks(frame: ToolFrame, left: Track, right: Track, frame_dt: float,
                         duration: float | None = None) -> Iterator[Control]:
    """One Control per frame k = 1..n at t = k·frame_dt from two offset tracks (both tracked)."""
    n = _frames(max(left.end_s, right.end_s) if duration is None else duration, frame_dt)
    for k in range(1, n + 1):
        t = k * frame_dt
        pl, vl = left(t)
        pr, vr = right(t)
        yield Control(left=frame.left0 + pl, right=frame.right0 + pr, left_velocity=vl, right_velocity=vr)


# ------------------------------------------------------------------------------------------ gestures
def sweep(tool: ToolParams, *, speed: float, duration: float = 2.0, frame_dt: float = 0.02,
          back_and_forth: bool = False, ramp_s: float = 0.1, direction: float = 1.0) -> Iterator[Control]:
    """Both wands along the film normal at `speed` (min-jerk ramps of ramp_s), optionally out and back."""
    f = tool_frame(tool)
    v = direction * speed * f.normal
    tr = Track(frame_dt)
    if back_and_forth:
        leg = max(0.5 * duration - 2.0 * ramp_s, frame_dt)
        tr.velocity_ramp(v, ramp_s).cruise(leg).velocity_ramp(-v, 2.0 * ramp_s).cruise(leg).velocity_ramp(
            np.zeros(3), ramp_s)
    else:
        tr.velocity_ramp(v, ramp_s).cruise(max(duration - ramp_s, frame_dt))
    tr.hold_until(duration)
    yield from controls_from_tracks(f, tr, tr, frame_dt, duration)


def teleport(tool: ToolParams, *, seed: int = 0, distance: float | None = None, wand: str = "right",
             frame_dt: float = 0.02, before_s: float = 0.5, after_s: float = 2.0) -> Iterator[Control]:
    """One wand jumps `distance` (seeded in [1, 2] m, seeded direction with z ≥ 0) in one frame, then holds."""
    rng = np.random.default_rng(seed)
    d = float(rng.uniform(1.0, 2.0)) if distance is None else float(distance)
    u = rng.standard_normal(3)
    u[2] = abs(u[2])
    jump = d * _unit(u)
    f = tool_frame(tool)
    moving, still = Track(frame_dt), Track(frame_dt)
    moving.hold(before_s).linear(jump, frame_dt).hold(after_s)
    _pad([moving, still])
    left, right = (moving, still) if wand == "left" else (still, moving)
    yield from controls_from_tracks(f, left, right, frame_dt)


def flick(tool: ToolParams, *, speed: float = 10.0, flick_s: float = 0.1, frame_dt: float = 0.02,
          before_s: float = 0.3, after_s: float = 1.6) -> Iterator[Control]:
    """Both wands jump to `speed` along the normal for flick_s, then a dead stop, then hold."""
    f = tool_frame(tool)
    tr = Track(frame_dt)
    tr.hold(before_s).velocity_ramp(speed * f.normal, 0.0).cruise(flick_s).stop().hold(after_s)
    yield from controls_from_tracks(f, tr, tr, frame_dt)


def figure_eight(tool: ToolParams, *, peak_speed: float = 2.0, duration: float = 20.0, frame_dt: float = 0.02,
                 along_normal: float = 0.3, along_up: float = 0.15, ramp_s: float = 0.5) -> Iterator[Control]:
    """Both wands trace a Lissajous figure-eight (normal: A sin θ, up: B sin 2θ) at peak_speed; θ' ramps in."""
    f = tool_frame(tool)
    A, B = along_normal, along_up
    grid = np.linspace(0.0, 2.0 * np.pi, 4001)
    rate = float(np.max(np.hypot(A * np.cos(grid), 2.0 * B * np.cos(2.0 * grid))))  # |dp/dθ| max
    omega = peak_speed / rate

    def theta(t: float) -> tuple[float, float]:
        """Phase and its rate: θ' = ω·mj(t/ramp_s), so the speed ramps in smoothly."""
        if t >= ramp_s:
            return omega * (ramp_s * 0.5 + (t - ramp_s)), omega
        return omega * ramp_s * _mj_integral(t / ramp_s), omega * _mj(t / ramp_s)

    def pos(t: float) -> np.ndarray:
        th, _ = theta(t)
        return A * math.sin(th) * f.normal + B * math.sin(2.0 * th) * f.up

    def vel(t: float) -> np.ndarray:
        th, rate_t = theta(t)
        return rate_t * (A * math.cos(th) * f.normal + 2.0 * B * math.cos(2.0 * th) * f.up)

    tr = Track(frame_dt).custom(duration, pos, vel)
    yield from controls_from_tracks(f, tr, tr, frame_dt, duration)


def crossing(tool: ToolParams, *, frame_dt: float = 0.02, move_s: float = 0.8, coincide_s: float = 1.0,
             hold_s: float = 0.5, cross_back: bool = False) -> Iterator[Control]:
    """The wands meet at the midpoint, coincide for coincide_s, cross on to swapped places (optionally back)."""
    f = tool_frame(tool)
    d = f.right0 - f.left0
    left, right = Track(frame_dt), Track(frame_dt)
    for tr, sign in ((left, 1.0), (right, -1.0)):
        tr.hold(0.3).min_jerk(sign * 0.5 * d, move_s).hold(coincide_s).min_jerk(sign * d, move_s).hold(hold_s)
        if cross_back:
            tr.min_jerk(sign * 0.5 * d, move_s).hold(coincide_s).min_jerk(np.zeros(3), move_s).hold(hold_s)
    yield from controls_from_tracks(f, left, right, frame_dt)


def pull_apart(tool: ToolParams, *, separation: float = 3.0, frame_dt: float = 0.02, move_s: float = 1.5,
               hold_s: float = 1.5, come_back: bool = True) -> Iterator[Control]:
    """Both wands pulled outward until the tips are `separation` m apart, held, then (optionally) brought back."""
    f = tool_frame(tool)
    out = 0.5 * (separation - f.tip_distance) * f.across
    left, right = Track(frame_dt), Track(frame_dt)
    for tr, sign in ((left, -1.0), (right, 1.0)):
        tr.hold(0.3).min_jerk(sign * out, move_s).hold(hold_s)
        if come_back:
            tr.min_jerk(np.zeros(3), move_s).hold(0.5)
    yield from controls_from_tracks(f, left, right, frame_dt)


def lost(tool: ToolParams, *, lost_s: float = 5.0, regain_distance: float = 1.5, frame_dt: float = 0.02,
         before_s: float = 0.5, after_s: float = 1.5) -> Iterator[Control]:
    """Both wands untracked for lost_s (positions frozen, velocity 0) while the hands move; regained 1.5 m away."""
    f = tool_frame(tool)
    away = regain_distance * _unit(f.normal + 0.5 * f.up)
    tr = Track(frame_dt)
    tr.hold(before_s).min_jerk(away, 0.8 * lost_s).hold(0.2 * lost_s).hold(after_s)
    t_lost, t_back = before_s, before_s + lost_s
    frozen = Control(left=f.left0.copy(), right=f.right0.copy())
    for k, c in enumerate(controls_from_tracks(f, tr, tr, frame_dt), start=1):
        t = k * frame_dt
        if t_lost + 1e-9 < t <= t_back + 1e-9:
            yield Control(left=frozen.left.copy(), right=frozen.right.copy(), left_velocity=np.zeros(3),
                          right_velocity=np.zeros(3), left_tracked=False, right_tracked=False)
        else:
            frozen = c
            yield c


def bad_values(tool: ToolParams, *, frame_dt: float = 0.02, valid_between: int = 3, speed: float = 0.25,
               values: Sequence[float] = BAD_VALUES) -> Iterator[Control]:
    """A slow sweep whose valid frames are interleaved with bad ones (each field × value; component cycles)."""
    f = tool_frame(tool)
    n_bad = len(CONTROL_VECTORS) * len(values)
    n_valid = 10 + n_bad * valid_between + 10
    tr = Track(frame_dt).velocity_ramp(speed * f.normal, 0.1).cruise(n_valid * frame_dt)
    valid = controls_from_tracks(f, tr, tr, frame_dt, n_valid * frame_dt)
    last: Control | None = None
    for _ in range(10):
        last = next(valid)
        yield last
    k = 0
    for name in CONTROL_VECTORS:
        for value in values:
            assert last is not None
            arr = np.array(getattr(last, name), float)
            arr[k % 3] = value
            k += 1
            changed: dict[str, Any] = {name: arr}
            yield dataclasses.replace(last, **changed)
            for _ in range(valid_between):
                last = next(valid)
                yield last
    yield from valid


def blow_and_close_schedule(duration: float = 120.0, dip_every: int = 3) -> list[float]:
    """Times (s) at which the blow_and_close loop has closed the wands (one bubble expected per close)."""
    t, cycle = 1.0, 0
    closes: list[float] = []
    while True:
        t_close = t + 0.6 + 1.3
        if t_close > duration:
            return closes
        closes.append(t_close)
        cycle += 1
        t = t_close + 0.4 + (1.2 if dip_every and cycle % dip_every == 0 else 0.0) + 0.7


def blow_and_close_loop(tool: ToolParams, *, duration: float = 120.0, frame_dt: float = 0.02, dip_every: int = 3,
                        dip_depth: float = 0.5) -> Iterator[Control]:
    """input.synthetic's blow_and_close (draw back 0.6 s, sweep forward and up 1.3 s closing over the last
    0.5 s to CLOSED_GAP_M, hold 0.4 s, reopen 0.7 s) looped; every dip_every closes it dips dip_depth m."""
    f = tool_frame(tool)
    inward = 0.5 * (f.tip_distance - CLOSED_GAP_M)
    left, right = Track(frame_dt), Track(frame_dt)
    closes = blow_and_close_schedule(duration, dip_every)
    for tr, side in ((left, 1.0), (right, -1.0)):
        tr.hold(1.0)
        for cycle in range(1, len(closes) + 1):
            tr.min_jerk(-0.10 * f.normal, 0.6)
            a, b, t0 = -0.10 * f.normal, 0.18 * f.normal + 0.10 * f.up, tr.end_s
            shift = side * inward * f.across

            def pos(t: float, a=a, b=b, t0=t0, shift=shift) -> np.ndarray:
                return a + (b - a) * _mj((t - t0) / 1.3) + shift * _mj((t - t0 - 0.8) / 0.5)

            def vel(t: float, a=a, b=b, t0=t0, shift=shift) -> np.ndarray:
                return (b - a) * (_mj_rate((t - t0) / 1.3) / 1.3) + shift * (_mj_rate((t - t0 - 0.8) / 0.5) / 0.5)

            tr.custom(1.3, pos, vel).hold(0.4)
            if dip_every and cycle % dip_every == 0:
                closed = b + shift
                tr.min_jerk(closed - dip_depth * f.up, 0.6).min_jerk(closed, 0.6)
            tr.min_jerk(np.zeros(3), 0.7)
        tr.hold_until(duration)
    yield from controls_from_tracks(f, left, right, frame_dt, duration)


def random_smooth(tool: ToolParams, *, seed: int, peak_speed: float = 2.0, duration: float = 1.5,
                  frame_dt: float = 0.02, n_sines: int = 3, ramp_s: float = 0.3) -> Iterator[Control]:
    """Each wand follows a seeded sum of sines (0.3-1.5 Hz) faded in over ramp_s, scaled to peak_speed."""
    f = tool_frame(tool)
    rng = np.random.default_rng(seed)
    tracks = []
    grid = np.arange(0.0, duration + 1e-9, frame_dt / 8.0)
    for _ in range(2):
        amp = rng.standard_normal((n_sines, 3))
        omega = 2.0 * np.pi * rng.uniform(0.3, 1.5, n_sines)
        phase = rng.uniform(0.0, 2.0 * np.pi, n_sines)

        def raw(t: float, amp=amp, omega=omega, phase=phase) -> tuple[np.ndarray, np.ndarray]:
            s = amp.T @ (np.sin(omega * t + phase) - np.sin(phase))
            ds = amp.T @ (omega * np.cos(omega * t + phase))
            r, dr = _mj(t / ramp_s), _mj_rate(t / ramp_s) / ramp_s
            return r * s, dr * s + r * ds

        top = max(float(np.linalg.norm(raw(t)[1])) for t in grid)
        scale = peak_speed / max(top, 1e-12)

        def position(t: float, raw=raw, c: float = scale) -> np.ndarray:
            return c * raw(t)[0]

        def velocity(t: float, raw=raw, c: float = scale) -> np.ndarray:
            return c * raw(t)[1]
        tracks.append(Track(frame_dt).custom(duration, position, velocity))
    yield from controls_from_tracks(f, tracks[0], tracks[1], frame_dt, duration)


def case_controls(case: HardCase, tool: ToolParams, *, frame_dt: float = 0.02, speed: float = 0.5,
                  duration: float | None = None, seed: int = 0, back_and_forth: bool = False) -> Iterator[Control]:
    """The Controls of a named case with its defaults; `speed`/`back_and_forth` are the sweep's, `duration`
    applies to SWEEP (2 s), FIGURE_EIGHT (20 s) and BLOW_AND_CLOSE_LOOP (120 s), the others have fixed scripts."""
    if case is HardCase.SWEEP:
        return sweep(tool, speed=speed, duration=duration or 2.0, frame_dt=frame_dt, back_and_forth=back_and_forth)
    if case is HardCase.TELEPORT:
        return teleport(tool, seed=seed, frame_dt=frame_dt)
    if case is HardCase.FLICK:
        return flick(tool, frame_dt=frame_dt)
    if case is HardCase.FIGURE_EIGHT:
        return figure_eight(tool, duration=duration or 20.0, frame_dt=frame_dt)
    if case is HardCase.CROSSING:
        return crossing(tool, frame_dt=frame_dt)
    if case is HardCase.PULL_APART:
        return pull_apart(tool, frame_dt=frame_dt)
    if case is HardCase.LOST:
        return lost(tool, frame_dt=frame_dt)
    if case is HardCase.BAD_VALUES:
        return bad_values(tool, frame_dt=frame_dt)
    if case is HardCase.BLOW_AND_CLOSE_LOOP:
        return blow_and_close_loop(tool, duration=duration or 120.0, frame_dt=frame_dt)
    raise FilmError(f"unknown hard case {case!r}; allowed: {', '.join(c.value for c in HardCase)}")


# ------------------------------------------------------------------------------------------ scenes
def scene_variant(name: str | Scene, *, particles: int | None = None, tool: Mapping[str, Any] | None = None,
                  effects: Mapping[str, Mapping[str, Any]] | None = None) -> Scene:
    """A shipped scene (or a loaded one's YAML) with tool/effect keys overridden, validated by scene_from_mapping."""
    scene = load_scene(name) if isinstance(name, str) else name
    if scene.path is None:
        raise FilmError(f"scene {scene.name!r} has no YAML file to vary")
    data = yaml.safe_load(scene.path.read_text())
    physics = dict(data.get("physics") or {})        # an override of a shared constant's old key overrides it
    tool = _to_physics("tool", tool or {}, physics)
    data["tool"] = {**(data.get("tool") or {}), **tool}
    if particles is not None:
        data["tool"]["particles"] = int(particles)
    eff = {k: dict(v or {}) for k, v in (data.get("effects") or {}).items()}
    for key, params in (effects or {}).items():
        if key not in eff:
            raise FilmError(f"scene {scene.name!r} has no effect {key!r} to override")
        eff[key].update(_to_physics(key, params, physics))
    data["effects"] = eff
    data["physics"] = physics
    return scene_from_mapping(data, name=scene.name, path=None)


def _to_physics(section: str, overrides: Mapping[str, Any], physics: dict[str, Any]) -> dict[str, Any]:
    """The overrides of `section` without the old keys of a shared constant, which are written into `physics`."""
    aliases = PHYSICS_ALIASES.get(section, {})
    for key, name in aliases.items():
        if key in overrides:
            physics[name] = overrides[key]
    return {k: v for k, v in overrides.items() if k not in aliases}


class SurfaceModel(Enum):
    """Which surface tension a scene runs: the paper's springs (as shipped) or the area gradient."""

    SPRINGS = "springs"                  # surface_tension: Eq. 3-4 springs with rest lengths
    AREA = "area"                        # area_tension (-2γ∇A) with the physical Boyle pressure (1 kPa)
    AREA_AIR_MASS = "area_air_mass"      # the same with the entrained-air inertia (tool.air_mass, k = 20 /m)


def with_surface(scene: Scene, model: SurfaceModel) -> Scene:
    """The scene with its surface_tension effect swapped for the chosen model (same place in the order)."""
    if model is SurfaceModel.SPRINGS:
        return scene
    effects: dict[str, Mapping[str, Any]] = {}
    for name, params in scene.effects.items():
        if name == "surface_tension":
            effects["area_tension"] = {}                      # γ: the scene's physics.gamma
        elif name == "air_pressure":
            effects[name] = {"form": "physical", "atmospheric_pressure": 1000.0}
        else:
            effects[name] = params
    tool = scene.tool
    if model is SurfaceModel.AREA_AIR_MASS:
        tool = dataclasses.replace(tool, air_mass=True, air_wavenumber=20.0)
    return dataclasses.replace(scene, effects=effects, tool=tool, path=None)


def prepare_scene(name: str | Scene, case: HardCase | None = None, *, particles: int | None = None) -> Scene:
    """Scene for a case: particle override; BLOW_AND_CLOSE_LOOP gets a refill height its short dips reach
    at once (the shipped 0.6 m held 0.5 s is below them, so 0.25 solution per bubble would dry the tool)."""
    scene = load_scene(name) if isinstance(name, str) else name
    tool = scene.tool
    if particles is not None:
        tool = dataclasses.replace(tool, particles=int(particles))
    dip_z = min(tool.left0[2], tool.right0[2]) - 0.25
    if case is HardCase.BLOW_AND_CLOSE_LOOP and (tool.refill_z is None or tool.refill_z < dip_z):
        tool = dataclasses.replace(tool, refill_z=dip_z, refill_hold_s=0.0)
    return dataclasses.replace(scene, tool=tool)


# ------------------------------------------------------------------------------------------ harness
def is_bad_control(control: Control) -> bool:
    """True if any vector field holds a non-finite value or one beyond BAD_MAGNITUDE."""
    for name in CONTROL_VECTORS:
        a = np.asarray(getattr(control, name), dtype=np.float64)
        with np.errstate(invalid="ignore"):
            if a.shape != (3,) or not np.all(np.isfinite(a)) or np.any(np.abs(a) > BAD_MAGNITUDE):
                return True
    return False


def _state_finite(sim: Any) -> bool:
    """Every float array of the state (State.all_finite: sentinels apart) and the wire is finite."""
    return sim.state.all_finite() and bool(np.all(np.isfinite(sim.wire.points)))


def _film_keys(sim: Any, frame_dt: float) -> np.ndarray:
    """A film's identity across compactions: its birth frame, round((time - age) / frame_dt)."""
    return np.round((sim.state.time - sim.state.film_age) / frame_dt).astype(np.int64)


@dataclass
class FrameRecords:
    """Per stepped frame: time, wand speed, free-particle speeds, stretch, finiteness, allowance, film offset."""

    time: list[float] = field(default_factory=list)
    wand_speed: list[float] = field(default_factory=list)      # m/s, max over wands of |v| and tracked |Δp|/dt
    wand_normal_speed: list[float] = field(default_factory=list)   # m/s, mean wand velocity along the normal
    p99_speed: list[float] = field(default_factory=list)       # m/s, free live film particles
    max_speed: list[float] = field(default_factory=list)       # m/s
    stretch: list[float] = field(default_factory=list)         # max length / rest over live springs
    finite: list[bool] = field(default_factory=list)
    allowance: list[float] = field(default_factory=list)       # m/s: trailing wand max + gravity allowance
    offset_n: list[float] = field(default_factory=list)        # m: attached film's free mean − wire mean, along normal
    substeps: list[int] = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        """The records as numpy arrays."""
        return {f.name: np.asarray(getattr(self, f.name)) for f in dataclasses.fields(self)}


@dataclass
class CaseReport:
    """What a case did to a film: worst speeds, ratio to the allowance, stretch, finiteness and counters."""

    scene: str
    case: str
    particles: int
    frames: int = 0
    bad_frames: int = 0
    bad_rejected: int = 0
    bad_accepted: int = 0
    error: str | None = None                 # FilmError of a valid frame (the run stops there)
    error_frame: int | None = None
    wand_speed_max: float = 0.0
    p99_speed_max: float = 0.0               # after settle_s
    max_speed_max: float = 0.0               # after settle_s
    ratio_max: float = 0.0                   # max over frames after settle_s of p99 / allowance
    ratio_time: float = 0.0                  # s: when that maximum happened
    stretch_max: float = 0.0
    all_finite: bool = True
    films: int = 0
    bubbles: int = 0
    bursts: int = 0
    guards: dict[str, int] = field(default_factory=dict)    # increments of counters named guard*
    counters: dict[str, int] = field(default_factory=dict)  # final counters
    solution_level: float = 1.0
    max_lag_m: float = 0.0                   # m: the attached film's largest lag behind the moving wire
    settle_s: float = SETTLE_S
    wall_s: float = 0.0
    records: FrameRecords = field(default_factory=FrameRecords, repr=False)

    HEADER = ("scene", "case", "N", "frames", "wand m/s", "p99 m/s", "ratio", "stretch", "lag cm", "films",
              "bursts", "bubbles", "bad rej/acc", "guards", "finite")

    def ratio_after(self, settle_s: float) -> float:
        """Max of p99 / allowance over frames later than settle_s."""
        r = self.records.arrays()
        if r["time"].shape[0] == 0:
            return 0.0
        late = r["time"] > settle_s + 1e-9
        return float(np.max(r["p99_speed"][late] / r["allowance"][late], initial=0.0))

    @classmethod
    def header(cls) -> str:
        """Column titles matching row()."""
        return " | ".join(cls.HEADER)

    def row(self) -> str:
        """One table row (markdown-style cells)."""
        guards = ",".join(f"{k}={v}" for k, v in sorted(self.guards.items()) if v) or "0"
        finite = "yes" if self.all_finite else "NO"
        if self.error is not None:
            finite += f" ERR@{self.error_frame}"
        cells = (self.scene, self.case, str(self.particles), str(self.frames), f"{self.wand_speed_max:.2f}",
                 f"{self.p99_speed_max:.3g}", f"{self.ratio_max:.3g}", f"{self.stretch_max:.3g}",
                 f"{100.0 * self.max_lag_m:.1f}", str(self.films), str(self.bursts), str(self.bubbles),
                 f"{self.bad_rejected}/{self.bad_accepted}", guards, finite)
        return " | ".join(cells)


def run_case(sim: Any, controls: Iterable[Control], *, frame_dt: float, case: str = "",
             settle_s: float = SETTLE_S, on_frame: Callable[[int], None] | None = None) -> CaseReport:
    """Step `sim` through `controls`, rejecting bad frames (FilmError counted; other exceptions propagate)
    and measuring each stepped frame; a FilmError on a valid frame is recorded and ends the run."""
    t_wall = _time.perf_counter()
    f = tool_frame(sim.tool)
    start_counters = dict(sim.counters)
    rep = CaseReport(scene=sim.scene.name, case=case, particles=int(sim.model.n_particles), settle_s=settle_s)
    rec = rep.records
    window = max(int(round(TRAILING_S / frame_dt)), 1)
    last_tip = {"left": f.left0.copy(), "right": f.right0.copy()}
    bursting_seen: set[int] = set()
    for i, ctl in enumerate(controls):
        if on_frame is not None:
            on_frame(i)
        bad = is_bad_control(ctl)
        if bad:
            rep.bad_frames += 1
        try:
            sim.step(ctl)
        except FilmError as exc:
            if bad:
                rep.bad_rejected += 1
                continue
            rep.error, rep.error_frame = str(exc).splitlines()[0][:300], i
            rep.all_finite = rep.all_finite and _state_finite(sim)
            break
        if bad:
            rep.bad_accepted += 1
        rep.frames += 1
        s, m = sim.state, sim.model
        speeds = [float(np.linalg.norm(ctl.left_velocity)), float(np.linalg.norm(ctl.right_velocity))]
        for side, tracked in (("left", ctl.left_tracked), ("right", ctl.right_tracked)):
            if tracked:
                p = np.asarray(getattr(ctl, side), float)
                speeds.append(float(np.linalg.norm(p - last_tip[side])) / frame_dt)
                last_tip[side] = p.copy()
        wire_v = getattr(sim.wire, "point_velocity", None)   # the wire, not only the hands, pushes the film
        if wire_v is not None and np.shape(wire_v)[0]:
            speeds.append(float(np.linalg.norm(wire_v, axis=1).max()))
        with np.errstate(all="ignore"):
            wand = float(np.nanmax(speeds)) if not bad else float("inf")
        rec.wand_speed.append(wand if math.isfinite(wand) else 0.0)
        rec.wand_normal_speed.append(float(0.5 * (np.asarray(ctl.left_velocity) + np.asarray(ctl.right_velocity))
                                           @ f.normal) if not bad else 0.0)
        rec.time.append(float(s.time))
        free = (m.inv_mass > 0.0) & s.alive
        v = np.linalg.norm(s.v[free], axis=1) if free.any() else np.zeros(1)
        rec.p99_speed.append(float(np.percentile(v, 99.0)))
        rec.max_speed.append(float(np.max(v)))
        live = s.alive[m.spring_i] & s.alive[m.spring_j] & (m.rest_length > 0.0)
        if live.any():
            length = np.linalg.norm(s.x[m.spring_j[live]] - s.x[m.spring_i[live]], axis=1)
            rec.stretch.append(float(np.max(length / m.rest_length[live])))
        else:
            rec.stretch.append(0.0)
        rec.finite.append(_state_finite(sim))
        age = float(s.film_age.max()) if s.film_age.shape[0] else 0.0
        trailing = max(rec.wand_speed[-window:])
        rec.allowance.append(max(trailing + GRAVITY_MS2 * min(age, GRAVITY_CAP_S), SPEED_FLOOR))
        k = sim.attached_film()
        offset = float("nan")
        if k is not None:
            a, b = int(m.film_offsets[k]), int(m.film_offsets[k + 1])
            mine = free[a:b]
            if mine.any():
                offset = float(s.x[a:b][mine].mean(axis=0) @ f.normal - sim.wire.points.mean(axis=0) @ f.normal)
        rec.offset_n.append(offset)
        rec.substeps.append(int(getattr(sim, "substeps", 0)))
        keys = _film_keys(sim, frame_dt)
        bursting_seen.update(int(x) for x in keys[s.film_state == FilmState.BURSTING])
    _summarise(rep, sim, start_counters, len(bursting_seen))
    rep.wall_s = _time.perf_counter() - t_wall
    return rep


def _summarise(rep: CaseReport, sim: Any, start: Mapping[str, int], bursts_seen: int) -> None:
    """Fill the report's maxima, ratio, lag and counters from its records and the sim."""
    r = rep.records.arrays()
    if r["time"].shape[0]:
        late = r["time"] > rep.settle_s + 1e-9
        rep.wand_speed_max = float(r["wand_speed"].max())
        rep.p99_speed_max = float(np.max(r["p99_speed"][late], initial=0.0))
        rep.max_speed_max = float(np.max(r["max_speed"][late], initial=0.0))
        ratio = np.where(late, r["p99_speed"] / r["allowance"], 0.0)
        j = int(np.argmax(ratio))
        rep.ratio_max, rep.ratio_time = float(ratio[j]), float(r["time"][j])
        rep.stretch_max = float(r["stretch"].max())
        rep.all_finite = rep.all_finite and bool(np.all(r["finite"]))
        vn = r["wand_normal_speed"]
        moving = np.abs(vn) > BILLOW_MIN_WAND_SPEED
        lag = -np.sign(vn) * r["offset_n"]
        rep.max_lag_m = float(np.nanmax(np.where(moving, lag, np.nan))) if np.any(moving & np.isfinite(lag)) else 0.0
    counters = dict(sim.counters)
    rep.counters = counters
    rep.films = int(counters.get("films", 0))
    rep.bubbles = int(counters.get("bubbles", 0))
    rep.bursts = max(bursts_seen, int(counters.get("bursts", 0)) - int(start.get("bursts", 0)))
    rep.guards = {k: int(v) - int(start.get(k, 0)) for k, v in counters.items() if k.startswith("guard")}
    rep.solution_level = float(sim.solution.level)
