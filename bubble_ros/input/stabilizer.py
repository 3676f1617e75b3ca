"""Wrists → two wands: camera→world transform, tracking-state gating, bad-input rules, filter, clamps."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from bubble_ros.core.params import check_fields, ranged
from bubble_ros.core.timeline import StampVerdict, StampWindow, StampWindowParams
from bubble_ros.input.errors import InputError
from bubble_ros.input.filters import (
    BSplineFoawParams,
    FilterMethod,
    ForearmCheck,
    GateParams,
    GateVerdict,
    HoltParams,
    InnovationGate,
    OneEuroParams,
    PointFilter,
    make_filter,
)
from bubble_ros.input.skeleton import SkeletonFrame, TrackingState

__all__ = ["FilterMethod", "RotationInput", "StabilizerConfig", "WandEstimate", "WandStabilizer", "WandState",
           "COUNTER_REASONS"]

MAX_CLAMP_DT_S = 0.1   # longest interval the speed/acceleration clamps allow for (see _update_hand)

# Keys of WandStabilizer.counters (all present from the start, so diagnostics have a fixed layout).
COUNTER_REASONS = ("nonfinite", "out_of_volume", "stamp_backwards", "stamp_duplicate", "stamp_future",
                   "stamp_resync", "gap_reset",
                   "not_tracked", "inferred", "missing_joint", "body_switch", "speed_clamped", "accel_clamped",
                   "forearm_inconsistent", "gate_fused", "gate_rejected", "gate_reacquired")
_STAMP_COUNTERS = {StampVerdict.DUPLICATE: "stamp_duplicate", StampVerdict.BACKWARDS: "stamp_backwards",
                   StampVerdict.FUTURE: "stamp_future", StampVerdict.RESYNC: "stamp_resync"}
_GATE_COUNTERS = {GateVerdict.FUSED: "gate_fused", GateVerdict.REJECTED: "gate_rejected",
                  GateVerdict.REACQUIRED: "gate_reacquired"}


class RotationInput(Enum):
    """Which StabilizerConfig field gives the camera rotation."""

    RPY = "rpy"                  # camera_rpy_rad
    QUATERNION = "quaternion"    # camera_quaternion_xyzw


def _vec3(name: str, value: tuple[float, ...]) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be 3 finite numbers, got {value!r}")
    return arr


def rotation_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw)·Ry(pitch)·Rx(roll) (fixed axes x, y, z, as ROS)."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def rotation_from_quaternion(x: float, y: float, z: float, w: float) -> np.ndarray:
    """Rotation matrix of the unit quaternion (x, y, z, w) (normalised here)."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@dataclass(frozen=True)
