"""Scripted gestures of the paper (Figs 10a-f, 11b/14c) on a standing body, plus a seeded Kinect-like noise model."""
from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from bubble_ros.input.errors import InputError
from bubble_ros.input.skeleton import JOINT_INDEX, JOINT_NAMES, SkeletonFrame, TrackingState


class Gesture(Enum):
    """Scripted wrist motions: Kim & Park 2017 Figure 10 a-f and the single-wand lift of Figs 11b/14c.

    The two-wand film spans the wands left-right, so its normal is the visitor's forward direction (-z in
    camera axes): the Fig. 10 gestures stroke the wands forward at 0.3-1 m/s (the film billows behind the
    wire) and, where the paper shows a bubble, close the hands below tool.closing_distance at the end of
    the stroke so it pinches off.
    """

    STRAIGHT = "straight"                          # 10a: straight forward strokes, few redirections
    ONE_HAND_CIRCLE = "one_hand_circle"            # 10b: left hand circles (in a plane with forward), right straight
    BOTH_CIRCLE = "both_circle"                    # 10c: both hands circle while stroking forward
    TWISTED_REDIRECTIONS = "twisted_redirections"  # 10d: sudden, increasingly twisted redirections: the film bursts
    UP_DOWN = "up_down"                            # 10e: many sudden up-and-down moves while going forward
    LIFT_FROM_BOTTOM = "lift_from_bottom"          # 10f: both hands lifted from the bottom, up and forward
    SINGLE_WAND_LIFT = "single_wand_lift"          # 11b/14c: one hand dips the ring and lifts it out
    BLOW_AND_CLOSE = "blow_and_close"              # demo: sweep the open loop to inflate, close it, reopen (x3)


RANDOM_GESTURE = "random"   # skeleton_publisher gesture:=random: a new seeded gesture every loop (a day of visitors)


def gesture_for_loop(name: str, seed: int, loop: int) -> Gesture:
    """Gesture `name`, or for "random" the seeded pick of the loop-th script (same seed, same day)."""
    if name != RANDOM_GESTURE:
        try:
            return Gesture(name)
        except ValueError:
            raise InputError(f"gesture {name!r} unknown; use {RANDOM_GESTURE} or one of "
                             f"{', '.join(g.value for g in Gesture)}") from None
    gestures = list(Gesture)
    return gestures[int(np.random.default_rng([int(seed), int(loop)]).integers(len(gestures)))]


Offset = Callable[[float], np.ndarray]

BLOW_CYCLES = 3
CLOSED_WRIST_GAP_M = 0.11   # wrists holding wands meet no closer than ~0.1-0.15 m (tool.closing_distance 0.15)
FIG10_BUBBLES = 2           # blow-and-close strokes of the Fig. 10 gestures that end in a bubble
REOPEN_GAP_M = 0.46         # wrist gap a reopening loop reaches quickly, just below tool.reopen_distance 0.5 m
_PLANES = {"xy": (0, 1), "yz": (1, 2), "xz": (0, 2)}   # circle planes (camera axes)


def _min_jerk(tau: float) -> float:
    """Minimum-jerk profile 0→1 on tau∈[0,1] (zero speed and acceleration at both ends)."""
    tau = min(max(tau, 0.0), 1.0)
    return tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)


