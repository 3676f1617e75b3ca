"""Closed-form test cases of the film: meshes, Model/State builders and the closed forms they are checked against.

One source for the builders the closed-form tests (tests/test_core_closed_forms.py, test_core_stability.py,
test_core_burst_front.py, test_core_drainage.py) and `bench_accuracy` use: flat discs, grids, icospheres,
the catenoid's cylinder between two rings, Taylor–Culick fronts, and the formulas of
../shared/physics-references.md (membrane f01 in vacuum and air-loaded, Young–Laplace, catenoid neck and
collapse, Taylor–Culick, Mysels drainage). Plain numpy/scipy on top of the core; no ROS.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.interpolate import LinearNDInterpolator
from scipy.optimize import brentq
from scipy.spatial import Delaunay

from bubble_ros.core.effects.base import EffectBase
from bubble_ros.core.errors import FilmError
from bubble_ros.core.model import Control, FilmState, Model, State
from bubble_ros.core.params import Physics

RHO_WATER = 1000.0            # kg/m³
RHO_AIR = 1.2                 # kg/m³ (as core.inertia.AIR_DENSITY)
GAMMA = 0.03                  # N/m per surface; film tension 2γ
J01 = 2.4048                  # first zero of J0
CATENOID_X0 = 1.19968         # x0 tanh x0 = 1
CATENOID_COLLAPSE = 2.0 * CATENOID_X0 / math.cosh(CATENOID_X0)   # h/R = 1.32549: no catenoid beyond
GRAVITY = abs(Physics().g[2])   # m/s², the simulator's physics.g


# ------------------------------------------------------------------------------------------ closed forms
def membrane_f01(radius: float, thickness: float, gamma: float = GAMMA, air_wavenumber: float | None = None) -> float:
    """f01 = j01/(2πa) √(2γ/σ), σ = ρe (vacuum) or ρe + 2ρ_air/k (air-loaded, k the wavenumber), Hz."""
    sigma = RHO_WATER * thickness
    if air_wavenumber is not None:
        sigma += 2.0 * RHO_AIR / air_wavenumber
    return J01 / (2.0 * math.pi * radius) * math.sqrt(2.0 * gamma / sigma)


def catenoid_neck_ratio(h_over_r: float) -> float:
    """Neck radius a / ring radius R of the stable catenoid, R = a cosh(h/2a); FilmError beyond collapse."""
    if not 0.0 < h_over_r < CATENOID_COLLAPSE:
        raise FilmError(f"h/R = {h_over_r!r}: a catenoid exists only for 0 < h/R < {CATENOID_COLLAPSE:.5f}")
    # h/R = 2x/cosh x with x = h/(2a); the stable branch is x < x0
    x = brentq(lambda s: 2.0 * s / math.cosh(s) - h_over_r, 1e-12, CATENOID_X0)
    return h_over_r / (2.0 * x)


def taylor_culick(gamma: float, thickness: float) -> float:
    """Rim speed V = √(2γ/(ρe)), m/s."""
    return math.sqrt(2.0 * gamma / (RHO_WATER * thickness))


def mysels_thickness(z: np.ndarray, t: float, viscosity: float = 1e-3) -> np.ndarray:
    """Mysels drainage h(z, t) = √(μ z/(ρ g t)), z from the top, m."""
    return np.sqrt(viscosity * np.maximum(z, 1e-12) / (RHO_WATER * GRAVITY * t))


def measured_hz(z: np.ndarray, t: np.ndarray, hysteresis: float = 0.25) -> float:
    """Frequency from upward zero crossings (linearly interpolated) of a sampled signal; a crossing counts only
    after the signal went below −hysteresis·max|z| (noise riding on the mode adds no crossings); nan with < 3."""
    z = np.asarray(z, float)
    t = np.asarray(t, float)
    band = hysteresis * float(np.abs(z).max(initial=0.0))
    crossings = []
    armed = False
    for i in range(z.shape[0] - 1):
        armed = armed or z[i] < -band
        if armed and z[i] < 0.0 <= z[i + 1]:
            crossings.append(t[i] - z[i] * (t[i + 1] - t[i]) / (z[i + 1] - z[i]))
            armed = False
    if len(crossings) < 3:
        return math.nan
    return float((len(crossings) - 1) / (crossings[-1] - crossings[0]))


# ------------------------------------------------------------------------------------------ meshes
def barycentric_areas(x: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """A third of each incident triangle's area per vertex (independent of core.geometry's Voronoi areas)."""
    a = 0.5 * np.linalg.norm(np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]]), axis=1)
    out = np.zeros(x.shape[0])
    np.add.at(out, tri.ravel(), np.repeat(a / 3.0, 3))
    return out


def disc_points(radius: float, rings: int) -> np.ndarray:
    """Concentric rings with 6k points on ring k (hexagon-like spacing radius/rings), rim last ring."""
    pts = [np.zeros(2)]
    for k in range(1, rings + 1):
        phase = 0.5 * (k % 2) * np.pi / (3 * k)
        t = np.arange(6 * k) * 2.0 * np.pi / (6 * k) + phase
        pts.extend(np.stack([np.cos(t), np.sin(t)], -1) * radius * k / rings)
    return np.asarray(np.vstack(pts), dtype=np.float64)


def delaunay_film(points2d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flat film in z=0 triangulated by Delaunay, counter-clockwise triangles."""
    tri = Delaunay(points2d).simplices.astype(np.int32)
    p = points2d
    cross = ((p[tri[:, 1], 0] - p[tri[:, 0], 0]) * (p[tri[:, 2], 1] - p[tri[:, 0], 1])
             - (p[tri[:, 1], 1] - p[tri[:, 0], 1]) * (p[tri[:, 2], 0] - p[tri[:, 0], 0]))
    tri[cross < 0] = tri[cross < 0][:, [0, 2, 1]]
    x = np.zeros((p.shape[0], 3))
    x[:, :2] = p
    return x, tri