class StabilizerConfig:
    """All stabiliser parameters, validated on construction (InputError names the field and its range).

    World = scale · R · camera + translation; world is REP-103 (x forward, y left, z up), the simulator's
    frame. The default camera sits 1.05 m up at x = -2.5 m looking along world +x (rpy = 90°, 0, 90° maps
    camera x/y/z to world y/z/x), so a visitor 2.5 m from it stands at the world origin.
    """

    camera_translation_m: tuple[float, float, float] = (-2.5, 0.0, 1.05)
    camera_rotation: RotationInput = RotationInput.RPY
    camera_rpy_rad: tuple[float, float, float] = (1.5707963267948966, 0.0, 1.5707963267948966)
    camera_quaternion_xyzw: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    scale: float = ranged(1.0, 0.01, 100.0, "World metres per camera unit (world = scale * R * camera + "
                                            "translation)")
    volume_min_m: tuple[float, float, float] = (-2.0, -2.5, 0.0)
    volume_max_m: tuple[float, float, float] = (2.0, 2.5, 3.0)
    max_speed_mps: float = ranged(8.0, 0.01, 100.0, "Fastest plausible wand speed, m/s; a faster step is clamped "
                                                   "(speed_clamped)")
    max_accel_mps2: float = ranged(150.0, 0.01, 1e5, "Largest plausible wand acceleration, m/s^2; more is clamped "
                                                    "(accel_clamped)")
    max_gap_s: float = ranged(0.5, 0.001, 3600.0, "A hand unseen for longer than this restarts its filter "
                                                  "(gap_reset), s")
    reacquire_speed_mps: float = ranged(3.0, 0.01, 100.0, "After a hold, gap, resync or body switch the wand "
                                                         "glides back onto the hand at most this much faster "
                                                         "than the hand moves, m/s")
    glide_after_s: float = ranged(0.1, 0.0, 10.0, "Only a hold longer than this ends in a glide; a shorter "
                                                  "dropout is caught up under the speed clamp, s")
    # Stamp window (core/timeline.py): further ahead of the node clock is rejected; a longer jump back
    # re-synchronises (filters reset) instead of being rejected forever.
    future_margin_s: float = ranged(2.0, 0.001, 86400.0, "A skeleton stamped further ahead of this node's clock "
                                                         "is rejected (stamp_future), s")
    reset_gap_s: float = ranged(0.5, 0.001, 3600.0, "A stamp jump back longer than this re-synchronises: filters "
                                                    "reset (stamp_resync), s")
    inferred_weight: float = ranged(0.3, 0.001, 1.0, "Weight of an INFERRED wrist sample without the gate "
                                                   "(tracked = 1)")
    # One Euro behind the outlier gate is the default: it dominates the paper's B-spline+FOAW on the
    # jitter-lag plane (docs/input.md, bench_input). The tuned beta differs from the published (1 Hz, 0).
    method: FilterMethod = FilterMethod.ONE_EURO
    bspline: BSplineFoawParams = field(default_factory=BSplineFoawParams)
    one_euro: OneEuroParams = field(default_factory=lambda: OneEuroParams(min_cutoff_hz=1.0, beta=3.0))
    holt: HoltParams = field(default_factory=HoltParams)
    gate: GateParams = field(default_factory=GateParams)   # outlier stage in front of every method
    left_joint: str = "wrist_left"
    right_joint: str = "wrist_right"
    left_elbow_joint: str = "elbow_left"     # for the gate's forearm-length check (skipped if absent)
    right_elbow_joint: str = "elbow_right"
    rest_left_m: tuple[float, float, float] = (-0.35, -0.3, 1.3)
    rest_right_m: tuple[float, float, float] = (-0.35, 0.3, 1.3)

    def __post_init__(self) -> None:
        check_fields(self, "", InputError)      # ranges, enums (camera_rotation, method), nested params types
        _vec3("camera_translation_m", self.camera_translation_m)
        _vec3("camera_rpy_rad", self.camera_rpy_rad)
        q = np.asarray(self.camera_quaternion_xyzw, dtype=np.float64)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or float(np.linalg.norm(q)) < 1e-9:
            raise InputError(f"camera_quaternion_xyzw must be 4 finite numbers (x, y, z, w) of nonzero "
                             f"norm, got {self.camera_quaternion_xyzw!r}")
        lo, hi = _vec3("volume_min_m", self.volume_min_m), _vec3("volume_max_m", self.volume_max_m)
        if not np.all(lo < hi):
            raise InputError(f"volume_min_m must be < volume_max_m on every axis, got {self.volume_min_m} "
                             f"and {self.volume_max_m}")
        if not self.left_joint or not self.right_joint:
            raise InputError("left_joint and right_joint must name joints (e.g. wrist_left, wrist_right)")
        _vec3("rest_left_m", self.rest_left_m)
        _vec3("rest_right_m", self.rest_right_m)

    def rotation(self) -> np.ndarray:
        """Camera→world rotation matrix."""
        if self.camera_rotation is RotationInput.QUATERNION:
            return rotation_from_quaternion(*self.camera_quaternion_xyzw)
        return rotation_from_rpy(*self.camera_rpy_rad)

    def stamp_window(self) -> StampWindowParams:
        """Parameters of the stamp window."""
        return StampWindowParams(future_margin_s=self.future_margin_s, reset_gap_s=self.reset_gap_s)

    def filter_params(self) -> BSplineFoawParams | OneEuroParams | HoltParams | None:
        """Parameters of the selected method."""
        by_method: dict[FilterMethod, BSplineFoawParams | OneEuroParams | HoltParams | None] = {
            FilterMethod.BSPLINE_FOAW: self.bspline, FilterMethod.ONE_EURO: self.one_euro,
            FilterMethod.HOLT: self.holt, FilterMethod.NONE: None}
        return by_method[self.method]


@dataclass(frozen=True, eq=False)
class WandState:
    """One wand in the world frame; `tracked` is False while the hand is held (not measured)."""

    position: np.ndarray
    velocity: np.ndarray
    raw_position: np.ndarray
    smoothed_position: np.ndarray
    tracked: bool


@dataclass(frozen=True, eq=False)
class WandEstimate:
    """Both wands of the driving visitor at one stamp."""

    stamp_ns: int
    body_id: int
    left: WandState
    right: WandState


