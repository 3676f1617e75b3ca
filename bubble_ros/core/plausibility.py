"""Physical plausibility of a film frame: speeds and stretches no wand, air or gravity can cause.

A film moves about as fast as the air and the wands that push it; tension waves and a snapping rim
add a few m/s. A frame whose particles exceed `speed_factor × (fastest recent wand speed) + speed_margin`,
stretch an edge beyond `max_stretch` × its rest length, or hold a non-finite number is implausible:
Simulation redoes it with smaller steps and, if that fails too, bursts the film (counted either way).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from bubble_ros.core.params import ranged


@dataclass(frozen=True)
class GuardParams:
    """Limits of a plausible frame and how a violation is handled."""

    enabled: bool = True
    speed_factor: float = ranged(5.0, 1.0, 1e3)      # × the fastest wand speed of the last `window_s`
    speed_margin: float = ranged(10.0, 0.0, 1e3)     # m/s: gravity, tension waves, a snapping rim
    max_stretch: float = ranged(100.0, 1.5, 1e6)     # edge / rest length (a film stretches a lot before it thins out)
    window_s: float = ranged(0.5, 0.0, 10.0)         # s of wand-speed history the speed limit uses
    redo_factor: int = ranged(4, 2, 64)              # a redone frame takes this many times more substeps


@dataclass(frozen=True)
class FrameCheck:
    """What one frame reached: fastest free particle (m/s), largest edge stretch, all finite."""

    max_speed: float
    max_stretch: float
    finite: bool

    def plausible(self, params: GuardParams, speed_limit: float) -> bool:
        return self.finite and self.max_speed <= speed_limit and self.max_stretch <= params.max_stretch


CHECK_CHUNK = 1024      # particles per chunk of the parallel frame check (fixed: results do not depend on threads)


@njit(cache=True, inline="always")
def _worse(current: float, value: float) -> float:
    """The running maximum, a non-finite value turning it into inf for good."""
    if value > current or not math.isfinite(value):
        return value if math.isfinite(value) else math.inf
    return current


@njit(cache=True, parallel=True)
def frame_extremes(x, v, inv_mass, alive, ring_ptr, ring_nbr, ring_rest):  # pragma: no cover - numba
    """(max |v| of free live particles, max |x_j − x_i| / rest over live edges, all x and v finite).

    Each edge is measured once, from its lower-index end (the one-ring lists both directions with the same
    rest length, topology.ring_csr). Fixed chunks of particles run in parallel; maxima and the finite flag
    combine exactly, so the result is the same for any thread count."""
    n = x.shape[0]
    n_chunks = (n + CHECK_CHUNK - 1) // CHECK_CHUNK
    vmax_c = np.zeros(n_chunks)
    smax_c = np.zeros(n_chunks)
    finite_c = np.ones(n_chunks, dtype=np.bool_)
    for c in prange(n_chunks):
        finite = True
        vmax = 0.0
        smax = 0.0
        for i in range(c * CHECK_CHUNK, min(n, (c + 1) * CHECK_CHUNK)):
            for d in range(3):
                if not (math.isfinite(x[i, d]) and math.isfinite(v[i, d])):
                    finite = False
            if not alive[i]:
                continue
            if inv_mass[i] > 0.0:
                vmax = _worse(vmax, math.sqrt(v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1] + v[i, 2] * v[i, 2]))
            for p in range(ring_ptr[i], ring_ptr[i + 1]):
                j = ring_nbr[p]
                if j < i or not alive[j] or ring_rest[p] <= 0.0:
                    continue
                dx = x[j, 0] - x[i, 0]
                dy = x[j, 1] - x[i, 1]
                dz = x[j, 2] - x[i, 2]
                smax = _worse(smax, math.sqrt(dx * dx + dy * dy + dz * dz) / ring_rest[p])
        vmax_c[c] = vmax
        smax_c[c] = smax
        finite_c[c] = finite
    finite = True
    vmax = 0.0
    smax = 0.0
    for c in range(n_chunks):
        finite = finite and finite_c[c]
        vmax = _worse(vmax, vmax_c[c])
        smax = _worse(smax, smax_c[c])
    return vmax, smax, finite


def check_frame(x: np.ndarray, v: np.ndarray, inv_mass: np.ndarray, alive: np.ndarray, ring_ptr: np.ndarray,
                ring_nbr: np.ndarray, ring_rest: np.ndarray) -> FrameCheck:
    """The extremes of one frame's film state."""
    vmax, smax, finite = frame_extremes(x, v, inv_mass, alive, ring_ptr, ring_nbr, ring_rest)
    return FrameCheck(float(vmax), float(smax), bool(finite))


class WandSpeedHistory:
    """Fastest wand speed over a trailing window of frames (the speed limit's reference)."""

    def __init__(self, window_s: float, frame_dt: float) -> None:
        self._speeds = np.zeros(max(1, int(math.ceil(window_s / frame_dt)) + 1))
        self._k = 0

    def push(self, speed: float) -> float:
        """Record this frame's fastest wand speed; return the window's maximum."""
        self._speeds[self._k % self._speeds.shape[0]] = speed
        self._k += 1
        return float(self._speeds.max())