@dataclass
class _Track:
    """Piecewise wrist offset from the rest pose: a list of (t0, t1, f(t)) segments, held outside them."""

    segments: list[tuple[float, float, Offset]] = field(default_factory=list)
    events_s: list[float] = field(default_factory=list)   # sudden redirections (for overshoot scoring)

    @property
    def end_s(self) -> float:
        return self.segments[-1][1] if self.segments else 0.0

    def end_point(self) -> np.ndarray:
        return self.segments[-1][2](self.segments[-1][1]) if self.segments else np.zeros(3)

    def hold(self, duration: float) -> _Track:
        p, t0 = self.end_point().copy(), self.end_s
        self.segments.append((t0, t0 + duration, lambda t: p))
        return self

    def min_jerk(self, target: tuple[float, float, float], duration: float) -> _Track:
        a, b, t0 = self.end_point().copy(), np.asarray(target, float), self.end_s
        self.segments.append((t0, t0 + duration, lambda t: a + (b - a) * _min_jerk((t - t0) / duration)))
        return self

    def sweep_and_close(self, target: tuple[float, float, float], inward: float, duration: float,
                        closing: float) -> _Track:
        """Min-jerk sweep to target over duration; x also moves by `inward` (min-jerk) during the last `closing` s."""
        a, b, t0 = self.end_point().copy(), np.asarray(target, float), self.end_s
        start = duration - closing

        def f(t: float, a=a, b=b, t0=t0) -> np.ndarray:
            p = a + (b - a) * _min_jerk((t - t0) / duration)
            p[0] += inward * _min_jerk((t - t0 - start) / closing)
            return p
        self.segments.append((t0, t0 + duration, f))
        return self

    def polyline(self, points: list[tuple[float, float, float]], speed: float, sudden: bool = True) -> _Track:
        """Constant-speed straight strokes through points; each corner is a sudden redirection."""
        for q in points:
            a, b, t0 = self.end_point().copy(), np.asarray(q, float), self.end_s
            duration = max(float(np.linalg.norm(b - a)) / speed, 1e-3)

            def straight(t: float, a: np.ndarray = a, b: np.ndarray = b, t0: float = t0,
                         d: float = duration) -> np.ndarray:
                return a + (b - a) * ((t - t0) / d)
            self.segments.append((t0, t0 + duration, straight))
            if sudden:
                self.events_s.append(t0 + duration)
        return self

    def stroke(self, points: list[tuple[float, float, float]], duration: float) -> _Track:
        """Straight legs through points, min-jerk in arc length (still at both ends): gentle redirections."""
        t0 = self.end_s
        pts = np.vstack([self.end_point()] + [np.asarray(q, float) for q in points])
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])

        def f(t: float, t0=t0) -> np.ndarray:
            s = arc[-1] * _min_jerk((t - t0) / duration)
            return np.array([np.interp(s, arc, pts[:, d]) for d in range(3)])
        self.segments.append((t0, t0 + duration, f))
        return self

    def close_over(self, inward: float, closing: float) -> _Track:
        """Over the last `closing` s of the track so far, x also moves by `inward` (min-jerk): the hands meet."""
        tc = self.end_s - closing

        def shifted(f: Offset) -> Offset:
            def g(t: float) -> np.ndarray:
                p = np.array(f(t), float)
                p[0] += inward * _min_jerk((t - tc) / closing)
                return p
            return g
        self.segments = [(t0, t1, shifted(f) if t1 > tc else f) for t0, t1, f in self.segments]
        return self

    def circle(self, centre: tuple[float, float, float], turns: float, duration: float, sign: float,
               plane: str = "xy", drift: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> _Track:
        """Circle about centre in `plane` (frontal xy, sagittal yz holding the forward axis, horizontal xz),
        starting at the current point; angle and centre drift (added to the centre, min-jerk) over duration."""
        start, t0, c = self.end_point().copy(), self.end_s, np.asarray(centre, float)
        i, j = _PLANES[plane]
        shift = np.asarray(drift, float)
        r0 = start - c
        radius, phase = float(np.hypot(r0[i], r0[j])), float(np.arctan2(r0[j], r0[i]))

        def f(t: float, t0=t0) -> np.ndarray:
            u = _min_jerk((t - t0) / duration)
            ang = phase + sign * 2.0 * np.pi * turns * u
            p = start + shift * u
            p[i] = c[i] + shift[i] * u + radius * np.cos(ang)
            p[j] = c[j] + shift[j] * u + radius * np.sin(ang)
            return p
        self.segments.append((t0, t0 + duration, f))
        return self

    def __call__(self, t: float) -> np.ndarray:
        for t0, t1, f in self.segments:
            if t <= t1:
                return f(max(t, t0))
        return self.end_point()


_REST = (0.0, 0.0, 0.0)
_DRAWN_BACK = (0.0, 0.02, 0.18)     # hands drawn back towards the chest, ready for a forward stroke
_CIRCLE_BACK = (0.0, 0.04, 0.15)
_UP_DOWN_BACK = (0.0, 0.10, 0.17)
_LOW = (0.0, -0.28, 0.14)           # hands low and near the body: lift_from_bottom starts here
_RING_LOW = (-0.05, -0.35, 0.20)    # single_wand_lift: the ring down in the solution


def _closing_inward() -> float:
    """x each wrist moves inward so the rest gap closes to CLOSED_WRIST_GAP_M."""
    return 0.5 * (float(_REST_WRIST["right"][0] - _REST_WRIST["left"][0]) - CLOSED_WRIST_GAP_M)


def _reopen(tr: _Track, side: float) -> _Track:
    """Open the closed loop back to rest: quickly to REOPEN_GAP_M, then slowly, so the new film (meshed
    once the gap passes tool.reopen_distance) is not stretched thin by a fast opening."""
    nearly = 0.5 * (float(_REST_WRIST["right"][0] - _REST_WRIST["left"][0]) - REOPEN_GAP_M)
    return tr.min_jerk((side * nearly, 0.0, 0.0), 0.8).min_jerk(_REST, 0.5)


def _after_bubble(tr: _Track, side: float, k: int, ready: tuple[float, float, float], watch_s: float = 1.4,
                  ready_s: float = 1.2) -> None:
    """After the k-th closing: hold while the bubble floats off, reopen at rest and (not after the last)
    get ready for the next stroke."""
    tr.hold(watch_s if k + 1 < FIG10_BUBBLES else 0.6)
    _reopen(tr, side)
    if k + 1 < FIG10_BUBBLES:
        tr.hold(0.3).min_jerk(ready, ready_s)


def _tracks(gesture: Gesture) -> tuple[_Track, _Track]:
    """Left and right wrist offsets (metres, camera axes) from the rest pose; 1 s still at both ends.

    Camera axes: x right, y up, z away from the camera; the visitor faces the camera, so -z is forward,
    along the normal of the two-wand film. Wrists stay within ~0.55 m of the shoulders (the arm's reach).
    """
    left, right = _Track(), _Track()
    left.segments.append((0.0, 1.0, lambda t: np.zeros(3)))
    right.segments.append((0.0, 1.0, lambda t: np.zeros(3)))
    sides = ((left, 1.0), (right, -1.0))   # +1: inward is +x for the left wrist
    inward = _closing_inward()
    if gesture is Gesture.STRAIGHT:
        # the bubble grows straight on the wands: two straight 0.36 m forward strokes (one gentle
        # redirection, peak 0.68 m/s; the bag billows behind the wire), each followed by a pause and a slow
        # return (peak 0.34 m/s); the loop stays open, so the film (fig8 drains it) stays on the wire
        for tr, _ in sides:
            tr.min_jerk(_DRAWN_BACK, 1.5)
            for k in range(2):
                tr.stroke([(0.0, 0.06, 0.0), (0.0, 0.09, -0.18)], 1.0).hold(1.0 if k == 0 else 1.8)
                tr.min_jerk(_DRAWN_BACK if k == 0 else _REST, 2.0 if k == 0 else 1.5)
    elif gesture in (Gesture.ONE_HAND_CIRCLE, Gesture.BOTH_CIRCLE):
        # 1.5 turns of a 6 cm circle in the sagittal (y-z) plane while the centre drifts 0.27 m forward
        # (up to ~1 m/s); the other hand (ONE_HAND_CIRCLE) strokes straight forward to the mirror point
        for tr, _ in sides:
            tr.min_jerk(_CIRCLE_BACK, 1.0)
        for k in range(FIG10_BUBBLES):
            for tr, _ in sides:
                if tr is left or gesture is Gesture.BOTH_CIRCLE:
                    tr.circle((0.0, 0.10, 0.15), 1.5, 1.5, -1.0, plane="yz", drift=(0.0, 0.03, -0.27))
            if gesture is Gesture.ONE_HAND_CIRCLE:
                x, y, z = left.end_point()
                right.stroke([(-x, y, z)], 1.5)
            for tr, side in sides:
                tr.close_over(side * inward, 0.5)
                _after_bubble(tr, side, k, _CIRCLE_BACK, watch_s=1.0, ready_s=1.0)
    elif gesture is Gesture.TWISTED_REDIRECTIONS:
        # twelve constant 1.1 m/s strokes with sudden corners, 0.25-0.36 m forward in all; the hands swing
        # in opposite phase (one up and ahead while the other is down and behind), ever wider: the loop
        # twists and the film bursts
        n = 12
        for tr, side in sides:
            tr.min_jerk((0.0, 0.06, 0.17), 1.0)
            pts = []
            for k in range(1, n + 1):
                a = 0.03 + 0.08 * k / n
                s = side * (-1.0) ** k
                pts.append((side * 0.3 * a * s, 0.08 + a * s, 0.17 - 0.30 * k / n - 0.5 * a * s))
            tr.polyline(pts, 1.1).hold(0.6).min_jerk(_REST, 1.2)
    elif gesture is Gesture.UP_DOWN:
        # five sudden up-and-down strokes at 0.8 m/s while going 0.34 m forward (0.6 m/s forward),
        # closing over the last 0.6 s; twice
        pts = [(0.0, 0.16 if j % 2 else 0.06, _UP_DOWN_BACK[2] - 0.34 * j / 5) for j in range(1, 6)]
        for tr, side in sides:
            tr.min_jerk(_UP_DOWN_BACK, 1.0)
            for k in range(FIG10_BUBBLES):
                tr.polyline(pts, 0.8).close_over(side * inward, 0.6)
                _after_bubble(tr, side, k, _UP_DOWN_BACK, watch_s=1.2, ready_s=1.0)
    elif gesture is Gesture.LIFT_FROM_BOTTOM:
        # from low near the body, sudden strokes up and forward (0.7 m/s, two corners), closing over the
        # last 0.6 s: the bag hangs below the rising wands (tilted downward); twice
        for tr, side in sides:
            tr.min_jerk(_LOW, 1.5)
            for k in range(FIG10_BUBBLES):
                tr.polyline([(0.0, -0.12, 0.04), (0.0, 0.04, -0.09), (0.0, 0.13, -0.17)], 0.7)
                tr.close_over(side * inward, 0.6)
                _after_bubble(tr, side, k, _LOW, ready_s=1.5)
    elif gesture is Gesture.BLOW_AND_CLOSE:
        # camera axes: x right, y up, z away from the camera; the visitor faces the camera, so -z is forward
        for tr, side in sides:
            for _ in range(BLOW_CYCLES):
                tr.min_jerk((0.0, 0.0, 0.10), 0.6)                  # draw the open loop back towards the body
                # sweep forward and up (the film inflates) and, over the last 0.5 s, bring the hands together
                tr.sweep_and_close((0.0, 0.10, -0.18), side * inward, 1.3, 0.5)
                tr.hold(0.4)                                        # the bubble pinches off and floats away
                tr.min_jerk((0.0, 0.0, 0.0), 0.7)                   # open again: a new film forms
    elif gesture is Gesture.SINGLE_WAND_LIFT:
        # the right hand dips the ring slowly into the solution, holds it there, lifts it 0.8 m straight up
        # out of it (peak 1.1 m/s, along the ring's normal: the film bags below) and holds it up; the left
        # hand hangs at the side
        left.min_jerk((0.1, -0.32, 0.3), 1.0)
        right.min_jerk(_RING_LOW, 2.0).hold(0.5).stroke([(-0.05, 0.45, 0.0)], 1.4).hold(2.0)
    else:  # pragma: no cover - exhaustive over Gesture
        raise InputError(f"unknown gesture {gesture!r}")
    end = max(left.end_s, right.end_s)
    for tr in (left, right):
        if tr.end_s < end:
            tr.hold(end - tr.end_s)
    if gesture is not Gesture.BLOW_AND_CLOSE:
        # 1 s still, and the script ends on a whole 0.1 s (a frame of both the 30 Hz camera and 50 Hz film)
        still = 1.0 + (math.ceil(round(10.0 * (end + 1.0), 6)) / 10.0 - (end + 1.0))
        for tr in (left, right):
            tr.hold(still)
    return left, right


# Standing body template: offsets from the pelvis, camera axes (x right, y up, z away), facing the camera.
_TEMPLATE = {
    "pelvis": (0, 0, 0), "spine_navel": (0, 0.20, 0), "spine_chest": (0, 0.40, 0), "neck": (0, 0.60, 0),
    "clavicle_left": (-0.05, 0.55, 0), "shoulder_left": (-0.18, 0.52, 0),
    "clavicle_right": (0.05, 0.55, 0), "shoulder_right": (0.18, 0.52, 0),
    "hip_left": (-0.10, -0.05, 0), "knee_left": (-0.10, -0.48, -0.02), "ankle_left": (-0.10, -0.88, 0),
    "foot_left": (-0.10, -0.93, -0.10),
    "hip_right": (0.10, -0.05, 0), "knee_right": (0.10, -0.48, -0.02), "ankle_right": (0.10, -0.88, 0),
    "foot_right": (0.10, -0.93, -0.10),
    "head": (0, 0.75, 0), "nose": (0, 0.73, -0.10), "eye_left": (-0.03, 0.78, -0.08),
    "ear_left": (-0.07, 0.76, 0), "eye_right": (0.03, 0.78, -0.08), "ear_right": (0.07, 0.76, 0),
}
_REST_WRIST = {"left": np.array([-0.30, 0.35, -0.35]), "right": np.array([0.30, 0.35, -0.35])}
_UPPER_ARM_M, _FOREARM_M = 0.30, 0.27
_HAND_JOINTS = {side: [JOINT_INDEX[f"{j}_{side}"] for j in ("wrist", "hand", "handtip", "thumb")]
                for side in ("left", "right")}


def _elbow(shoulder: np.ndarray, wrist: np.ndarray, outward: float) -> np.ndarray:
    """Two-link IK: elbow bent down and outward so the arm keeps its segment lengths."""
    d = wrist - shoulder
    dist = float(np.linalg.norm(d))
    axis = d / max(dist, 1e-9)
    dist = min(dist, _UPPER_ARM_M + _FOREARM_M - 1e-4)
    along = (dist * dist + _UPPER_ARM_M ** 2 - _FOREARM_M ** 2) / (2.0 * dist)
    height = np.sqrt(max(_UPPER_ARM_M ** 2 - along * along, 0.0))
    bend = np.array([outward, -1.0, 0.2])
    bend -= axis * float(bend @ axis)
    bend /= max(float(np.linalg.norm(bend)), 1e-9)
    return shoulder + axis * along + bend * height


def body_pose(pelvis: np.ndarray, wrist_left: np.ndarray, wrist_right: np.ndarray) -> np.ndarray:
    """All 32 joint positions (float64 (32,3)) of a standing body with the given wrist positions."""
    p = np.zeros((len(JOINT_NAMES), 3))
    for name, off in _TEMPLATE.items():
        p[JOINT_INDEX[name]] = pelvis + np.asarray(off, float)
    for side, wrist, outward in (("left", wrist_left, -1.0), ("right", wrist_right, 1.0)):
        sh = p[JOINT_INDEX[f"shoulder_{side}"]]
        el = _elbow(sh, wrist, outward)
        fore = (wrist - el) / max(float(np.linalg.norm(wrist - el)), 1e-9)
        p[JOINT_INDEX[f"elbow_{side}"]] = el
        p[JOINT_INDEX[f"wrist_{side}"]] = wrist
        p[JOINT_INDEX[f"hand_{side}"]] = wrist + 0.08 * fore
        p[JOINT_INDEX[f"handtip_{side}"]] = wrist + 0.16 * fore
        p[JOINT_INDEX[f"thumb_{side}"]] = wrist + 0.06 * fore + np.array([0.0, 0.03, 0.0])
    return p


@dataclass(frozen=True)
class KinectNoise:
    """Kinect-like noise: σ_axial(z) = a + b·z² (Khoshelham & Oude Elberink 2012), lateral a fraction of it."""

    axial_a_m: float = 1.5e-3          # σ at zero range
    axial_b_per_m: float = 1.5e-3      # quadratic growth: 2.5 mm at 0.8 m, 11 mm at 2.5 m, 39 mm at 5 m
    lateral_ratio: float = 0.5
    correlation: float = 0.5           # AR(1) coefficient of the jitter between frames
    drop_probability: float = 0.02     # whole frame missing
    body_loss_probability: float = 0.003   # per frame: body disappears for 5..30 frames
    p_tracked_to_inferred: float = 0.015
    p_inferred_to_tracked: float = 0.2
    p_inferred_to_lost: float = 0.1
    p_lost_to_tracked: float = 0.15
    inferred_noise_gain: float = 2.0
    inferred_bias_m: float = 0.03
    crossing_outlier_probability: float = 0.04   # per frame while the hand is in front of the torso
    crossing_outlier_frames: tuple[int, int] = (2, 6)

    def sigma(self, z_m: np.ndarray) -> np.ndarray:
        """Axial jitter σ (m) at range z."""
        return self.axial_a_m + self.axial_b_per_m * np.square(z_m)


@dataclass
class SyntheticSample:
    """One camera frame: the noisy bodies as the tracker reports them (empty when dropped) and the truth."""

    noisy: list[SkeletonFrame]
    truth: SkeletonFrame
    dropped: bool = False


class SyntheticSource:
    """Deterministic stream of SyntheticSamples at rate_hz; the same seed gives identical output."""

    BODY_ID = 1
    SECOND_BODY_ID = 2

    def __init__(self, gesture: Gesture, seed: int, rate_hz: float = 30.0, duration_s: float | None = None,
                 distance_m: float = 2.5, noise: KinectNoise | None = None, second_visitor: bool = False,
                 start_ns: int = 1_000_000_000) -> None:
        if not isinstance(gesture, Gesture):
            raise InputError(f"gesture must be a Gesture, got {gesture!r}")
        if not 1.0 <= rate_hz <= 240.0:
            raise InputError(f"rate_hz must be in [1, 240], got {rate_hz}")
        if not 0.5 <= distance_m <= 6.0:
            raise InputError(f"distance_m must be in [0.5, 6], got {distance_m}")
        self.gesture, self.seed, self.rate_hz = gesture, int(seed), float(rate_hz)
        self.left_track, self.right_track = _tracks(gesture)
        self.duration_s = float(duration_s) if duration_s is not None else self.left_track.end_s
        if self.duration_s <= 0.0:
            raise InputError(f"duration_s must be > 0, got {duration_s}")
        self.noise = noise or KinectNoise()
        self.pelvis = np.array([0.0, -0.10, distance_m])
        self.second_visitor = second_visitor
        self.start_ns = int(start_ns)

    @property
    def events_s(self) -> dict[str, list[float]]:
        """Times (s from start) of sudden redirections per hand, for overshoot scoring."""
        return {"left": list(self.left_track.events_s), "right": list(self.right_track.events_s)}

    def __len__(self) -> int:
        return int(np.floor(self.duration_s * self.rate_hz)) + 1

    def truth_wrists(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Noise-free wrist positions (camera frame) at time t_s from the start."""
        return (self.pelvis + _REST_WRIST["left"] + self.left_track(t_s),
                self.pelvis + _REST_WRIST["right"] + self.right_track(t_s))

    def __iter__(self) -> Iterator[SyntheticSample]:
        rng = np.random.default_rng(self.seed)
        nz = self.noise
        n_joints = len(JOINT_NAMES)
        jitter = _Jitter(nz, n_joints)
        jitter2 = _Jitter(nz, n_joints)
        hands = {side: _HandNoise(side) for side in ("left", "right")}
        body_lost_frames = 0
        period_ns = 1e9 / self.rate_hz
        for k in range(len(self)):
            t = k / self.rate_hz
            stamp = self.start_ns + int(round(k * period_ns))
            truth_pos = body_pose(self.pelvis, *self.truth_wrists(t))
            truth = SkeletonFrame(stamp, self.BODY_ID, JOINT_NAMES, truth_pos, np.ones(n_joints, np.float32),
                                  np.full(n_joints, TrackingState.TRACKED, np.uint8))
            # Random draws happen every frame in a fixed order so the stream stays reproducible.
            offsets = jitter.step(rng, truth_pos)
            noisy_pos = truth_pos + offsets
            states = np.full(n_joints, TrackingState.TRACKED, np.uint8)
            conf = np.ones(n_joints, np.float32)
            u = rng.random(6)   # [0,1] state chains, [2,3] outlier starts, [4] frame drop, [5] body loss
            for i, hand in enumerate(hands.values()):
                hand.step(rng, nz, u[i], u[2 + i], self.pelvis, truth_pos, offsets, noisy_pos, states, conf)
            dropped = bool(u[4] < nz.drop_probability)
            if body_lost_frames > 0:
                body_lost_frames -= 1
            elif u[5] < nz.body_loss_probability:
                body_lost_frames = int(rng.integers(5, 31))
            frames: list[SkeletonFrame] = []
            if not dropped and body_lost_frames == 0:
                frames.append(SkeletonFrame(stamp, self.BODY_ID, JOINT_NAMES, noisy_pos, conf, states))
            if self.second_visitor:
                pose2 = _idle_pose(t)
                pos2 = pose2 + jitter2.step(rng, pose2)
                if not dropped:
                    frames.append(SkeletonFrame(stamp, self.SECOND_BODY_ID, JOINT_NAMES, pos2,
                                                np.ones(n_joints, np.float32),
                                                np.full(n_joints, TrackingState.TRACKED, np.uint8)))
            yield SyntheticSample(noisy=frames, truth=truth, dropped=dropped)


_SECOND_PELVIS = np.array([0.9, -0.1, 3.6])
_CONFIDENCE = {TrackingState.TRACKED: 1.0, TrackingState.INFERRED: 0.5, TrackingState.NOT_TRACKED: 0.0}


def _idle_pose(t: float) -> np.ndarray:
    """A bystander farther back, arms down, swaying slightly."""
    sway = 0.05 * np.sin(2.0 * np.pi * 0.3 * t)
    p = _SECOND_PELVIS
    return body_pose(p, p + np.array([-0.22, -0.15 + sway, -0.05]), p + np.array([0.22, -0.15 - sway, -0.05]))


class _Jitter:
    """Depth-dependent AR(1) jitter of every joint (axial σ(z), lateral a fraction of it)."""

    def __init__(self, noise: KinectNoise, n_joints: int) -> None:
        self.noise = noise
        self.state = np.zeros((n_joints, 3))
        self.innovation = np.sqrt(1.0 - noise.correlation ** 2)
        self.axes = np.array([noise.lateral_ratio, noise.lateral_ratio, 1.0])

    def step(self, rng: np.random.Generator, truth: np.ndarray) -> np.ndarray:
        nz = self.noise
        self.state = nz.correlation * self.state + self.innovation * rng.standard_normal(self.state.shape)
        return self.state * (nz.sigma(truth[:, 2])[:, None] * self.axes)


class _HandNoise:
    """Tracking-state chain, inferred bias, body-crossing outliers and lost-joint freezing of one hand."""

    def __init__(self, side: str) -> None:
        self.idx = _HAND_JOINTS[side]
        self.state = TrackingState.TRACKED
        self.bias = np.zeros(3)
        self.outlier_frames = 0
        self.outlier_offset = np.zeros(3)
        self.outlier_state = TrackingState.TRACKED
        self.last_reported: np.ndarray | None = None

    def _advance_state(self, rng: np.random.Generator, nz: KinectNoise, r: float) -> None:
        st = self.state
        if st is TrackingState.TRACKED and r < nz.p_tracked_to_inferred:
            st = TrackingState.INFERRED
            self.bias = rng.normal(0.0, nz.inferred_bias_m, 3)
        elif st is TrackingState.INFERRED:
            if r < nz.p_inferred_to_tracked:
                st = TrackingState.TRACKED
            elif r < nz.p_inferred_to_tracked + nz.p_inferred_to_lost:
                st = TrackingState.NOT_TRACKED
        elif st is TrackingState.NOT_TRACKED and r < nz.p_lost_to_tracked:
            st = TrackingState.TRACKED
        self.state = st

    def step(self, rng: np.random.Generator, nz: KinectNoise, r_state: float, r_outlier: float,
             pelvis: np.ndarray, truth: np.ndarray, offsets: np.ndarray, noisy: np.ndarray,
             states: np.ndarray, conf: np.ndarray) -> None:
        """Write this hand's joints of one noisy frame in place."""
        self._advance_state(rng, nz, r_state)
        idx, st = self.idx, self.state
        wrist = truth[idx[0]]
        in_front = (abs(wrist[0] - pelvis[0]) < 0.2 and pelvis[1] - 0.1 < wrist[1] < pelvis[1] + 0.6
                    and wrist[2] > pelvis[2] - 0.45)
        if self.outlier_frames == 0 and in_front and r_outlier < nz.crossing_outlier_probability:
            lo, hi = nz.crossing_outlier_frames
            self.outlier_frames = int(rng.integers(lo, hi + 1))
            towards = (pelvis[2] - 0.12 - wrist[2]) * rng.uniform(0.3, 0.7)   # snaps toward the torso
            self.outlier_offset = np.array([rng.normal(0, 0.03), rng.normal(0, 0.03), towards])
            self.outlier_state = TrackingState.TRACKED if rng.random() < 0.5 else TrackingState.INFERRED
        reported = st
        if st is TrackingState.INFERRED:
            noisy[idx] = truth[idx] + self.bias + nz.inferred_noise_gain * offsets[idx]
        if self.outlier_frames > 0:
            noisy[idx] += self.outlier_offset
            self.outlier_frames -= 1
            if st is TrackingState.TRACKED:
                reported = self.outlier_state
        if st is TrackingState.NOT_TRACKED:
            noisy[idx] = self.last_reported if self.last_reported is not None else truth[idx]
        else:
            self.last_reported = noisy[idx].copy()
        states[idx] = reported
        conf[idx] = _CONFIDENCE[TrackingState(reported)]
