"""Wire-frame tools (two-wand rope loop, single ring), film meshing on the wire, soap-solution control.

A wire is a closed polyline of W points (W even). Its two "tips" are wire points 0 and W/2: the wand tips
of the two-wand tool, two opposite ring points of the single ring. A film's boundary has 2M points,
boundary k = 0..M on the strand from tip 0 to tip W/2 and M+1..2M-1 back, so pinch-off zips k with 2M-k.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
import warnings
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np
from numba import njit
from scipy.spatial import Delaunay, cKDTree

from bubble_ros.core.errors import FilmError
from bubble_ros.core.geometry import voronoi_areas
from bubble_ros.core.model import Control, FilmState, Model, State
from bubble_ros.core.params import Physics, ranged, section
from bubble_ros.core.topology import edges_of, make_model, surface_pieces, vertex_triangle_csr

SETTLE_FRAMES = 100          # rope frames run at rest before the first film is meshed
MESH_COUNT_ITERATIONS = 6    # spacing refinements so a film gets its target particle count (within 3%)
WATER_DENSITY = 1000.0
WATER_UNIT_M3 = 1e-9         # the paper's area weight w_e is read as mm^3 of liquid per particle
# Liquid per particle at the paper's own resolution (a 0.5 m-radius disc of ~24.6k particles, 5.8 mm spacing):
# each particle there covers this area, so w_e = 0.03 mm^3 is a 0.94 um film. Dividing by this fixed
# reference (not by the particle's own area) makes the initial thickness independent of the mesh resolution.
PAPER_PARTICLE_AREA_M2 = 3.2e-5


class ToolKind(Enum):
    """Which wire frame carries the film."""

    TWO_WAND = "two_wand"        # rope loop hung between the two wand tips (top strand + hanging strand)
    SINGLE_RING = "single_ring"  # rigid ring on the right wand


@dataclass(frozen=True)
class ToolParams:
    """Tool, mesh resolution, film material and pinch-off settings (SI units)."""

    kind: ToolKind = ranged(ToolKind.TWO_WAND, description="two_wand (rope loop) or single_ring")
    particles: int = ranged(3000, 50, 400_000, "target film particle count at solution level 1")
    left0: tuple[float, float, float] = ranged((-0.35, 0.0, 1.3), description="left wand tip before the first "
                                                                              "Control, m")
    right0: tuple[float, float, float] = ranged((0.35, 0.0, 1.3), description="right wand tip before the first "
                                                                             "Control, m")
    seat_on_first_control: bool = ranged(True, description="re-mesh the tool at the first control's wand tips")
    wire_points: int = ranged(64, 8, 4096, "wire polyline points (rounded up to even)")
    wire_top_length: float = ranged(0.8, 0.05, 5.0, "two-wand: length of the top strand tip to tip, m")
    rope_substeps: int = ranged(8, 1, 200, "rope Verlet substeps per frame")
    rope_iterations: int = ranged(6, 1, 100, "length-constraint sweeps per rope substep")
    rope_damping: float = ranged(0.02, 0.0, 1.0, "Verlet velocity loss per rope substep")
    ring_radius: float = ranged(0.3, 0.02, 3.0, "single ring radius, m")
    ring_normal0: tuple[float, float, float] = ranged((1.0, 0.0, 0.0), description="single ring's normal before "
                                                                                  "the first Control")
    ring_follow_speed: float = ranged(0.2, 0.0, 50.0, "ring turns towards its motion above this speed, m/s")
    ring_turn_rate: float = ranged(4.0, 0.0, 1000.0, "rate the ring turns towards its motion, 1/s")
    thickness0: float = ranged(1e-6, 1e-8, 1e-4, "initial film thickness, m (when physics.w_e is null)")
    closing_distance: float = ranged(0.15, 0.0, 2.0, "two-wand: tips closer than this pinch the film off, m")
    # (0.15 m: two wrists holding wands cannot meet closer than ~0.1-0.15 m)
    reopen_distance: float = ranged(0.5, 0.0, 5.0, "two-wand: tips farther than this get a new film, m")
    # (the loop must be nearly open: a film meshed on a half-open loop is stretched thin as it opens)
    flick_speed: float = ranged(2.5, 0.05, 100.0, "ring: speed through its own plane that pinches off, m/s")
    ring_pinch_depth: float = ranged(2.0, 0.1, 100.0, "ring: pinch off once the bag is this many radii deep")
    min_film_age: float = ranged(0.5, 0.0, 100.0, "a film must live this long before it can pinch off, s")
    respawn_delay: float = ranged(0.3, 0.0, 100.0, "seconds from pinch-off or burst to the next film")
    solution_per_bubble: float = ranged(0.25, 0.0, 1.0, "solution level used by each bubble")
    min_solution: float = ranged(0.2, 0.0, 1.0, "no new film below this level (tool is dry)")
    # refills (docs/film.md, Soap for the whole day): a dip, the visitor leaving, a trickle; null/0 turns one off
    refill_z: float | None = ranged(None, -100.0, 100.0, "the tool's wands tracked below this height refill, m")
    refill_hold_s: float = ranged(0.0, 0.0, 60.0, "... once held below refill_z this long, s")
    refill_after_absent_s: float | None = ranged(None, 0.0, 86400.0, "both wands untracked this long refill, s")
    refill_rate: float = ranged(0.0, 0.0, 1.0, "solution level per second trickled back in (0 = none)")
    max_bubbles: int = ranged(4, 0, 64, "oldest free bubble is dropped beyond this")
    air_mass: bool = ranged(False, description="entrained air in each particle's inertia (core/inertia.py)")
    air_wavenumber: float = ranged(0.0, 0.0, 1e5, "k of that air, 1/m; 0 = the mesh's shortest wave pi/dx_i")
    # wand input limits (checked_control) and how the wire follows the wands
    workspace_radius: float = ranged(20.0, 1.0, 1e4, "a wand farther than this from the origin is rejected, m")
    max_input_speed: float = ranged(1000.0, 1.0, 1e5, "a wand velocity above this is rejected, m/s")
    max_rope_stretch: float = ranged(0.02, 0.0, 1.0, "two-wand: tips at most wire_top_length x (1 + this) apart, "
                                                     "no rope segment longer than its rest length x (1 + this)")
    max_tip_speed: float = ranged(15.0, 0.1, 1000.0, "wire tips (ring centre) move at most this fast to the wands, "
                                                     "m/s")
    # a tracking jump is caught up at this speed (2 m in ~0.13 s), an ordinary 10 m/s flick is followed exactly
    # the scene's shared constants: H_wire (two-wand hanging depth), g (rope), w_e (initial thickness), floor_z
    physics: Physics = section(Physics, "The scene's physics section (set by load_scene, not a tool key)")


# ------------------------------------------------------------------------------------------ wand input

_VECTOR_FIELDS = (("left", "m", "workspace_radius"), ("right", "m", "workspace_radius"),
                  ("left_velocity", "m/s", "max_input_speed"), ("right_velocity", "m/s", "max_input_speed"))


def _show(value: object) -> str:
    """A short repr for error messages (never raises)."""
    try:
        text = repr(value)
    except Exception:  # noqa: BLE001 - any object may be shown
        text = f"<{type(value).__name__}>"
    return text if len(text) <= 80 else text[:77] + "..."


def _norm3(a: np.ndarray) -> float:
    """Euclidean norm of a finite (3,) vector without overflow (1e300 entries give ~1.7e300, not inf)."""
    return math.hypot(*a.tolist())


def _vector3(where: str, value: object) -> np.ndarray:
    """A new float64 (3,) copy of value, or FilmError naming `where` (wrong type, shape, non-finite)."""
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (3,):
        out = value.copy()                                  # the usual case, no conversion
    else:
        out = _converted3(where, value)
    x, y, z = out.tolist()
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise FilmError(f"{where} must be finite, got {out.tolist()}")
    return out


def _converted3(where: str, value: object) -> np.ndarray:
    def bad() -> FilmError:
        return FilmError(f"{where} must be 3 finite numbers, got {_show(value)}")

    if value is None or isinstance(value, (str, bytes, bytearray)):
        raise bad()
    try:
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            a = np.asarray(value)
            if a.dtype.kind == "O":
                if not all(isinstance(e, numbers.Real) and not isinstance(e, (bool, np.bool_)) for e in a.flat):
                    raise bad()
            elif a.dtype.kind not in "iuf":
                raise bad()
            if a.shape != (3,):
                raise FilmError(f"{where} must be 3 finite numbers (shape (3,)), got shape {a.shape}: "
                                f"{_show(value)}")
            return np.array(a, dtype=np.float64)
    except FilmError:
        raise
    except Exception:  # noqa: BLE001 - whatever the input, the caller gets a FilmError
        raise bad() from None


def _positive_limit(params: object, name: str) -> float:
    try:
        value = float(getattr(params, name))
    except Exception:  # noqa: BLE001
        raise FilmError(f"tool.{name} must be a positive number, got {_show(params)}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise FilmError(f"tool.{name} = {value!r} must be a positive finite number")
    return value


def _bounded(where: str, a: np.ndarray, unit: str, params: object, name: str) -> np.ndarray:
    """a unchanged, or FilmError if its norm exceeds tool.<name>."""
    limit = _positive_limit(params, name)
    size = _norm3(a)
    if size > limit:
        what = "from the world origin" if unit == "m" else "fast"
        raise FilmError(f"{where} = {np.array2string(a, precision=4)} is {size:.4g} {unit} {what}, above "
                        f"tool.{name} = {limit:g} {unit}")
    return a


def checked_control(control: Control, params: ToolParams) -> Control:
    """A new Control of float64 (3,) arrays and bool flags, or FilmError naming the bad field.

    Every field is checked, tracked or not: 3 finite numbers each, positions at most tool.workspace_radius
    from the world origin, velocities at most tool.max_input_speed. Nothing is mutated; any input (None,
    strings, wrong lengths, NaN, inf, 1e300, arrays of any dtype or shape) raises only FilmError.
    """
    values: dict[str, Any] = {}
    for name, unit, limit in _VECTOR_FIELDS:
        try:
            raw = getattr(control, name)
        except Exception:  # noqa: BLE001
            raise FilmError(f"control must be a Control with field {name!r}, got {_show(control)}") from None
        values[name] = _bounded(f"control.{name}", _vector3(f"control.{name}", raw), unit, params, limit)
    for name in ("left_tracked", "right_tracked"):
        try:
            raw = getattr(control, name)
        except Exception:  # noqa: BLE001
            raise FilmError(f"control must be a Control with field {name!r}, got {_show(control)}") from None
        if not isinstance(raw, (bool, np.bool_)):
            raise FilmError(f"control.{name} must be true or false, got {_show(raw)}")
        values[name] = bool(raw)
    return dataclasses.replace(control, **values) if isinstance(control, Control) else Control(**values)


def _frame_dt(dt: object) -> float:
    try:
        if isinstance(dt, (str, bytes, bool, np.bool_)):
            raise TypeError
        value = float(dt)  # type: ignore[arg-type]  # any non-number raises and is reported below
    except Exception:  # noqa: BLE001
        raise FilmError(f"wire update dt must be a positive number of seconds, got {_show(dt)}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise FilmError(f"wire update dt = {value!r} must be a positive finite number of seconds")
    return value


def _start_point(params: ToolParams, name: str) -> np.ndarray:
    """tool.left0 / tool.right0 as a checked float64 (3,) point inside the workspace."""
    where = f"tool.{name}"
    return _bounded(where, _vector3(where, getattr(params, name)), "m", params, "workspace_radius")


def _toward(p: np.ndarray, target: np.ndarray, step: float) -> np.ndarray:
    """The point at most `step` from p on the way to target (the projection of target on that ball)."""
    d = target - p
    dist = float(np.sqrt(d @ d))
    return target.copy() if dist <= step else p + d * (step / dist)


def _clamp_span(a: np.ndarray, b: np.ndarray, span: float) -> tuple[np.ndarray, np.ndarray]:
    """a, b moved symmetrically towards their midpoint until at most `span` apart."""
    d = b - a
    dist = float(np.sqrt(d @ d))
    if dist <= span:
        return a.copy(), b.copy()
    mid, half = 0.5 * (a + b), (0.5 * span / dist) * d
    return mid - half, mid + half


def _follow_pair(a: np.ndarray, b: np.ndarray, ta: np.ndarray, tb: np.ndarray, span: float,
                 step: float) -> tuple[np.ndarray, np.ndarray]:
    """New tips from tips a, b (at most span apart) towards targets ta, tb.

    The targets are clamped to the span about their midpoint; each tip moves at most `step`. When one tip
    lags (a tracking jump) the two moves could end farther apart than the span: alternating projections on
    the span and on the two step balls fix that. If they do not converge, the better (by _pair_gap) of a
    common back-off along the straight path from (a, b) -- within the span, so the whole path is -- and
    _split_move, which always gains on the targets (a back-off from tips at the span can be 0: stuck).
    """
    ta, tb = _clamp_span(ta, tb, span)
    a1, b1 = _toward(a, ta, step), _toward(b, tb, step)
    tol = span * (1.0 + 1e-12)
    for _ in range(16):
        d = b1 - a1
        if float(np.sqrt(d @ d)) <= tol:
            return a1, b1
        a1, b1 = _clamp_span(a1, b1, span)
        a1, b1 = _toward(a, a1, step), _toward(b, b1, step)
    p, q = b - a, (b1 - b) - (a1 - a)
    pp, pq, qq = float(p @ p), float(p @ q), float(q @ q)
    disc = pq * pq - qq * (pp - span * span)
    mu = 0.0 if (qq <= 0.0 or pp >= span * span) else min(1.0, max(0.0, (-pq + np.sqrt(max(disc, 0.0))) / qq))
    backed = (a + mu * (a1 - a), b + mu * (b1 - b))
    split = _split_move(a, b, ta, tb, step)
    return backed if _pair_gap(*backed, ta, tb) <= _pair_gap(*split, ta, tb) else split


def _split_move(a: np.ndarray, b: np.ndarray, ta: np.ndarray, tb: np.ndarray,
                step: float) -> tuple[np.ndarray, np.ndarray]:
    """Tips whose midpoint moves at most step/2 and difference at most step towards the targets': each tip
    moves at most step, and the difference stays between two differences within the span."""
    m, d = 0.5 * (a + b), b - a
    m1, d1 = _toward(m, 0.5 * (ta + tb), 0.5 * step), _toward(d, tb - ta, step)
    return m1 - 0.5 * d1, m1 + 0.5 * d1


def _pair_gap(a: np.ndarray, b: np.ndarray, ta: np.ndarray, tb: np.ndarray) -> float:
    """|midpoint - target midpoint| + |difference - target difference| / 2 (each _split_move shrinks it)."""
    return _norm3(0.5 * ((a + b) - (ta + tb))) + 0.5 * _norm3((b - a) - (tb - ta))


# ----------------------------------------------------------------------------------------------- wires

LIMIT_ROUNDS = 32        # follow-the-leader rounds per strand and rope substep before the straight-chord blend,
LIMIT_WORK = 2048        # ... fewer on long ropes: at most this many strand points x rounds (at least 4 rounds)
LIMIT_SLACK = 1e-9       # a segment may exceed its limit by this fraction (rounding)


@njit(cache=True, inline="always")
def _pull_within(x, i, anchor, limit):  # pragma: no cover - numba
    """Move point i toward point `anchor` until they are at most `limit` apart."""
    d0 = x[i, 0] - x[anchor, 0]
    d1 = x[i, 1] - x[anchor, 1]
    d2 = x[i, 2] - x[anchor, 2]
    length = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    if length > limit:
        f = limit / length
        x[i, 0] = x[anchor, 0] + f * d0
        x[i, 1] = x[anchor, 1] + f * d1
        x[i, 2] = x[anchor, 2] + f * d2


@njit(cache=True)
def _limit_strand(x, limit, start, m, rounds, slack):
    """Hold the segments of the strand of points (start + j) % n, j = 0..m (both ends pinned) within limit.

    Does nothing while every segment s is within limit[s] x (1 + slack). Otherwise alternating
    follow-the-leader passes: forward from the first pin each point is pulled to within its segment's limit
    of the previous one (only if farther), then backward from the second pin. If `rounds` of these leave a
    segment too long (a strand pulled nearly straight), the strand is blended towards the straight chord
    between its pins (points spaced in proportion to the limits, so every segment is within its limit when
    the pins are at most sum(limit) apart) just far enough. Returns 0 (within), 1 (passes) or 2 (blend).
    """
    n = x.shape[0]
    for r in range(rounds + 1):
        ok = True
        for j in range(m):
            i = (start + j) % n
            k = (start + j + 1) % n
            d0 = x[k, 0] - x[i, 0]
            d1 = x[k, 1] - x[i, 1]
            d2 = x[k, 2] - x[i, 2]
            if d0 * d0 + d1 * d1 + d2 * d2 > (limit[i] * (1.0 + slack)) ** 2:
                ok = False
                break
        if ok:
            return 0 if r == 0 else 1
        if r == rounds:
            break
        for j in range(1, m):                      # forward: point j follows point j-1 over segment j-1
            p = (start + j - 1) % n
            _pull_within(x, (start + j) % n, p, limit[p])
        for j in range(m - 1, 0, -1):              # backward: point j follows point j+1 over segment j
            i = (start + j) % n
            _pull_within(x, i, (start + j + 1) % n, limit[i])
    # straight chord s_j = A + (sum of limits before j / sum of limits) (B - A): blend x towards it by the
    # smallest lam in [0, 1] that brings every segment within its limit (each segment's bound is convex in lam)
    a = (start) % n
    b = (start + m) % n
    total = 0.0
    for j in range(m):
        total += limit[(start + j) % n]
    ch0 = (x[b, 0] - x[a, 0]) / total
    ch1 = (x[b, 1] - x[a, 1]) / total
    ch2 = (x[b, 2] - x[a, 2]) / total
    lam = 0.0
    for j in range(m):
        i = (start + j) % n
        k = (start + j + 1) % n
        d0 = x[k, 0] - x[i, 0]
        d1 = x[k, 1] - x[i, 1]
        d2 = x[k, 2] - x[i, 2]
        c2 = (limit[i] * (1.0 - 1e-12)) ** 2
        dd = d0 * d0 + d1 * d1 + d2 * d2
        if dd <= c2:
            continue
        e0 = limit[i] * ch0 - d0
        e1 = limit[i] * ch1 - d1
        e2 = limit[i] * ch2 - d2
        ee = e0 * e0 + e1 * e1 + e2 * e2
        de = d0 * e0 + d1 * e1 + d2 * e2
        disc = de * de - ee * (dd - c2)
        root = 1.0 if (ee <= 0.0 or disc < 0.0) else (-de - np.sqrt(disc)) / ee
        lam = max(lam, min(1.0, max(0.0, root)))
    cum = 0.0
    for j in range(1, m):
        cum += limit[(start + j - 1) % n]
        i = (start + j) % n
        x[i, 0] += lam * (x[a, 0] + cum * ch0 - x[i, 0])
        x[i, 1] += lam * (x[a, 1] + cum * ch1 - x[i, 1])
        x[i, 2] += lam * (x[a, 2] + cum * ch2 - x[i, 2])
    return 2


@njit(cache=True)
def _rope_substep(x, x_prev, rest, limit, pin_b, pa, pb, g, h, damping, iterations, rounds, slack, max_step):
    """One Verlet substep of a closed rope with points 0 and pin_b pinned, length projection sweeps, then
    the stretch limit (segment s at most limit[s]) on both strands. A free point's Verlet velocity is
    capped at max_step/h (the air's drag on a wet rope: it cannot whip faster than the tips move)."""
    n = x.shape[0]
    for i in range(n):
        if i == 0 or i == pin_b:
            continue
        d0 = (x[i, 0] - x_prev[i, 0]) * (1.0 - damping) + g[0] * h * h
        d1 = (x[i, 1] - x_prev[i, 1]) * (1.0 - damping) + g[1] * h * h
        d2 = (x[i, 2] - x_prev[i, 2]) * (1.0 - damping) + g[2] * h * h
        step = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        scale = max_step / step if step > max_step else 1.0
        x_prev[i, 0] = x[i, 0]
        x_prev[i, 1] = x[i, 1]
        x_prev[i, 2] = x[i, 2]
        x[i, 0] += scale * d0
        x[i, 1] += scale * d1
        x[i, 2] += scale * d2
    for c in range(3):
        x_prev[0, c] = pa[c]
        x_prev[pin_b, c] = pb[c]
        x[0, c] = pa[c]
        x[pin_b, c] = pb[c]
    for _ in range(iterations):
        for s in range(n):
            i = s
            j = s + 1 if s + 1 < n else 0
            wi = 0.0 if (i == 0 or i == pin_b) else 1.0
            wj = 0.0 if (j == 0 or j == pin_b) else 1.0
            if wi + wj == 0.0:
                continue
            d0 = x[j, 0] - x[i, 0]
            d1 = x[j, 1] - x[i, 1]
            d2 = x[j, 2] - x[i, 2]
            length = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            if length <= 1e-12:
                continue
            corr = (length - rest[s]) / length / (wi + wj)
            x[i, 0] += wi * corr * d0
            x[i, 1] += wi * corr * d1
            x[i, 2] += wi * corr * d2
            x[j, 0] -= wj * corr * d0
            x[j, 1] -= wj * corr * d1
            x[j, 2] -= wj * corr * d2
    top = _limit_strand(x, limit, 0, pin_b, rounds, slack)
    bottom = _limit_strand(x, limit, pin_b, n - pin_b, rounds, slack)
    return max(top, bottom)


def _parabola(a: np.ndarray, b: np.ndarray, sag: float, k: int) -> np.ndarray:
    """k+1 points from a to b hanging `sag` metres below the chord at its middle (parabolic)."""
    t = np.linspace(0.0, 1.0, k + 1)[:, None]
    return a + t * (b - a) + (4.0 * sag * t * (1.0 - t)) * np.array([0.0, 0.0, -1.0])


def _resample(p: np.ndarray, k: int) -> np.ndarray:
    """k+1 points at equal arc length along polyline p (ends kept)."""
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    s = np.linspace(0.0, cum[-1], k + 1)
    return np.stack([np.interp(s, cum, p[:, c]) for c in range(3)], axis=1)


def _polyline_length(p: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def _sag_for_length(a: np.ndarray, b: np.ndarray, length: float, k: int) -> float:
    """Sag of the parabola from a to b whose polyline length is `length` (0 if the chord is longer)."""
    if np.linalg.norm(b - a) >= length:
        return 0.0
    lo, hi = 0.0, length
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _polyline_length(_parabola(a, b, mid, k)) < length else (lo, mid)
    return 0.5 * (lo + hi)


class Rope:
    """Two-wand wire: a closed rope, points 0 and W/2 pinned to the left and right wand tips, fixed segment lengths.

    The tips follow the wands at most tool.max_tip_speed and at most `max_span` = wire_top_length x
    (1 + max_rope_stretch) apart; no segment gets longer than its rest length x (1 + max_rope_stretch).
    `left_velocity` / `right_velocity` (`tip_velocity()`) are the tips' velocities over the last frame and
    `point_velocity` (W,3) every wire point's (the hanging strand can whip faster than the tips).
    """

    def __init__(self, params: ToolParams) -> None:
        w = params.wire_points + params.wire_points % 2
        self.params = params
        self.half = w // 2
        self.max_span = float(params.wire_top_length) * (1.0 + float(params.max_rope_stretch))
        left, right = _clamp_span(_start_point(params, "left0"), _start_point(params, "right0"), self.max_span)
        span = np.array([params.wire_top_length, 0.0, 0.0])
        bottom_len = _polyline_length(_parabola(np.zeros(3), span, params.physics.h_wire, self.half))
        self.g = np.array(params.physics.g, dtype=np.float64)
        self.rest = np.concatenate([np.full(self.half, params.wire_top_length / self.half),
                                    np.full(self.half, bottom_len / self.half)])
        self.limit = self.rest * (1.0 + float(params.max_rope_stretch))
        self.limit_rounds = int(min(LIMIT_ROUNDS, max(4, LIMIT_WORK // self.half)))
        fine = 8 * self.half
        top = _resample(_parabola(left, right, _sag_for_length(left, right, params.wire_top_length, fine), fine),
                        self.half)
        bottom = _resample(_parabola(right, left, _sag_for_length(right, left, bottom_len, fine), fine), self.half)
        self.points = np.ascontiguousarray(np.concatenate([top, bottom[1:-1]]))
        self.prev = self.points.copy()
        self.left, self.right = left, right
        self.left_velocity, self.right_velocity = np.zeros(3), np.zeros(3)
        self.point_velocity = np.zeros_like(self.points)
        rest_control = Control(left=left, right=right)
        for _ in range(SETTLE_FRAMES):
            self.update(rest_control, 0.02)
        self.prev[:] = self.points
        self.left_velocity, self.right_velocity = np.zeros(3), np.zeros(3)
        self.point_velocity = np.zeros_like(self.points)

    def update(self, control: Control, dt: float) -> None:
        """Advance the rope one frame, its tips moving linearly towards the tracked wand positions.

        The control is checked first (checked_control); on a FilmError nothing changes. An untracked wand's
        tip holds. The tip targets are clamped to `max_span` about their midpoint and each tip moves at most
        tool.max_tip_speed x dt, so a tracking jump is caught up over a few frames instead of yanking the rope.
        """
        ctl = checked_control(control, self.params)
        dt = _frame_dt(dt)
        p = self.params
        target_left = ctl.left if ctl.left_tracked else self.left
        target_right = ctl.right if ctl.right_tracked else self.right
        left, right = _follow_pair(self.left, self.right, target_left, target_right, self.max_span,
                                   float(p.max_tip_speed) * dt)
        points, prev = self.points.copy(), self.prev.copy()
        n = p.rope_substeps
        h = dt / n
        for s in range(1, n + 1):
            t = s / n
            _rope_substep(points, prev, self.rest, self.limit, self.half, (1 - t) * self.left + t * left,
                          (1 - t) * self.right + t * right, self.g, h, p.rope_damping, p.rope_iterations,
                          self.limit_rounds, LIMIT_SLACK, float(p.max_tip_speed) * h)
        if not (np.all(np.isfinite(points)) and np.all(np.isfinite(prev))):
            raise FilmError("the rope became non-finite; its state is left as it was")
        self.point_velocity = (points - self.points) / dt
        self.points[:] = points
        self.prev[:] = prev
        self.left_velocity, self.right_velocity = (left - self.left) / dt, (right - self.right) / dt
        self.left, self.right = left, right

    def tip_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        """Velocities (m/s) of the left and right tips over the last frame (at most tool.max_tip_speed)."""
        return self.left_velocity.copy(), self.right_velocity.copy()

    def tip_distance(self) -> float:
        return float(np.linalg.norm(self.right - self.left))


class Ring:
    """Single-wand wire: a rigid ring of fixed radius centred on the right wand tip, turned towards its motion.

    The centre follows the wand at most tool.max_tip_speed. `velocity` is the centre's velocity this frame:
    the wand's reported velocity (its magnitude capped at max_tip_speed) while the ring is on the wand, the
    catch-up velocity while it is still catching up on a tracking jump, zero while untracked.
    `point_velocity` (W,3) is every ring point's velocity over the last frame (the turning included).
    """

    def __init__(self, params: ToolParams) -> None:
        w = params.wire_points + params.wire_points % 2
        self.params = params
        self.half = w // 2
        self.theta = 2.0 * np.pi * np.arange(w) / w
        self.center = _start_point(params, "right0")
        self.normal = _unit(np.array(params.ring_normal0, float), "tool.ring_normal0")
        self.e1 = _perpendicular(self.normal)
        self.velocity = np.zeros(3)
        self.points = self._points()
        self.point_velocity = np.zeros_like(self.points)

    def _points(self, center: np.ndarray | None = None, normal: np.ndarray | None = None,
                e1: np.ndarray | None = None) -> np.ndarray:
        center = self.center if center is None else center
        normal = self.normal if normal is None else normal
        e1 = self.e1 if e1 is None else e1
        e2 = np.cross(normal, e1)
        r = self.params.ring_radius
        return np.ascontiguousarray(center + r * (np.cos(self.theta)[:, None] * e1
                                                  + np.sin(self.theta)[:, None] * e2))

    def update(self, control: Control, dt: float) -> None:
        """Move the ring towards the right wand; above ring_follow_speed its normal eases towards the motion.

        The control is checked first (checked_control); on a FilmError nothing changes.
        """
        ctl = checked_control(control, self.params)
        dt = _frame_dt(dt)
        vmax = float(self.params.max_tip_speed)
        center, velocity = self.center, np.zeros(3)
        if ctl.right_tracked:
            center = _toward(self.center, ctl.right, vmax * dt)
            if np.array_equal(center, ctl.right):
                velocity = ctl.right_velocity
                speed = _norm3(velocity)
                if speed > vmax:
                    velocity = velocity * (vmax / speed)
            else:
                velocity = (center - self.center) / dt
        normal = self.normal
        speed = float(np.linalg.norm(velocity))
        if speed > max(self.params.ring_follow_speed, 1e-9):
            target = velocity / speed
            if np.dot(target, normal) < 0.0:
                target = -target
            a = 1.0 - np.exp(-self.params.ring_turn_rate * dt)
            normal = _unit(normal + a * (target - normal), "ring normal")
        e1 = self.e1 - np.dot(self.e1, normal) * normal
        e1 = _unit(e1, "ring frame") if np.linalg.norm(e1) > 1e-6 else _perpendicular(normal)
        points = self._points(center, normal, e1)
        if not np.all(np.isfinite(points)):
            raise FilmError("the ring became non-finite; its state is left as it was")
        self.point_velocity = (points - self.points) / dt
        self.center, self.velocity, self.normal, self.e1 = center.copy(), velocity.copy(), normal, e1
        self.points = points

    def tip_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        """Velocity (m/s) of the ring centre this frame, for both tips (the ring's turning not included)."""
        return self.velocity.copy(), self.velocity.copy()

    def through_plane_speed(self) -> float:
        return abs(float(np.dot(self.velocity, self.normal)))


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if not np.isfinite(n) or n < 1e-12:
        raise FilmError(f"{what} must be a non-zero finite vector, got {v.tolist()}")
    return v / n


def _perpendicular(n: np.ndarray) -> np.ndarray:
    a = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    return _unit(np.cross(n, a), "perpendicular")


def make_wire(params: ToolParams) -> Rope | Ring:
    """The wire frame of the tool kind."""
    return Rope(params) if params.kind is ToolKind.TWO_WAND else Ring(params)


# -------------------------------------------------------------------------------------- film meshing

def boundary_parameters(wire: np.ndarray, m: int) -> np.ndarray:
    """2M wire parameters u in [0,1): M+1 at equal arc length on strand 0→W/2, M-1 on strand W/2→W."""
    w = wire.shape[0]
    half = w // 2
    closed = np.concatenate([wire, wire[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    out = []
    for lo, count, first in ((0, m + 1, 0), (half, m + 1, 1)):
        cum = np.concatenate([[0.0], np.cumsum(seg[lo:lo + half])])
        targets = np.linspace(0.0, cum[-1], count)
        idx = np.interp(targets, cum, np.arange(half + 1, dtype=float)) + lo
        out.append(idx[first:count - first] if first else idx)
    return np.concatenate(out) / w


def slerp_on_loop(wire: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Points at wire parameters u: slerp of the directions about the loop centroid, radii lerped."""
    wire = np.ascontiguousarray(wire, dtype=np.float64)
    u = np.ascontiguousarray(u, dtype=np.float64).reshape(-1)
    if wire.ndim != 2 or wire.shape[1] != 3 or (wire.shape[0] == 0 and u.shape[0]):
        raise FilmError(f"slerp_on_loop: the wire must be a non-empty (W, 3) polyline, got {wire.shape}")
    out = np.empty((u.shape[0], 3))
    if u.shape[0]:
        _slerp_on_loop(wire, u, out)
    return out


@njit(cache=True)
def _slerp_on_loop(wire, u, out):  # pragma: no cover - numba
    """slerp_on_loop per point, in the operation order of its former numpy form (same bits): centroid c as the
    row sum / W; a, b the segment ends about c; directions slerped by ω = acos(â·b̂), radii lerped; a
    straight lerp where sin ω < 1e-6 or an end sits on c."""
    w = wire.shape[0]
    c0 = wire[0, 0]
    c1 = wire[0, 1]
    c2 = wire[0, 2]
    for k in range(1, w):
        c0 += wire[k, 0]
        c1 += wire[k, 1]
        c2 += wire[k, 2]
    c0 /= w
    c1 /= w
    c2 /= w
    for q in range(u.shape[0]):
        s = (u[q] % 1.0) * w
        i = min(int(math.floor(s)), w - 1)
        t = s - i
        j = (i + 1) % w
        a0 = wire[i, 0] - c0
        a1 = wire[i, 1] - c1
        a2 = wire[i, 2] - c2
        b0 = wire[j, 0] - c0
        b1 = wire[j, 1] - c1
        b2 = wire[j, 2] - c2
        ra = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        rb = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
        ok = ra > 1e-12 and rb > 1e-12
        da = ra if ok else 1.0
        db = rb if ok else 1.0
        ua0 = a0 / da
        ua1 = a1 / da
        ua2 = a2 / da
        ub0 = b0 / db
        ub1 = b1 / db
        ub2 = b2 / db
        omega = math.acos(min(max(ua0 * ub0 + ua1 * ub1 + ua2 * ub2, -1.0), 1.0))
        sin_o = math.sin(omega)
        if sin_o < 1e-6 or not ok:
            out[q, 0] = c0 + (1.0 - t) * a0 + t * b0
            out[q, 1] = c1 + (1.0 - t) * a1 + t * b1
            out[q, 2] = c2 + (1.0 - t) * a2 + t * b2
        else:
            wa = math.sin((1.0 - t) * omega)
            wb = math.sin(t * omega)
            r = (1.0 - t) * ra + t * rb
            out[q, 0] = c0 + (wa * ua0 + wb * ub0) / sin_o * r
            out[q, 1] = c1 + (wa * ua1 + wb * ub1) / sin_o * r
            out[q, 2] = c2 + (wa * ua2 + wb * ub2) / sin_o * r


@njit(cache=True)
def _inside_and_distance(p: np.ndarray, poly: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """Crossing-number inside test of 2D points in a closed polygon, and distance to it (inf beyond reach).

    Edges are binned into horizontal slabs of height >= reach, so each point only visits nearby edges.
    """
    n = p.shape[0]
    m = poly.shape[0]
    ymin = poly[:, 1].min()
    ymax = poly[:, 1].max()
    n_slab = max(1, min(4 * m, int((ymax - ymin) / max(reach, 1e-12)) + 1))
    hs = (ymax - ymin) / n_slab + 1e-12
    counts = np.zeros(n_slab + 1, np.int64)
    for e in range(m):
        a = poly[e, 1]
        b = poly[(e + 1) % m, 1]
        lo = int((min(a, b) - ymin) / hs)
        hi = min(int((max(a, b) - ymin) / hs), n_slab - 1)
        for k in range(lo, hi + 1):
            counts[k + 1] += 1
    ptr = np.cumsum(counts)
    fill = ptr[:-1].copy()
    slab_edge = np.zeros(ptr[-1], np.int64)
    for e in range(m):
        a = poly[e, 1]
        b = poly[(e + 1) % m, 1]
        lo = int((min(a, b) - ymin) / hs)
        hi = min(int((max(a, b) - ymin) / hs), n_slab - 1)
        for k in range(lo, hi + 1):
            slab_edge[fill[k]] = e
            fill[k] += 1
    inside = np.zeros(n, np.bool_)
    dist = np.full(n, np.inf)
    for q in range(n):
        px, py = p[q, 0], p[q, 1]
        if py < ymin - reach or py > ymax + reach:
            continue
        k0 = max(int((py - reach - ymin) / hs), 0)
        k1 = min(int((py + reach - ymin) / hs), n_slab - 1)
        kc = int((py - ymin) / hs)
        best = np.inf
        c = False
        for k in range(k0, k1 + 1):
            for s in range(ptr[k], ptr[k + 1]):
                e = slab_edge[s]
                ax, ay = poly[e, 0], poly[e, 1]
                bx, by = poly[(e + 1) % m, 0], poly[(e + 1) % m, 1]
                # an edge spanning several slabs is listed in each: count its crossing in one slab only
                if k == kc and (ay > py) != (by > py):
                    if px < ax + (py - ay) * (bx - ax) / (by - ay):
                        c = not c
                dx, dy = bx - ax, by - ay
                ll = dx * dx + dy * dy
                tt = 0.0 if ll == 0.0 else min(max(((px - ax) * dx + (py - ay) * dy) / ll, 0.0), 1.0)
                ex, ey = ax + tt * dx - px, ay + tt * dy - py
                d2 = ex * ex + ey * ey
                if d2 < best:
                    best = d2
        inside[q] = c if 0 <= kc < n_slab else False
        dist[q] = np.sqrt(best)
    return inside, dist


@dataclass
class FilmMesh:
    """A film triangulated on a wire: vertices 0..2M-1 are the boundary (in wire order), the rest interior."""

    x: np.ndarray              # (N,3) float64
    triangles: np.ndarray      # (T,3) int32, oriented along the loop's plane normal
    boundary_wire: np.ndarray  # (2M,) wire parameter of boundary vertex k
    spacing: float             # target edge length, m

    @property
    def n_boundary(self) -> int:
        return int(self.boundary_wire.shape[0])


def loop_plane(wire: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Centroid, (2,3) in-plane axes (loop counter-clockwise) and projected area of a wire loop."""
    c = wire.mean(axis=0)
    _, _, vt = np.linalg.svd(wire - c)
    axes = vt[:2].copy()
    p = (wire - c) @ axes.T
    area = 0.5 * float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))
    if area < 0.0:
        axes[1] = -axes[1]
    return c, axes, abs(area)


def _film_points(wire: np.ndarray, c: np.ndarray, axes: np.ndarray, perimeter: float, spacing: float):
    """Boundary parameters, boundary points (3D and in-plane 2D) and interior lattice points for a spacing."""
    m = max(3, int(round(0.5 * perimeter / spacing)))
    u = boundary_parameters(wire, m)
    bx = slerp_on_loop(wire, u)
    b2 = (bx - c) @ axes.T
    lo, hi = b2.min(axis=0), b2.max(axis=0)
    dy = spacing * np.sqrt(3.0) / 2.0
    rows = np.arange(lo[1] + 0.5 * dy, hi[1], dy)
    cols = np.arange(lo[0], hi[0] + spacing, spacing)
    gx = cols[None, :] + 0.5 * spacing * (np.arange(rows.shape[0]) % 2)[:, None]
    lat = np.stack([gx.ravel(), np.repeat(rows, cols.shape[0])], axis=1)
    inside, dist = _inside_and_distance(np.ascontiguousarray(lat), np.ascontiguousarray(b2), spacing)
    return u, bx, b2, lat[inside & (dist > 0.55 * spacing)]


def film_mesh(wire: np.ndarray, n_target: int) -> FilmMesh:
    """Mesh a film of about n_target particles on a wire loop (slerp boundary, hex lattice, Delaunay, lift)."""
    if n_target < 12:
        raise FilmError(f"film particle count {n_target} is outside the allowed range [12, inf)")
    c, axes, area = loop_plane(wire)
    closed = np.concatenate([wire, wire[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    perimeter = float(seg.sum())
    if not np.isfinite(area) or area < 1e-4 * perimeter ** 2:
        raise FilmError(f"wire loop is too flat for a film (area {area:.3g} m^2, perimeter {perimeter:.3g} m)")
    # first guess n = (2/sqrt3) A q^2 + 0.42 P q (q = 1/spacing), then rescale until the count is right
    qa, qb = 2.0 * area / np.sqrt(3.0), 0.42 * perimeter
    spacing = 2.0 * qa / (-qb + np.sqrt(qb * qb + 4.0 * qa * n_target))
    for _ in range(MESH_COUNT_ITERATIONS):
        u, bx, b2, lat = _film_points(wire, c, axes, perimeter, spacing)
        ratio = (b2.shape[0] + lat.shape[0]) / n_target
        if abs(ratio - 1.0) < 0.03:
            break
        spacing *= np.sqrt(ratio)

    p2 = np.concatenate([b2, lat])
    tri = Delaunay(p2).simplices.astype(np.int64)
    e1, e2 = p2[tri[:, 1]] - p2[tri[:, 0]], p2[tri[:, 2]] - p2[tri[:, 0]]
    signed = 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    tri[signed < 0] = tri[signed < 0][:, [0, 2, 1]]
    centroid_in, _ = _inside_and_distance(np.ascontiguousarray(p2[tri].mean(axis=1)), np.ascontiguousarray(b2), spacing)
    tri = tri[centroid_in & (np.abs(signed) > 1e-9 * spacing * spacing)]

    nb = b2.shape[0]
    used = np.bincount(tri.ravel(), minlength=p2.shape[0]) > 0
    used[:nb] = True
    new_index = np.cumsum(used) - 1
    tri = new_index[tri]
    lat = lat[used[nb:]]
    pieces = surface_pieces(nb + lat.shape[0], tri)
    if pieces.shape[0] > 1:   # a crack could never cross to the other pieces: the film would burst only in part
        raise FilmError(f"wire loop is tangled or pinched: its film would fall apart into {pieces.shape[0]} pieces of "
                        f"{', '.join(str(int(k)) for k in pieces[:4])} particles")
    normal = np.cross(axes[0], axes[1])
    xi = c + lat @ axes + _boundary_interpolation(b2, (bx - c) @ normal, lat)[:, None] * normal
    return FilmMesh(np.ascontiguousarray(np.concatenate([bx, xi])), np.ascontiguousarray(tri, np.int32), u, spacing)


LOCATE_CANDIDATES = 8   # simplices (nearest by centroid) tried per query point before the exhaustive search
LOCATE_EPS = 100.0 * np.finfo(np.float64).eps   # barycentric tolerance, as scipy find_simplex's default


def _locate(tri: Delaunay, query: np.ndarray) -> np.ndarray:
    """find_simplex: each point tests the LOCATE_CANDIDATES simplices with the nearest centroids, the rest test
    every simplex. scipy's directed walk took 6-16 s on a deformed wire's near-cocircular boundary points (the
    simulator froze at every new film) and the exhaustive search alone ~1.4 s on fig11b's 25k points."""
    k = min(LOCATE_CANDIDATES, tri.simplices.shape[0])
    _, cand = cKDTree(tri.points[tri.simplices].mean(axis=1)).query(query, k=k)
    cand = cand.reshape(query.shape[0], k)
    t = tri.transform[cand]                                           # (Q, k, 3, 2)
    bary = np.einsum("qkij,qkj->qki", t[:, :, :2, :], query[:, None, :] - t[:, :, 2, :])
    w = np.concatenate([bary, 1.0 - bary.sum(axis=2, keepdims=True)], axis=2)
    inside = np.all(w >= -LOCATE_EPS, axis=2)
    found = inside.any(axis=1)
    simplex = np.where(found, cand[np.arange(query.shape[0]), np.argmax(inside, axis=1)], -1)
    if not found.all():
        simplex[~found] = tri.find_simplex(query[~found], bruteforce=True)
    return simplex


def _boundary_interpolation(points: np.ndarray, values: np.ndarray, query: np.ndarray) -> np.ndarray:
    """Piecewise-linear interpolation of boundary values at 2D query points (0 outside their hull)."""
    if query.shape[0] == 0:
        return np.zeros(0)
    tri = Delaunay(points)
    simplex = _locate(tri, query)
    inside = simplex >= 0
    out = np.zeros(query.shape[0])
    t = tri.transform[simplex[inside]]
    bary = np.einsum("nij,nj->ni", t[:, :2, :], query[inside] - t[:, 2, :])
    w = np.column_stack([bary, 1.0 - bary.sum(axis=1)])
    out[inside] = np.einsum("ni,ni->n", w, values[tri.simplices[simplex[inside]]])
    return out


@dataclass
class FilmArrays:
    """Everything a new attached film adds to Model/State (local vertex indices)."""

    x: np.ndarray
    triangles: np.ndarray
    spring_i: np.ndarray
    spring_j: np.ndarray
    rest_length: np.ndarray
    mass: np.ndarray
    inv_mass: np.ndarray
    water: np.ndarray
    boundary: np.ndarray
    boundary_wire: np.ndarray


def initial_thickness(params: ToolParams) -> float:
    """Initial film thickness e0 (m), independent of the mesh resolution.

    With the paper's area weight w_e (mm^3 of liquid per particle at the paper's resolution),
    e0 = w_e * 1 mm^3 / PAPER_PARTICLE_AREA_M2 (w_e 0.02 / 0.03 / 0.05 -> 0.63 / 0.94 / 1.56 um);
    with physics.w_e null, `thickness0`.
    """
    w_e = params.physics.w_e
    if w_e is None:
        return float(params.thickness0)
    return float(w_e) * WATER_UNIT_M3 / PAPER_PARTICLE_AREA_M2


def film_arrays(wire: np.ndarray, params: ToolParams, level: float) -> FilmArrays:
    """Film at solution level in (0,1]: particles = level x params.particles, rest lengths x sqrt(level).

    Each particle carries a fixed share of solution, so the rest area scales with the particle count:
    a film from less solution is pre-stretched on the same wire, stretches less and so stays rounder and smaller.
    """
    if not (0.0 < level <= 1.0):
        raise FilmError(f"solution level {level!r} is outside the allowed range (0, 1]")
    mesh = film_mesh(wire, max(12, int(round(params.particles * level))))
    n = mesh.x.shape[0]
    si, sj = edges_of(mesh.triangles)
    rest = np.linalg.norm(mesh.x[sj] - mesh.x[si], axis=1) * np.sqrt(level)
    vt_ptr, vt_tri = vertex_triangle_csr(n, mesh.triangles)
    area = voronoi_areas(mesh.x, mesh.triangles, vt_ptr, vt_tri)
    area = np.maximum(area, 1e-3 * float(area.mean()))
    # liquid_i = e0 x rest area of particle i (level x its meshed area, the rest lengths being sqrt(level) x):
    # a film from less solution starts stretched, level x e0 thick, with the same liquid per particle
    water = initial_thickness(params) * level * area
    mass = WATER_DENSITY * water
    inv_mass = 1.0 / mass
    nb = mesh.n_boundary
    inv_mass[:nb] = 0.0
    return FilmArrays(mesh.x, mesh.triangles, si, sj, rest, mass, inv_mass, water,
                      np.arange(nb, dtype=np.int32), mesh.boundary_wire)


def build_film_model(wire: np.ndarray, params: ToolParams, level: float = 1.0,
                     generation: int = 0) -> tuple[Model, State]:
    """Model and State of a single attached film meshed on `wire`."""
    f = film_arrays(wire, params, level)
    n = f.x.shape[0]
    model = make_model(generation, f.triangles, f.spring_i, f.spring_j, f.rest_length, f.mass, f.inv_mass,
                       f.boundary, f.boundary_wire, np.zeros(n, np.int32), 1)
    state = State(x=f.x.copy(), v=np.zeros((n, 3)), water=f.water.copy(),
                  thickness=np.full(n, initial_thickness(params)),
                  air=np.zeros((n, 3)), alive=np.ones(n, bool), film_state=np.array([FilmState.ATTACHED], np.uint8),
                  film_age=np.zeros(1), film_volume0=np.zeros(1))
    return model, state


# ---------------------------------------------------------------------------------- solution control

class RefillCause(Enum):
    """Why the solution was refilled."""

    DIP = "dip"          # the tool's wands held below refill_z for refill_hold_s
    ABSENT = "absent"    # both wands untracked for refill_after_absent_s (the visitor left)


HOLD_SLACK_S = 1e-9      # frame sums of dt reach a hold time despite rounding


@dataclass
class SolutionControl:
    """Remaining soap solution in [0,1] (paper sec. 7): each bubble uses some; below a minimum no new film.

    Refilled as a performer does it: the tool's wands (two-wand: both, ring: the right) tracked below
    `refill_z` for `refill_hold_s` (a dip), both wands untracked for `refill_after_absent_s` (the visitor
    left), and a trickle of `refill_rate` level per second. Plain fields, so a shallow copy checkpoints it.
    """

    level: float = 1.0
    per_bubble: float = 0.25
    minimum: float = 0.2
    refill_z: float | None = None
    refill_hold_s: float = 0.0
    refill_after_absent_s: float | None = None
    refill_rate: float = 0.0
    two_wands: bool = True
    dipped_s: float = 0.0        # how long the tool's wands have been held below refill_z
    absent_s: float = 0.0        # how long both wands have been untracked
    dip_done: bool = False       # this dip has refilled (one refill per dip)
    absence_done: bool = False   # this absence has refilled
    refills: int = 0

    @classmethod
    def for_tool(cls, params: ToolParams) -> SolutionControl:
        """A full solution with the tool's usage, minimum and refill settings."""
        return cls(1.0, float(params.solution_per_bubble), float(params.min_solution), params.refill_z,
                   float(params.refill_hold_s), params.refill_after_absent_s, float(params.refill_rate),
                   params.kind is ToolKind.TWO_WAND)

    def use_for_bubble(self) -> None:
        self.level = max(0.0, self.level - self.per_bubble)

    def can_make_film(self) -> bool:
        return self.level >= max(self.minimum, 1e-6)

    def update(self, control: Control, dt: float) -> RefillCause | None:
        """One frame of dt seconds with a checked control: trickle, then the dip and absence rules.

        Returns the cause when the level was refilled to 1 from below (counted in `refills`), else None.
        """
        if self.refill_rate > 0.0:
            self.level = min(1.0, self.level + self.refill_rate * dt)
        cause = None
        if self._dipped(control):
            self.dipped_s += dt
            if not self.dip_done and self.dipped_s >= self.refill_hold_s - HOLD_SLACK_S:
                self.dip_done = True
                cause = RefillCause.DIP
        else:
            self.dipped_s, self.dip_done = 0.0, False
        if not (control.left_tracked or control.right_tracked):
            self.absent_s += dt
            if (self.refill_after_absent_s is not None and not self.absence_done
                    and self.absent_s >= self.refill_after_absent_s - HOLD_SLACK_S):
                self.absence_done = True
                cause = RefillCause.ABSENT if cause is None else cause
        else:
            self.absent_s, self.absence_done = 0.0, False
        if cause is None or self.level >= 1.0:
            return None
        self.level = 1.0
        self.refills += 1
        return cause

    def _dipped(self, control: Control) -> bool:
        """The tool's wands are all tracked and below refill_z."""
        if self.refill_z is None:
            return False
        wands = ((control.left, control.left_tracked), (control.right, control.right_tracked)) if self.two_wands \
            else ((control.right, control.right_tracked),)
        return all(tracked and float(p[2]) < self.refill_z for p, tracked in wands)