class _Hand:
    """Per-wrist filter, last output and the time of its last measurement."""

    def __init__(self, config: StabilizerConfig, rest: np.ndarray) -> None:
        self.filter: PointFilter = make_filter(config.method, config.filter_params())
        self.gate: InnovationGate | None = InnovationGate(config.gate) if config.gate.enabled else None
        self.forearm = ForearmCheck(config.gate.forearm_tolerance_m)
        self.position = rest.copy()
        self.velocity = np.zeros(3)
        self.raw = rest.copy()
        self.smoothed = rest.copy()
        self.last_update_s: float | None = None   # time of the last measurement of this hand
        self.last_output_s: float | None = None   # time of the last output, measured or held
        self.gliding = False                      # the output is gliding back onto the hand (see _glide)
        self.restarted = False                    # ... because the filter restarted (a glide however short the gap)

    def reset(self) -> None:
        self.filter.reset()
        self.gliding = self.restarted = self.last_update_s is not None
        if self.gate is not None:
            self.gate.reset()
        self.forearm.reset()

    def held(self, t_s: float | None = None) -> WandState:
        """The last output, not moving; the next measurement glides back onto the hand instead of jumping."""
        self.velocity = np.zeros(3)
        self.gliding = self.gliding or self.last_update_s is not None
        if t_s is not None:
            self.last_output_s = t_s
        return WandState(self.position.copy(), self.velocity.copy(), self.raw.copy(), self.smoothed.copy(), False)