def disc_film(radius: float = 0.05, rings: int = 8) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flat disc (x, triangles, rim vertex indices)."""
    x, tri = delaunay_film(disc_points(radius, rings))
    rim = np.nonzero(np.hypot(x[:, 0], x[:, 1]) > radius * (1 - 1e-9))[0].astype(np.int32)
    return x, tri, rim


def grid(nx: int, ny: int, dx: float, plane: str = "xy") -> tuple[np.ndarray, np.ndarray]:
    """Structured grid of nx × ny vertices (row-major, j rows) split into triangles along one diagonal."""
    columns, rows = np.meshgrid(np.arange(nx), np.arange(ny))
    i, j = columns.ravel(), rows.ravel()
    corners: list[list[int]] = []
    for b in range(ny - 1):
        for a in range(nx - 1):
            v = b * nx + a
            corners.append([v, v + 1, v + nx + 1])
            corners.append([v, v + nx + 1, v + nx])
    tri = np.array(corners, dtype=np.int32)
    if plane == "xy":
        x = np.column_stack([i * dx, j * dx, np.zeros(len(i))])
    else:  # vertical film in the xz-plane, row 0 at the top (z = 0), rows going down
        x = np.column_stack([i * dx, np.zeros(len(i)), -j * dx])
    return x.astype(np.float64), tri


def icosphere(subdivisions: int = 2, radius: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Icosphere with outward-oriented triangles."""
    t = (1 + 5 ** 0.5) / 2
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
                  [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], dtype=float)
    f = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6],
         [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
         [8, 6, 7], [9, 8, 1]]
    verts = list(v / np.linalg.norm(v, axis=1, keepdims=True))
    cache: dict[tuple[int, int], int] = {}  # edge -> its midpoint vertex, in the current subdivision

    def mid(a: int, b: int) -> int:
        key = (min(a, b), max(a, b))
        if key not in cache:
            m = verts[a] + verts[b]
            verts.append(m / np.linalg.norm(m))
            cache[key] = len(verts) - 1
        return cache[key]

    for _ in range(subdivisions):
        cache.clear()
        nf = []
        for a, b, c in f:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            nf += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        f = nf
    x = np.array(verts) * radius
    tri = np.array(f, dtype=np.int32)
    n = np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]])
    flip = np.einsum("ij,ij->i", n, x[tri].mean(1)) < 0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    return x, tri


