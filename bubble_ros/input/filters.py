"""Per-3D-point filters behind one interface (B-spline + FOAW, One Euro, Kinect Holt, none) and the outlier gate.

Each smoothing filter keeps its state in small float64 arrays updated by one numba kernel per sample
(constant work: FOAW is bounded by its maximum window), so costs per sample compare fairly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum, IntEnum
from typing import Protocol

import numpy as np
from numba import njit

from bubble_ros.core.params import check_fields, ranged
from bubble_ros.input.errors import InputError


class FilterMethod(Enum):
    """Trajectory filter applied to each wrist."""

    BSPLINE_FOAW = "bspline_foaw"   # Kim & Park 2017 §4.2-4.3
    ONE_EURO = "one_euro"           # Casiez, Roussel & Vogel 2012
    HOLT = "holt"                   # Kinect SDK joint smoothing (Holt double exponential)
    NONE = "none"                   # raw measurement, finite-difference velocity


class PointFilter(Protocol):
    """One 3D point: feed (time, position, weight in (0,1]); get (position, velocity)."""

    def update(self, t_s: float, position: np.ndarray, weight: float = 1.0) -> tuple[np.ndarray, np.ndarray]: ...

    def reset(self) -> None: ...

    @property
    def smoothed(self) -> np.ndarray: ...


# Uniform cubic B-spline basis: Q(u) = [u^3 u^2 u 1] M [P0 P1 P2 P3]^T.
BSPLINE_M = np.array([[-1.0, 3.0, -3.0, 1.0],
                      [3.0, -6.0, 3.0, 0.0],
                      [-3.0, 0.0, 3.0, 0.0],
                      [1.0, 4.0, 1.0, 0.0]]) / 6.0


def bspline_weights(u: float) -> np.ndarray:
    """Weights of the four control points at parameter u∈[0,1] of a uniform cubic segment."""
    return np.array([u ** 3, u ** 2, u, 1.0]) @ BSPLINE_M


@dataclass(frozen=True)
class BSplineFoawParams:
    """Paper stabiliser: FOAW velocity → B-spline control points (lead-compensated) → pulled Euler integral."""

    foaw_noise_m: float = ranged(0.03, 1e-4, 1.0, "FOAW noise bound d: largest distance (m) of an inner sample "
                                 "from the window's line before the window stops growing")
    foaw_max_window: int = ranged(12, 1, 64, "Longest FOAW window, samples")
    spline_u: float = ranged(1.0, 0.0, 1.0, "Evaluation point in the newest B-spline segment (1 = its end, "
                                            "least lag)")
    velocity_time_s: float = ranged(0.0, 0.0, 5.0, "Time constant of an optional low-pass of the FOAW velocity, "
                                                   "s (0 = off)")
    pull_time_s: float = ranged(0.05, 0.0, 10.0, "Time constant pulling the integrated wand back to the spline "
                                                 "point, s")

    def __post_init__(self) -> None:
        check_fields(self, "", InputError)


@dataclass(frozen=True)
class OneEuroParams:
    """One Euro filter (defaults from Casiez et al. 2012)."""

    min_cutoff_hz: float = ranged(1.0, 0.001, 1000.0, "One Euro minimum cutoff f_cmin, Hz: lower = smoother at "
                                                    "rest, more lag")
    beta: float = ranged(0.0, 0.0, 1000.0, "One Euro speed coefficient beta, s/m: higher = less lag in fast "
                                           "strokes")
    d_cutoff_hz: float = ranged(1.0, 0.001, 1000.0, "Cutoff of the One Euro derivative low-pass, Hz")

    def __post_init__(self) -> None:
        check_fields(self, "", InputError)


@dataclass(frozen=True)
class HoltParams:
    """Kinect SDK NUI_TRANSFORM_SMOOTH_PARAMETERS defaults."""

    smoothing: float = ranged(0.5, 0.0, 0.99, "Kinect SDK smoothing (0 = raw, towards 1 = smoother, more lag)")
    correction: float = ranged(0.5, 0.0, 1.0, "Kinect SDK correction: how fast the estimate follows the raw data")
    prediction: float = ranged(0.5, 0.0, 10.0, "Kinect SDK prediction, frames ahead")
    jitter_radius_m: float = ranged(0.05, 1e-4, 1.0, "Kinect SDK jitter radius, m: smaller moves are damped")
    max_deviation_m: float = ranged(0.04, 1e-4, 1.0, "Kinect SDK largest deviation of the estimate from the raw "
                                                    "data, m")

    def __post_init__(self) -> None:
        check_fields(self, "", InputError)


def one_euro_alpha(dt_s: float, cutoff_hz: float) -> float:
    """α = 1 / (1 + τ/Tₑ) with τ = 1/(2π f_c)."""
    return _alpha(dt_s, cutoff_hz)


@njit(cache=True)
def _alpha(dt: float, cutoff: float) -> float:
    tau = 1.0 / (2.0 * math.pi * cutoff)
    return 1.0 / (1.0 + tau / dt)


@njit(cache=True)
def _foaw(hist_t: np.ndarray, hist_x: np.ndarray, head: int, count: int, d: float, max_n: int,
          out: np.ndarray, line_now: np.ndarray) -> int:
    """Best-fit FOAW (Janabi-Sharifi et al. 2000): longest window (≤ max_n+1 samples) whose inner samples all
    lie within d of the line with the window's least-squares slope through the NEWEST sample.

    Writes the slope to `out` and the LSQ line's value at the newest sample to `line_now`; returns n.
    """
    size = hist_t.shape[0]
    out[:] = 0.0
    line_now[:] = hist_x[head]
    best = 0
    t_new = hist_t[head]
    slope = np.zeros(3)
    x_mean = np.zeros(3)
    d2 = d * d
    for n in range(1, min(max_n, count - 1) + 1):
        m = n + 1
        st = 0.0
        for j in range(m):
            st += hist_t[(head - j) % size]
        t_mean = st / m
        stt = 0.0
        x_mean[:] = 0.0
        for j in range(m):
            i = (head - j) % size
            dtj = hist_t[i] - t_mean
            stt += dtj * dtj
            x_mean += hist_x[i]
        if stt <= 0.0:
            break
        x_mean /= m
        slope[:] = 0.0
        for j in range(m):
            i = (head - j) % size
            slope += (hist_t[i] - t_mean) * (hist_x[i] - x_mean)
        slope /= stt
        ok = True
        for j in range(1, m):                     # inner samples vs the line through the newest one
            i = (head - j) % size
            r = hist_x[i] - hist_x[head] - slope * (hist_t[i] - t_new)
            if r[0] * r[0] + r[1] * r[1] + r[2] * r[2] > d2:
                ok = False
                break
        if not ok:
            break
        out[:] = slope
        line_now[:] = x_mean + slope * (t_new - t_mean)
        best = n
    return best


@njit(cache=True)
def _bspline_foaw_step(t: float, x: np.ndarray, w: float, hist_t: np.ndarray, hist_x: np.ndarray,
                       ints: np.ndarray, ctrl: np.ndarray, wand: np.ndarray, vel: np.ndarray,
                       smooth: np.ndarray, last_t: np.ndarray, basis: np.ndarray, lead: float, d: float,
                       max_n: int, tau_v: float, tau_pull: float) -> None:
    size = hist_t.shape[0]
    if ints[0] == 0:
        ints[0] = 1
        ints[1] = 0
        hist_t[0] = t
        hist_x[0] = x
        for k in range(4):
            ctrl[k] = x
        wand[:] = x
        smooth[:] = x
        vel[:] = 0.0
        last_t[0] = t
        return
    dt = t - last_t[0]
    if dt <= 0.0:
        return
    pred = wand + vel * dt
    xe = pred + w * (x - pred)                    # inferred samples weigh less
    head = (ints[1] + 1) % size
    ints[1] = head
    hist_t[head] = t
    hist_x[head] = xe
    if ints[0] < size:
        ints[0] += 1
    v_meas = np.zeros(3)
    p_now = np.zeros(3)
    _foaw(hist_t, hist_x, head, ints[0], d, max_n, v_meas, p_now)
    a_v = 1.0 if tau_v <= 0.0 else 1.0 - math.exp(-dt / tau_v)
    vel += a_v * (v_meas - vel)
    for k in range(3):
        ctrl[k] = ctrl[k + 1]
    ctrl[3] = p_now                               # newest control point: FOAW window mean carried to now
    # velocity added to the control points cancels the spline's lag of (2 - u) samples
    smooth[:] = (basis[0] * ctrl[0] + basis[1] * ctrl[1] + basis[2] * ctrl[2] + basis[3] * ctrl[3]
                 + vel * (lead * dt))
    wand += vel * dt                              # Euler integral of the stabilised velocity
    k_pull = 1.0 if tau_pull <= 0.0 else 1.0 - math.exp(-dt / tau_pull)
    wand += k_pull * (smooth - wand)              # pulled back toward the spline so it cannot drift
    last_t[0] = t


@njit(cache=True)
def _one_euro_step(t: float, x: np.ndarray, w: float, xhat: np.ndarray, dxhat: np.ndarray,
                   vel: np.ndarray, last_t: np.ndarray, ints: np.ndarray, min_cutoff: float, beta: float,
                   d_cutoff: float) -> None:
    if ints[0] == 0:
        ints[0] = 1
        xhat[:] = x
        dxhat[:] = 0.0
        vel[:] = 0.0
        last_t[0] = t
        return
    dt = t - last_t[0]
    if dt <= 0.0:
        return
    xe = xhat + w * (x - xhat)
    a_d = _alpha(dt, d_cutoff)
    dxhat[:] = a_d * (xe - xhat) / dt + (1.0 - a_d) * dxhat
    speed = math.sqrt(dxhat[0] ** 2 + dxhat[1] ** 2 + dxhat[2] ** 2)
    a = _alpha(dt, min_cutoff + beta * speed)
    step = a * (xe - xhat)
    xhat += step
    vel[:] = step / dt                            # velocity of the filtered trajectory
    last_t[0] = t


@njit(cache=True)
def _holt_step(t: float, x: np.ndarray, w: float, filt: np.ndarray, trend: np.ndarray, raw_prev: np.ndarray,
               out: np.ndarray, vel: np.ndarray, last_t: np.ndarray, ints: np.ndarray, smoothing: float,
               correction: float, prediction: float, jitter_r: float, max_dev: float) -> None:
    if w < 1.0:                                   # inferred joint: the SDK doubles both radii
        jitter_r *= 2.0
        max_dev *= 2.0
    n = ints[0]
    dt = t - last_t[0]
    if n > 0 and dt <= 0.0:
        return
    prev_f = filt.copy()
    if n == 0:
        filt[:] = x
        trend[:] = 0.0
    elif n == 1:
        filt[:] = 0.5 * (x + raw_prev)
        trend[:] = correction * (filt - prev_f) + (1.0 - correction) * trend
    else:
        diff = x - prev_f
        dist = math.sqrt(diff[0] ** 2 + diff[1] ** 2 + diff[2] ** 2)
        xin = x.copy()
        if dist <= jitter_r:
            xin = x * (dist / jitter_r) + prev_f * (1.0 - dist / jitter_r)
        filt[:] = xin * (1.0 - smoothing) + (prev_f + trend) * smoothing
        trend[:] = correction * (filt - prev_f) + (1.0 - correction) * trend
    pred = filt + trend * prediction
    diff = pred - x
    dist = math.sqrt(diff[0] ** 2 + diff[1] ** 2 + diff[2] ** 2)
    if dist > max_dev:
        pred = pred * (max_dev / dist) + x * (1.0 - max_dev / dist)
    out[:] = pred
    if n > 0:
        vel[:] = trend / dt
    else:
        vel[:] = 0.0
    raw_prev[:] = x
    last_t[0] = t
    ints[0] = n + 1


class BSplineFoawFilter:
    """Kim & Park 2017: online cubic B-spline + FOAW velocity, wand = pulled Euler integral (O(1)/sample)."""

    def __init__(self, params: BSplineFoawParams | None = None) -> None:
        self.params = params or BSplineFoawParams()
        size = self.params.foaw_max_window + 1
        self._hist_t = np.zeros(size)
        self._hist_x = np.zeros((size, 3))
        self._ints = np.zeros(2, np.int64)
        self._ctrl = np.zeros((4, 3))
        self._wand = np.zeros(3)
        self._vel = np.zeros(3)
        self._smooth = np.zeros(3)
        self._last_t = np.zeros(1)
        self._basis = bspline_weights(self.params.spline_u)

    def reset(self) -> None:
        self._ints[:] = 0

    def update(self, t_s: float, position: np.ndarray, weight: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        p = self.params
        _bspline_foaw_step(float(t_s), np.asarray(position, np.float64), float(weight), self._hist_t,
                           self._hist_x, self._ints, self._ctrl, self._wand, self._vel, self._smooth,
                           self._last_t, self._basis, 2.0 - p.spline_u, p.foaw_noise_m, p.foaw_max_window,
                           p.velocity_time_s, p.pull_time_s)
        return self._wand.copy(), self._vel.copy()

    @property
    def smoothed(self) -> np.ndarray:
        """The B-spline point of the newest segment (the smoothed hand trajectory)."""
        return self._smooth.copy()


class OneEuroFilter:
    """One Euro filter on a 3D point; the cutoff adapts to the speed (norm of the filtered derivative)."""

    def __init__(self, params: OneEuroParams | None = None) -> None:
        self.params = params or OneEuroParams()
        self._x = np.zeros(3)
        self._dx = np.zeros(3)
        self._vel = np.zeros(3)
        self._last_t = np.zeros(1)
        self._ints = np.zeros(1, np.int64)

    def reset(self) -> None:
        self._ints[:] = 0

    def update(self, t_s: float, position: np.ndarray, weight: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        p = self.params
        _one_euro_step(float(t_s), np.asarray(position, np.float64), float(weight), self._x, self._dx,
                       self._vel, self._last_t, self._ints, p.min_cutoff_hz, p.beta, p.d_cutoff_hz)
        return self._x.copy(), self._vel.copy()

    @property
    def smoothed(self) -> np.ndarray:
        return self._x.copy()


class HoltFilter:
    """Kinect SDK joint smoothing (Holt double exponential with jitter radius and max-deviation clamp)."""

    def __init__(self, params: HoltParams | None = None) -> None:
        self.params = params or HoltParams()
        self._filt = np.zeros(3)
        self._trend = np.zeros(3)
        self._raw_prev = np.zeros(3)
        self._out = np.zeros(3)
        self._vel = np.zeros(3)
        self._last_t = np.zeros(1)
        self._ints = np.zeros(1, np.int64)

    def reset(self) -> None:
        self._ints[:] = 0

    def update(self, t_s: float, position: np.ndarray, weight: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        p = self.params
        _holt_step(float(t_s), np.asarray(position, np.float64), float(weight), self._filt, self._trend,
                   self._raw_prev, self._out, self._vel, self._last_t, self._ints, p.smoothing,
                   p.correction, p.prediction, p.jitter_radius_m, p.max_deviation_m)
        return self._out.copy(), self._vel.copy()

    @property
    def smoothed(self) -> np.ndarray:
        return self._filt.copy()


class PassThroughFilter:
    """No smoothing: the measurement itself, velocity by backward difference."""

    def __init__(self) -> None:
        self._x = np.zeros(3)
        self._v = np.zeros(3)
        self._t: float | None = None

    def reset(self) -> None:
        self._t = None

    def update(self, t_s: float, position: np.ndarray, weight: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(position, np.float64)
        if self._t is None:
            self._v = np.zeros(3)
        elif t_s > self._t:
            self._v = (x - self._x) / (t_s - self._t)
        else:
            return self._x.copy(), self._v.copy()
        self._x, self._t = x.copy(), float(t_s)
        return self._x.copy(), self._v.copy()

    @property
    def smoothed(self) -> np.ndarray:
        return self._x.copy()


@dataclass(frozen=True)
class GateParams:
    """Outlier stage in front of any filter: a constant-velocity Kalman predictor per camera axis.

    Every sample is tested against the prediction (Mahalanobis distance with σ² = predicted variance + R);
    beyond `reject_at` (trusted) or `suspect_reject_at` (suspect) it is replaced by the prediction and does
    not update the predictor. Suspect samples (INFERRED, or |wrist − elbow| off the learned forearm by more
    than `forearm_tolerance_m`) carry an extra `suspect_sigma_m` (bias) per axis and are fused with the
    prediction (Kalman posterior) instead of passed raw. After `max_rejected` rejections in a row the
    predictor restarts at the measurement. R follows the Kinect depth model (axial a + b·z², lateral ratio).
    """

    enabled: bool = ranged(True, description="Outlier gate (constant-velocity Kalman prediction per camera axis) "
                                             "in front of every filter")
    accel_sigma_mps2: float = ranged(3.5, 0.001, 1e4, "Gate process noise: white-noise acceleration of the hand, "
                                                    "m/s^2")
    axial_sigma_m: float = ranged(0.0015, 1e-5, 1.0, "Gate measurement noise: depth sigma at zero range, m")
    axial_sigma_per_m2: float = ranged(0.0015, 0.0, 1.0, "Gate measurement noise: growth of the depth sigma with "
                                                         "range^2, 1/m")
    lateral_ratio: float = ranged(0.5, 0.001, 10.0, "Gate measurement noise: lateral sigma / axial sigma")
    suspect_sigma_m: float = ranged(0.06, 0.0, 1.0, "Extra sigma per axis of a suspect sample (INFERRED, forearm "
                                                    "off), m")
    reject_at: float = ranged(30.0, 0.01, 1000.0, "Mahalanobis distance beyond which a trusted sample is replaced "
                                                 "by the prediction (teleports only)")
    suspect_reject_at: float = ranged(4.0, 0.01, 1000.0, "Mahalanobis distance beyond which a suspect sample is "
                                                        "replaced by the prediction")
    max_rejected: int = ranged(3, 0, 1000, "Rejections in a row after which the predictor restarts at the "
                                           "measurement")
    forearm_tolerance_m: float = ranged(0.04, 0.0, 1.0, "A TRACKED wrist whose |wrist - elbow| is off the learned "
                                                        "forearm length by more is suspect, m (0 = check off)")

    def __post_init__(self) -> None:
        check_fields(self, "", InputError)


class GateVerdict(IntEnum):
    """What the outlier gate did with one sample."""

    ACCEPTED = 0       # trusted sample passed as is
    FUSED = 1          # suspect sample replaced by the Kalman posterior (fused with the prediction)
    REJECTED = 2       # inconsistent with the prediction: replaced by it
    REACQUIRED = 3     # too many rejections in a row: the predictor restarted at the measurement
    STARTED = 4        # first sample after construction or reset


@njit(cache=True)
def _gate_start(t: float, z: np.ndarray, var0: np.ndarray, state: np.ndarray, cov: np.ndarray,
                last_t: np.ndarray, ints: np.ndarray, out: np.ndarray) -> None:
    ints[0] = 1
    ints[1] = 0
    for a in range(3):
        state[a, 0] = z[a]
        state[a, 1] = 0.0
        cov[a, 0, 0] = var0[a]
        cov[a, 0, 1] = 0.0
        cov[a, 1, 0] = 0.0
        cov[a, 1, 1] = 1.0              # (1 m/s)² a priori on the hand speed
    last_t[0] = t
    out[:] = z


@njit(cache=True)
def _gate_step(t: float, z: np.ndarray, suspect: bool, state: np.ndarray, cov: np.ndarray, last_t: np.ndarray,
               ints: np.ndarray, q_acc: float, sa: float, sb: float, lat: float, extra_var: float,
               reject_at: float, max_rej: int, out: np.ndarray) -> int:
    """One camera-frame sample through the per-axis constant-velocity Kalman gate; cleaned sample → out."""
    sig_ax = sa + sb * z[2] * z[2]
    r = np.empty(3)
    r[0] = (lat * sig_ax) ** 2
    r[1] = r[0]
    r[2] = sig_ax * sig_ax
    if suspect:
        r += extra_var
    if ints[0] == 0:
        _gate_start(t, z, r, state, cov, last_t, ints, out)
        return 4
    dt = t - last_t[0]
    if dt <= 0.0:
        out[:] = z
        return 0
    q = q_acc * q_acc
    pred = np.empty(3)
    s = np.empty(3)
    d2 = 0.0
    for a in range(3):                  # predict: x += v dt, P = F P Fᵀ + Q (piecewise-constant accel)
        p00, p01, p11 = cov[a, 0, 0], cov[a, 0, 1], cov[a, 1, 1]
        cov[a, 0, 0] = p00 + 2.0 * dt * p01 + dt * dt * p11 + q * dt ** 4 / 4.0
        cov[a, 0, 1] = p01 + dt * p11 + q * dt ** 3 / 2.0
        cov[a, 1, 0] = cov[a, 0, 1]
        cov[a, 1, 1] = p11 + q * dt * dt
        state[a, 0] += dt * state[a, 1]
        pred[a] = state[a, 0]
        s[a] = cov[a, 0, 0] + r[a]
        nu = z[a] - pred[a]
        d2 += nu * nu / s[a]
    last_t[0] = t
    if math.sqrt(d2) > reject_at:
        ints[1] += 1
        if ints[1] > max_rej:           # the hand really is there: restart the predictor at the sample
            _gate_start(t, z, r, state, cov, last_t, ints, out)
            return 3
        out[:] = pred
        return 2
    ints[1] = 0
    for a in range(3):                  # Kalman update
        nu = z[a] - pred[a]
        k0 = cov[a, 0, 0] / s[a]
        k1 = cov[a, 0, 1] / s[a]
        state[a, 0] += k0 * nu
        state[a, 1] += k1 * nu
        p00, p01, p11 = cov[a, 0, 0], cov[a, 0, 1], cov[a, 1, 1]
        cov[a, 0, 0] = (1.0 - k0) * p00
        cov[a, 0, 1] = (1.0 - k0) * p01
        cov[a, 1, 0] = cov[a, 0, 1]
        cov[a, 1, 1] = p11 - k1 * p01
    if suspect:
        out[:] = state[:, 0]
        return 1
    out[:] = z
    return 0


class InnovationGate:
    """Rejects samples inconsistent with a constant-velocity prediction, fuses suspect ones (O(1)/sample).

    `update(t_s, position, suspect)` returns (position to filter, GateVerdict): the sample itself, the
    Kalman posterior (suspect samples) or the prediction (rejected).
    """

    def __init__(self, params: GateParams | None = None) -> None:
        self.params = params or GateParams()
        self._state = np.zeros((3, 2))
        self._cov = np.zeros((3, 2, 2))
        self._last_t = np.zeros(1)
        self._ints = np.zeros(2, np.int64)
        self._out = np.zeros(3)

    def reset(self) -> None:
        self._ints[:] = 0

    def update(self, t_s: float, position: np.ndarray, suspect: bool = False) -> tuple[np.ndarray, GateVerdict]:
        p = self.params
        v = _gate_step(float(t_s), np.asarray(position, np.float64), bool(suspect), self._state, self._cov,
                       self._last_t, self._ints, p.accel_sigma_mps2, p.axial_sigma_m, p.axial_sigma_per_m2,
                       p.lateral_ratio, p.suspect_sigma_m ** 2, p.suspect_reject_at if suspect else p.reject_at,
                       p.max_rejected, self._out)
        return self._out.copy(), GateVerdict(v)

    @property
    def velocity(self) -> np.ndarray:
        """The predictor's velocity estimate (camera frame, m/s)."""
        return self._state[:, 1].copy()