class WandStabilizer:
    """Turns SkeletonFrames of the driving body into WandEstimates; rejections counted in `counters`."""

    def __init__(self, config: StabilizerConfig | None = None) -> None:
        self.config = config or StabilizerConfig()
        self._rotation = self.config.rotation()
        self._translation = np.asarray(self.config.camera_translation_m, dtype=np.float64)
        self._lo = np.asarray(self.config.volume_min_m, dtype=np.float64)
        self._hi = np.asarray(self.config.volume_max_m, dtype=np.float64)
        self.counters: dict[str, int] = {k: 0 for k in COUNTER_REASONS}
        self._left = _Hand(self.config, np.asarray(self.config.rest_left_m, dtype=np.float64))
        self._right = _Hand(self.config, np.asarray(self.config.rest_right_m, dtype=np.float64))
        self._t0_ns: int | None = None
        self._window = StampWindow(self.config.stamp_window())
        self._body_id: int | None = None

    def camera_to_world(self, p_camera: np.ndarray) -> np.ndarray:
        """World position of a camera-frame point."""
        return self.config.scale * (self._rotation @ np.asarray(p_camera, dtype=np.float64)) + self._translation

    @property
    def last_stamp_ns(self) -> int | None:
        """The last accepted stamp (None before the first)."""
        return self._window.last_ns

    def _accept_stamp(self, stamp_ns: int, now_ns: int | None) -> bool:
        """Stamp window check; a resync (new timeline) resets both hands and the time origin."""
        verdict = self._window.check(stamp_ns, now_ns)
        if verdict in _STAMP_COUNTERS:
            self.counters[_STAMP_COUNTERS[verdict]] += 1
        if not verdict.accepted:
            return False
        if verdict is StampVerdict.RESYNC:
            for hand in (self._left, self._right):
                hand.reset()
                if hand.last_update_s is not None:   # as after a gap: glide from the held pose, no jump
                    hand.last_update_s = hand.last_output_s = -MAX_CLAMP_DT_S
            self._t0_ns = None
        if self._t0_ns is None:
            self._t0_ns = stamp_ns
        return True

    def update(self, frame: SkeletonFrame, now_ns: int | None = None) -> WandEstimate | None:
        """One frame of the driving body → wands; None when the frame is rejected (stamp window).

        `now_ns` is the node clock (stamps further ahead than the window's margin are rejected);
        None offline (replays), where only the stamp order counts.
        """
        if not self._accept_stamp(frame.stamp_ns, now_ns):
            return None
        if self._body_id is not None and frame.body_id != self._body_id:
            self.counters["body_switch"] += 1
            self._left.reset()
            self._right.reset()
        self._body_id = frame.body_id
        t_s = (frame.stamp_ns - self._t0_ns) * 1e-9  # type: ignore[operator]
        c = self.config
        left = self._update_hand(self._left, frame, c.left_joint, c.left_elbow_joint, t_s)
        right = self._update_hand(self._right, frame, c.right_joint, c.right_elbow_joint, t_s)
        return WandEstimate(frame.stamp_ns, frame.body_id, left, right)

    def hold(self, stamp_ns: int, now_ns: int | None = None) -> WandEstimate | None:
        """No body this frame: both wands hold (tracked=False); None before any body or for a bad stamp."""
        if self._body_id is None or not self._accept_stamp(int(stamp_ns), now_ns):
            return None
        t_s = (int(stamp_ns) - self._t0_ns) * 1e-9  # type: ignore[operator]
        return WandEstimate(int(stamp_ns), self._body_id, self._left.held(t_s), self._right.held(t_s))

    def _forearm_consistent(self, hand: _Hand, frame: SkeletonFrame, elbow: str, p_cam: np.ndarray) -> bool:
        """Tracked wrist: does |wrist − elbow| match the learned forearm? (True if the elbow is unusable.)"""
        if not frame.has_joint(elbow):
            return True
        j = frame.index(elbow)
        e = frame.positions[j].astype(np.float64)
        if int(frame.tracking_state[j]) != TrackingState.TRACKED or not np.all(np.isfinite(e)):
            return True
        if hand.forearm.consistent(p_cam, e):
            return True
        self.counters["forearm_inconsistent"] += 1
        return False

    def _update_hand(self, hand: _Hand, frame: SkeletonFrame, joint: str, elbow: str, t_s: float) -> WandState:
        if not frame.has_joint(joint):
            self.counters["missing_joint"] += 1
            return hand.held(t_s)
        i = frame.index(joint)
        p_cam = frame.positions[i].astype(np.float64)
        state = int(frame.tracking_state[i])
        if not np.all(np.isfinite(p_cam)):
            self.counters["nonfinite"] += 1
            return hand.held(t_s)
        if state == TrackingState.NOT_TRACKED:
            self.counters["not_tracked"] += 1
            return hand.held(t_s)
        p = self.camera_to_world(p_cam)
        if np.any(p < self._lo) or np.any(p > self._hi):
            self.counters["out_of_volume"] += 1
            return hand.held(t_s)
        weight = 1.0
        if state == TrackingState.INFERRED:
            self.counters["inferred"] += 1
            weight = self.config.inferred_weight
        if hand.last_update_s is not None and t_s - hand.last_update_s > self.config.max_gap_s:
            self.counters["gap_reset"] += 1
            hand.reset()
        p_in = p
        if hand.gate is not None:   # outlier stage: suspect samples far from the prediction are replaced
            suspect = state == TrackingState.INFERRED or not self._forearm_consistent(hand, frame, elbow, p_cam)
            p_gated, verdict = hand.gate.update(t_s, p_cam, suspect)
            if verdict in _GATE_COUNTERS:
                self.counters[_GATE_COUNTERS[verdict]] += 1
            if verdict is not GateVerdict.ACCEPTED:   # fused or predicted: the gate already weighed it
                p_in, weight = self.camera_to_world(p_gated), 1.0
        pos, vel = hand.filter.update(t_s, p_in, weight)
        hand.raw = p
        hand.smoothed = hand.filter.smoothed
        last = hand.last_update_s
        back = last is not None and hand.last_output_s != last                  # the first measurement after a hold
        if back and hand.gliding and not hand.restarted and t_s - (last or 0.0) <= self.config.glide_after_s:
            hand.gliding = False            # a dropout of a frame or two: the hand is about where it was
        if hand.gliding:
            # back after a hold, gap, resync or body switch: the held pose glides onto the hand (a wire that
            # jumped to a re-found hand would whip the film at tens of m/s)
            last = hand.last_output_s if hand.last_output_s is not None else hand.last_update_s
            pos, vel = self._glide(hand, pos, vel, min(max(t_s - (last if last is not None else t_s), 1e-6),
                                                       MAX_CLAMP_DT_S))
        elif hand.last_update_s is not None:
            # clamps use the time since this hand's last measurement, at most MAX_CLAMP_DT_S
            dt = min(max(t_s - hand.last_update_s, 1e-6), MAX_CLAMP_DT_S)
            pos, vel = self._clamp(hand, pos, vel, dt)
        hand.position, hand.velocity = pos, vel
        hand.last_update_s = hand.last_output_s = t_s
        return WandState(pos.copy(), vel.copy(), p.copy(), hand.smoothed.copy(), True)

    def _glide(self, hand: _Hand, pos: np.ndarray, vel: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Move the output toward the filtered pose at most reacquire_speed + the hand's speed (capped at
        max_speed) over dt; the velocity reported is the glide's own. Gliding ends on reaching the hand."""
        c = self.config
        speed = min(c.reacquire_speed_mps + float(np.linalg.norm(vel)), c.max_speed_mps)
        step = pos - hand.position
        step_norm = float(np.linalg.norm(step))
        if step_norm <= speed * dt:
            hand.gliding = hand.restarted = False
            return self._clamp(hand, pos, vel, dt)
        moved = step * (speed * dt / step_norm)
        return hand.position + moved, moved / dt

    def _clamp(self, hand: _Hand, pos: np.ndarray, vel: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Speed clamp on velocity and on the position step, acceleration clamp on the velocity change."""
        vmax, amax = self.config.max_speed_mps, self.config.max_accel_mps2
        speed = float(np.linalg.norm(vel))
        if speed > vmax:
            vel = vel * (vmax / speed)
            self.counters["speed_clamped"] += 1
        dv = vel - hand.velocity
        dv_norm = float(np.linalg.norm(dv))
        if dv_norm > amax * dt:
            vel = hand.velocity + dv * (amax * dt / dv_norm)
            self.counters["accel_clamped"] += 1
        step = pos - hand.position
        step_norm = float(np.linalg.norm(step))
        if step_norm > vmax * dt:
            pos = hand.position + step * (vmax * dt / step_norm)
            self.counters["speed_clamped"] += 1
        return pos, vel