def cylinder_film(radius: float, height: float, around: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Open cylinder between rings at z = ±height/2: `around` vertices per row, rows staggered by half a step
    (near-equilateral triangles), an odd row count so the middle row sits at z = 0; outward triangles.
    Returns (x, triangles, ring vertex indices, middle row index)."""
    if around < 6 or not (radius > 0.0 and height > 0.0):
        raise FilmError(f"cylinder_film: around = {around} must be >= 6, radius and height > 0")
    step = 2.0 * math.pi * radius / around
    rows = max(3, int(round(height / (step * math.sqrt(3.0) / 2.0))) + 1)
    rows += 1 - rows % 2
    z = np.linspace(-height / 2.0, height / 2.0, rows)
    theta = 2.0 * math.pi * np.arange(around) / around
    x = np.concatenate([np.column_stack([radius * np.cos(theta + (k % 2) * math.pi / around),
                                         radius * np.sin(theta + (k % 2) * math.pi / around),
                                         np.full(around, z[k])]) for k in range(rows)])
    tri = []
    for k in range(rows - 1):
        for j in range(around):
            a, b = k * around + j, k * around + (j + 1) % around
            c, d = (k + 1) * around + j, (k + 1) * around + (j + 1) % around
            tri += [[a, b, c], [c, b, d]] if k % 2 == 0 else [[a, d, c], [a, b, d]]
    t = np.array(tri, dtype=np.int32)
    n = np.cross(x[t[:, 1]] - x[t[:, 0]], x[t[:, 2]] - x[t[:, 0]])
    radial = x[t].mean(axis=1) * np.array([1.0, 1.0, 0.0])
    flip = np.einsum("ij,ij->i", n, radial) < 0
    t[flip] = t[flip][:, [0, 2, 1]]
    rings = np.concatenate([np.arange(around), np.arange((rows - 1) * around, rows * around)]).astype(np.int32)
    return x, t, rings, rows // 2


# ------------------------------------------------------------------------------------------ Model / State
def _csr(x: np.ndarray, tri: np.ndarray) -> dict[str, Any]:
    """Springs (edges), CSR one-ring and vertex→triangle CSR of a triangle mesh."""
    n = x.shape[0]
    e = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    e = np.unique(np.sort(e, axis=1), axis=0)
    src = np.concatenate([e[:, 0], e[:, 1]])
    dst = np.concatenate([e[:, 1], e[:, 0]])
    spring = np.concatenate([np.arange(len(e)), np.arange(len(e))])
    order = np.lexsort((dst, src))
    src, dst, spring = src[order], dst[order], spring[order]
    ring_ptr = np.zeros(n + 1, dtype=np.int32)
    ring_ptr[1:] = np.cumsum(np.bincount(src, minlength=n))
    rest = np.linalg.norm(x[e[:, 1]] - x[e[:, 0]], axis=1)
    vt_vertex = tri.ravel()
    vt_order = np.argsort(vt_vertex, kind="stable")
    vt_ptr = np.zeros(n + 1, dtype=np.int32)
    vt_ptr[1:] = np.cumsum(np.bincount(vt_vertex, minlength=n))
    return dict(triangles=np.ascontiguousarray(tri, dtype=np.int32), spring_i=e[:, 0].astype(np.int32),
                spring_j=e[:, 1].astype(np.int32), rest_length=rest, ring_ptr=ring_ptr,
                ring_nbr=dst.astype(np.int32), ring_rest=rest[spring], ring_spring=spring.astype(np.int32),
                vt_ptr=vt_ptr, vt_tri=(vt_order // 3).astype(np.int32))


def make_model(x: np.ndarray, tri: np.ndarray, kinematic: np.ndarray, thickness: float = 1e-6,
               water: np.ndarray | None = None) -> Model:
    """Model for one film: edges as springs, CSR rings, mass = rho * water (default rho e A)."""
    n = x.shape[0]
    if water is None:
        water = thickness * barycentric_areas(x, tri)
    mass = RHO_WATER * water
    inv_mass = 1.0 / mass
    inv_mass[kinematic] = 0.0
    return Model(generation=0, **_csr(x, tri), mass=mass, inv_mass=inv_mass,
                 boundary=np.asarray(kinematic, dtype=np.int32), boundary_wire=np.zeros(len(kinematic)),
                 film_offsets=np.array([0, n], dtype=np.int32), film_of_vertex=np.zeros(n, dtype=np.int32))


def make_state(model: Model, x: np.ndarray, thickness: np.ndarray | float, age: float = 0.0) -> State:
    """State at rest at x with the given thickness (m) and film age (s)."""
    n = x.shape[0]
    return State(x=np.ascontiguousarray(x, dtype=np.float64).copy(), v=np.zeros((n, 3)),
                 water=model.mass / RHO_WATER, thickness=np.broadcast_to(np.asarray(thickness, float), (n,)).copy(),
                 air=np.zeros((n, 3)), alive=np.ones(n, dtype=bool),
                 film_state=np.array([FilmState.ATTACHED], dtype=np.uint8), film_age=np.array([age]),
                 film_volume0=np.zeros(1))


def model_from_mesh(x: np.ndarray, triangles: np.ndarray, boundary: np.ndarray | None = None,
                    mass: float | np.ndarray = 1e-6, film_sizes: list[int] | None = None) -> Model:
    """CSR one-ring and vertex→triangle CSR of a triangle mesh with given masses; boundary particles are kinematic."""
    n = x.shape[0]
    m = np.broadcast_to(np.asarray(mass, dtype=np.float64), (n,)).copy()
    inv = 1.0 / m
    b = np.zeros(0, dtype=np.int32) if boundary is None else np.asarray(boundary, dtype=np.int32)
    inv[b] = 0.0
    sizes = film_sizes or [n]
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int32)
    film_of_vertex = np.repeat(np.arange(len(sizes), dtype=np.int32), sizes)
    return Model(generation=0, **_csr(x, np.asarray(triangles)), mass=m, inv_mass=inv,
                 boundary=b, boundary_wire=np.linspace(0, 1, len(b), endpoint=False),
                 film_offsets=offsets, film_of_vertex=film_of_vertex)


def state_for(model: Model, x: np.ndarray, thickness: float | np.ndarray = 1e-6,
              film_state: FilmState = FilmState.ATTACHED) -> State:
    """State at rest with water = thickness × barycentric area."""
    n = x.shape[0]
    e = np.broadcast_to(np.asarray(thickness, dtype=np.float64), (n,)).copy()
    area = barycentric_areas(x, model.triangles)
    f = model.n_films
    return State(x=np.ascontiguousarray(x, dtype=np.float64), v=np.zeros((n, 3)), water=e * area, thickness=e,
                 air=np.zeros((n, 3)), alive=np.ones(n, dtype=bool),
                 film_state=np.full(f, int(film_state), dtype=np.uint8), film_age=np.zeros(f),
                 film_volume0=np.zeros(f))


# ------------------------------------------------------------------------------------------ measuring effects
class LinearDamping(EffectBase):
    """f = −rate · m · v on free particles: a measuring device that relaxes a static case to its equilibrium
    (the equilibrium does not depend on it); enters the step bound as a damping rate."""

    name = "linear_damping"

    def __init__(self, rate: float) -> None:
        if not (math.isfinite(rate) and rate >= 0.0):
            raise FilmError(f"linear damping rate = {rate!r} must be finite and >= 0")
        self.rate = float(rate)

    def apply(self, model: Model, state: State, control: Control, forces: np.ndarray, h: float) -> None:
        """Add the drag into `forces` (kinematic particles have inv_mass 0 and are never moved)."""
        forces -= (self.rate * model.mass)[:, None] * state.v

    def damping_rate(self, model: Model, state: State) -> float:
        return self.rate


class Probe(EffectBase):
    """Records one coordinate of one particle at every substep (called as an effect, adds no force)."""

    name = "probe"

    def __init__(self, index: int, axis: int = 2) -> None:
        self.index, self.axis = int(index), int(axis)
        self.t: list[float] = []
        self.values: list[float] = []
        self._clock = 0.0

    def apply(self, model: Model, state: State, control: Control, forces: np.ndarray, h: float) -> None:
        """Sample the coordinate at the start of this substep, then advance the probe's clock by h."""
        self.t.append(self._clock)
        self.values.append(float(state.x[self.index, self.axis]))
        self._clock += h


# ------------------------------------------------------------------------------------------ burst fronts
TC_DIRECTIONS = np.arange(0.0, 106.0, 15.0)   # degrees from the hex lattice's x axis (0°, 60° are lattice rows)
TC_FIT_RANGE = (0.15, 0.40)                  # m from the ignition point: past the point-source start-up


def circular_wire(points: int = 64, radius: float = 0.5, height: float = 1.0) -> np.ndarray:
    """A flat circular wire loop of `points` points in the plane z = height."""
    a = 2.0 * np.pi * np.arange(points) / points
    return np.column_stack([radius * np.cos(a), radius * np.sin(a), np.full(points, height)])


def front_speeds(x: np.ndarray, arrival: np.ndarray, centre: np.ndarray, axes: np.ndarray, origin: np.ndarray,
                 directions: np.ndarray = TC_DIRECTIONS, fit_range: tuple[float, float] = TC_FIT_RANGE) -> np.ndarray:
    """Front speed along each direction (degrees in the film plane `axes`): slope of a line fitted to T(r), the
    arrival time linearly interpolated on the film; nan where the front did not reach the fit range."""
    p = (x - centre) @ axes.T
    o = (origin - centre) @ axes.T
    ok = np.isfinite(arrival)
    interp = LinearNDInterpolator(p[ok], arrival[ok])
    r = np.linspace(*fit_range, 26)
    speeds = []
    for deg in directions:
        th = np.radians(deg)
        t = interp(o + r[:, None] * np.array([np.cos(th), np.sin(th)]))
        speeds.append(1.0 / np.polyfit(r, t, 1)[0] if np.all(np.isfinite(t)) else math.nan)
    return np.array(speeds)