class ForearmCheck:
    """Learns the forearm length |wrist − elbow| from consistent samples; flags samples off by > tolerance.

    After RELEARN inconsistent samples in a row (longer than any snap) the length is learned afresh, so a
    lasting change of the tracker's arm model cannot mark every sample suspect.
    """

    WARMUP = 15          # samples averaged before the check starts
    RATE = 0.02          # EMA rate of the learned length afterwards
    RELEARN = 15         # inconsistent samples in a row that restart the learning

    def __init__(self, tolerance_m: float) -> None:
        self.tolerance_m = tolerance_m
        self.length_m = 0.0
        self.count = 0
        self.misses = 0

    def reset(self) -> None:
        self.count = 0
        self.misses = 0

    def consistent(self, wrist: np.ndarray, elbow: np.ndarray) -> bool:
        """True when the length agrees (or is still being learned); pass TRACKED wrist and elbow only."""
        if self.tolerance_m <= 0.0:
            return True
        d = float(np.linalg.norm(np.asarray(wrist, np.float64) - np.asarray(elbow, np.float64)))
        if self.count >= self.WARMUP and abs(d - self.length_m) > self.tolerance_m:
            self.misses += 1
            if self.misses < self.RELEARN:
                return False
            self.count = 0
        self.misses = 0
        self.count += 1
        rate = 1.0 / self.count if self.count <= self.WARMUP else self.RATE
        self.length_m += rate * (d - self.length_m)
        return True


FilterParams = BSplineFoawParams | OneEuroParams | HoltParams | None


def make_filter(method: FilterMethod, params: FilterParams = None) -> PointFilter:
    """Filter instance for `method`; params must be the matching *Params type or None for defaults."""
    expected = {FilterMethod.BSPLINE_FOAW: BSplineFoawParams, FilterMethod.ONE_EURO: OneEuroParams,
                FilterMethod.HOLT: HoltParams, FilterMethod.NONE: type(None)}
    if not isinstance(method, FilterMethod):
        raise InputError(f"method must be a FilterMethod ({', '.join(m.name for m in FilterMethod)}), got {method!r}")
    if params is not None and not isinstance(params, expected[method]):
        raise InputError(f"{method.name} takes {expected[method].__name__}, got {type(params).__name__}")
    if method is FilterMethod.BSPLINE_FOAW:
        return BSplineFoawFilter(params)  # type: ignore[arg-type]
    if method is FilterMethod.ONE_EURO:
        return OneEuroFilter(params)  # type: ignore[arg-type]
    if method is FilterMethod.HOLT:
        return HoltFilter(params)  # type: ignore[arg-type]
    return PassThroughFilter()
