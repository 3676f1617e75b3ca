"""Wire-frame tools (two-wand rope loop, single ring), film meshing on the wire, soap-solution control.

A wire is a closed polyline of W points (W even). Its two "tips" are wire points 0 and W/2: the wand tips
of the two-wand tool, two opposite ring points of the single ring. A film's boundary has 2M points,
boundary k = 0..M on the strand from tip 0 to tip W/2 and M+1..2M-1 back, so pinch-off zips k with 2M-k.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np
from numba import njit
from scipy.spatial import Delaunay

from bubble_ros.core.errors import FilmError
from bubble_ros.core.geometry import voronoi_areas
from bubble_ros.core.model import Control, FilmState, Model, State
from bubble_ros.core.params import ranged
from bubble_ros.core.topology import edges_of, make_model, vertex_triangle_csr

GRAVITY = np.array([0.0, 0.0, -9.81])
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

    kind: ToolKind = ToolKind.TWO_WAND
    particles: int = ranged(3000, 50, 400_000)            # target film particle count at solution level 1
    left0: tuple[float, float, float] = (-0.35, 0.0, 1.3)   # wand tips before the first Control, m
    right0: tuple[float, float, float] = (0.35, 0.0, 1.3)
    seat_on_first_control: bool = True                    # re-mesh the tool at the first control's wand tips
    wire_points: int = ranged(64, 8, 4096)                # wire polyline points (rounded up to even)
    wire_top_length: float = ranged(0.8, 0.05, 5.0)       # two-wand: length of the top strand tip to tip, m
    wire_height: float = ranged(0.6, 0.02, 5.0)           # two-wand: H_wire, hanging depth of the bottom strand, m
    rope_substeps: int = ranged(8, 1, 200)                # rope Verlet substeps per frame
    rope_iterations: int = ranged(6, 1, 100)              # length-constraint sweeps per rope substep
    rope_damping: float = ranged(0.02, 0.0, 1.0)          # Verlet velocity loss per rope substep
    ring_radius: float = ranged(0.3, 0.02, 3.0)           # single ring radius, m
    ring_normal0: tuple[float, float, float] = (1.0, 0.0, 0.0)
    ring_follow_speed: float = ranged(0.2, 0.0, 50.0)     # ring turns towards its motion above this speed, m/s
    ring_turn_rate: float = ranged(4.0, 0.0, 1000.0)      # 1/s
    thickness0: float = ranged(1e-6, 1e-8, 1e-4)          # initial film thickness, m (when w_e is null)
    w_e: float | None = None                              # paper area weight [0.02, 0.05]: initial_thickness()
    closing_distance: float = ranged(0.15, 0.0, 2.0)      # two-wand: tips closer than this pinch the film off, m
    # (0.15 m: two wrists holding wands cannot meet closer than ~0.1-0.15 m)
    reopen_distance: float = ranged(0.5, 0.0, 5.0)        # two-wand: tips farther than this get a new film, m
    # (the loop must be nearly open: a film meshed on a half-open loop is stretched thin as it opens)
    flick_speed: float = ranged(2.5, 0.05, 100.0)         # ring: speed through its own plane that pinches off, m/s
    ring_pinch_depth: float = ranged(2.0, 0.1, 100.0)     # ring: pinch off once the bag is this many radii deep
    min_film_age: float = ranged(0.5, 0.0, 100.0)         # a film must live this long before it can pinch off, s
    respawn_delay: float = ranged(0.3, 0.0, 100.0)        # seconds from pinch-off or burst to the next film
    solution_per_bubble: float = ranged(0.25, 0.0, 1.0)   # solution level used by each bubble
    min_solution: float = ranged(0.2, 0.0, 1.0)           # no new film below this level (tool is dry)
    refill_z: float | None = None                         # both tips below this height refill the solution, m
    max_bubbles: int = ranged(4, 0, 64)                   # oldest free bubble is dropped beyond this
    floor_z: float = ranged(0.0, -100.0, 100.0)           # a bubble touching this height is removed, m
    air_mass: bool = False                                # add the entrained air to each particle's inertia (core/inertia.py)
    air_wavenumber: float = ranged(0.0, 0.0, 1e5)         # k of that air, 1/m; 0 = the mesh's shortest wave pi/dx_i


# ----------------------------------------------------------------------------------------------- wires

@njit(cache=True)
def _rope_substep(x, x_prev, rest, pin_b, pa, pb, g, h, damping, iterations):
    """One Verlet substep of a closed rope with points 0 and pin_b pinned, then length projection sweeps."""
    n = x.shape[0]
    for i in range(n):
        if i == 0 or i == pin_b:
            continue
        for c in range(3):
            xi = x[i, c]
            x[i, c] = xi + (xi - x_prev[i, c]) * (1.0 - damping) + g[c] * h * h
            x_prev[i, c] = xi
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
    """Two-wand wire: a closed rope, points 0 and W/2 pinned to the left and right wand tips, fixed segment lengths."""

    def __init__(self, params: ToolParams) -> None:
        w = params.wire_points + params.wire_points % 2
        self.params = params
        self.half = w // 2
        left, right = np.array(params.left0, float), np.array(params.right0, float)
        span = np.array([params.wire_top_length, 0.0, 0.0])
        bottom_len = _polyline_length(_parabola(np.zeros(3), span, params.wire_height, self.half))
        self.rest = np.concatenate([np.full(self.half, params.wire_top_length / self.half),
                                    np.full(self.half, bottom_len / self.half)])
        fine = 8 * self.half
        top = _resample(_parabola(left, right, _sag_for_length(left, right, params.wire_top_length, fine), fine),
                        self.half)
        bottom = _resample(_parabola(right, left, _sag_for_length(right, left, bottom_len, fine), fine), self.half)
        self.points = np.ascontiguousarray(np.concatenate([top, bottom[1:-1]]))
        self.prev = self.points.copy()
        self.left, self.right = left, right
        rest_control = Control(left=left, right=right)
        for _ in range(SETTLE_FRAMES):
            self.update(rest_control, 0.02)
        self.prev[:] = self.points

    def update(self, control: Control, dt: float) -> None:
        """Advance the rope one frame, its tips moving linearly to the tracked wand positions."""
        left = np.asarray(control.left, float) if control.left_tracked else self.left
        right = np.asarray(control.right, float) if control.right_tracked else self.right
        n = self.params.rope_substeps
        h = dt / n
        for s in range(1, n + 1):
            t = s / n
            _rope_substep(self.points, self.prev, self.rest, self.half, (1 - t) * self.left + t * left,
                          (1 - t) * self.right + t * right, GRAVITY, h, self.params.rope_damping,
                          self.params.rope_iterations)
        self.left, self.right = left.copy(), right.copy()

    def tip_distance(self) -> float:
        return float(np.linalg.norm(self.right - self.left))


class Ring:
    """Single-wand wire: a rigid ring of fixed radius centred on the right wand tip, turned towards its motion."""

    def __init__(self, params: ToolParams) -> None:
        w = params.wire_points + params.wire_points % 2
        self.params = params
        self.half = w // 2
        self.theta = 2.0 * np.pi * np.arange(w) / w
        self.center = np.array(params.right0, float)
        self.normal = _unit(np.array(params.ring_normal0, float), "tool.ring_normal0")
        self.e1 = _perpendicular(self.normal)
        self.velocity = np.zeros(3)
        self.points = self._points()

    def _points(self) -> np.ndarray:
        e2 = np.cross(self.normal, self.e1)
        r = self.params.ring_radius
        return np.ascontiguousarray(self.center + r * (np.cos(self.theta)[:, None] * self.e1
                                                       + np.sin(self.theta)[:, None] * e2))

    def update(self, control: Control, dt: float) -> None:
        """Move the ring to the right wand; above ring_follow_speed its normal eases towards the motion."""
        if control.right_tracked:
            self.center = np.asarray(control.right, float).copy()
            self.velocity = np.asarray(control.right_velocity, float).copy()
        else:
            self.velocity = np.zeros(3)
        speed = float(np.linalg.norm(self.velocity))
        if speed > max(self.params.ring_follow_speed, 1e-9):
            target = self.velocity / speed
            if np.dot(target, self.normal) < 0.0:
                target = -target
            a = 1.0 - np.exp(-self.params.ring_turn_rate * dt)
            self.normal = _unit(self.normal + a * (target - self.normal), "ring normal")
        e1 = self.e1 - np.dot(self.e1, self.normal) * self.normal
        self.e1 = _unit(e1, "ring frame") if np.linalg.norm(e1) > 1e-6 else _perpendicular(self.normal)
        self.points = self._points()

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
    w = wire.shape[0]
    c = wire.mean(axis=0)
    s = np.mod(u, 1.0) * w
    i = np.minimum(np.floor(s).astype(np.int64), w - 1)
    t = (s - i)[:, None]
    a, b = wire[i] - c, wire[(i + 1) % w] - c
    ra, rb = np.linalg.norm(a, axis=1, keepdims=True), np.linalg.norm(b, axis=1, keepdims=True)
    ok = (ra[:, 0] > 1e-12) & (rb[:, 0] > 1e-12)
    ua, ub = a / np.where(ok[:, None], ra, 1.0), b / np.where(ok[:, None], rb, 1.0)
    omega = np.arccos(np.clip(np.sum(ua * ub, axis=1, keepdims=True), -1.0, 1.0))
    sin_o = np.sin(omega)
    small = (sin_o[:, 0] < 1e-6) | ~ok
    sin_safe = np.where(small[:, None], 1.0, sin_o)
    direction = (np.sin((1.0 - t) * omega) * ua + np.sin(t * omega) * ub) / sin_safe
    slerped = c + direction * ((1.0 - t) * ra + t * rb)
    return np.where(small[:, None], c + (1.0 - t) * a + t * b, slerped)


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
    normal = np.cross(axes[0], axes[1])
    xi = c + lat @ axes + _boundary_interpolation(b2, (bx - c) @ normal, lat)[:, None] * normal
    return FilmMesh(np.ascontiguousarray(np.concatenate([bx, xi])), np.ascontiguousarray(tri, np.int32), u, spacing)


def _boundary_interpolation(points: np.ndarray, values: np.ndarray, query: np.ndarray) -> np.ndarray:
    """Piecewise-linear interpolation of boundary values at 2D query points (0 outside their hull)."""
    if query.shape[0] == 0:
        return np.zeros(0)
    tri = Delaunay(points)
    simplex = tri.find_simplex(query)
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
    with w_e null, `thickness0`.
    """
    if params.w_e is None:
        return float(params.thickness0)
    return float(params.w_e) * WATER_UNIT_M3 / PAPER_PARTICLE_AREA_M2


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

@dataclass
class SolutionControl:
    """Remaining soap solution in [0,1] (paper sec. 7): each bubble uses some; below a minimum no new film."""

    level: float = 1.0
    per_bubble: float = 0.25
    minimum: float = 0.2
    refill_z: float | None = None

    def use_for_bubble(self) -> None:
        self.level = max(0.0, self.level - self.per_bubble)

    def can_make_film(self) -> bool:
        return self.level >= max(self.minimum, 1e-6)

    def maybe_refill(self, control: Control) -> None:
        """Dipping both wand tips below refill_z refills the solution."""
        if self.refill_z is not None and control.left[2] < self.refill_z and control.right[2] < self.refill_z:
            self.level = 1.0
