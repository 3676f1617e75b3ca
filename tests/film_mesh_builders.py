"""Small film meshes, Model/State builders and a frame stepper for the core kernel tests.

Independent of core/tools.py so the kernel tests do not wait on the mesh builders.
"""
from __future__ import annotations

from typing import Iterator

import numba
import numpy as np
import pytest
from scipy.spatial import Delaunay

from _effect_meshes import barycentric_areas  # one copy; the kernel tests import it from here too
from bubble_ros.core.integrate import advance_frame, symplectic_euler
from bubble_ros.core.model import Control, FilmState, Model, State

RHO_WATER = 1000.0


@pytest.fixture(autouse=True, scope="module")
def one_numba_thread() -> Iterator[None]:
    """Tiny meshes gain nothing from threads and a shared machine makes OpenMP barriers slow."""
    old = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(old)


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


def grid_film(n: int = 8, size: float = 0.1, jitter: float = 0.0, seed: int = 0):
    """Square n x n grid (Delaunay), optional interior jitter; returns (x, triangles, border indices)."""
    g = np.linspace(-size / 2, size / 2, n)
    gx, gy = np.meshgrid(g, g)
    p = np.stack([gx.ravel(), gy.ravel()], -1)
    border = (np.abs(p) >= size / 2 * (1 - 1e-9)).any(axis=1)
    if jitter > 0:
        rng = np.random.default_rng(seed)
        p[~border] += rng.uniform(-jitter, jitter, size=(int((~border).sum()), 2)) * (size / (n - 1))
    x, tri = delaunay_film(p)
    return x, tri, np.nonzero(border)[0].astype(np.int32)


def sliver_film(seed: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid with a few interior points nearly on top of neighbours: Delaunay slivers and tiny triangles."""
    n, size = 8, 0.1
    g = np.linspace(-size / 2, size / 2, n)
    gx, gy = np.meshgrid(g, g)
    p = np.stack([gx.ravel(), gy.ravel()], -1)
    rng = np.random.default_rng(seed)
    interior = np.nonzero((np.abs(p) < size / 2 * (1 - 1e-9)).all(axis=1))[0]
    picks = rng.choice(interior, 6, replace=False)
    extra = p[picks] + rng.normal(0.0, 1e-4 * size, size=(6, 2))        # 10 um from a vertex
    mid = 0.5 * (p[interior[:-1]] + p[interior[1:]])[:4] + np.array([0.0, 1e-5])  # near an edge midpoint
    p = np.vstack([p, extra, mid])
    x, tri = delaunay_film(p)
    border = np.nonzero((np.abs(p) >= size / 2 * (1 - 1e-9)).any(axis=1))[0].astype(np.int32)
    return x, tri, border


def make_model(x: np.ndarray, tri: np.ndarray, kinematic: np.ndarray, thickness: float = 1e-6,
               water: np.ndarray | None = None) -> Model:
    """Model for one film: edges as springs, CSR rings, mass = rho * water (default rho e A)."""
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
    vt_tri = (vt_order // 3).astype(np.int32)
    if water is None:
        water = thickness * barycentric_areas(x, tri)
    mass = RHO_WATER * water
    inv_mass = 1.0 / mass
    inv_mass[kinematic] = 0.0
    return Model(generation=0, triangles=tri.astype(np.int32), spring_i=e[:, 0].astype(np.int32),
                 spring_j=e[:, 1].astype(np.int32), rest_length=rest, ring_ptr=ring_ptr,
                 ring_nbr=dst.astype(np.int32), ring_rest=rest[spring], ring_spring=spring.astype(np.int32),
                 vt_ptr=vt_ptr, vt_tri=vt_tri, mass=mass, inv_mass=inv_mass,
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


def run_frame(model: Model, state: State, effects: list, frame_dt: float = 0.02,
              substeps: int | None = None, safety: float = 0.8) -> int:
    """Advance one frame with semi-implicit Euler: a fixed substep count, or the bound (advance_frame)."""
    if substeps is None:
        return advance_frame(model, state, Control(), effects, frame_dt, safety=safety).substeps
    h = frame_dt / substeps
    f = np.zeros_like(state.x)
    for _ in range(substeps):
        f[:] = 0.0
        for e in effects:
            e.apply(model, state, None, f, h)
        symplectic_euler(state.x, state.v, f, model.inv_mass, h)
    return substeps


def spring_energy(model: Model, state: State, E: np.ndarray, ring_rest: np.ndarray) -> float:
    """Kinetic + spring potential (per directed entry 1/4 E_i (l - l0)^2, i.e. 1/2 E for uniform E)."""
    rows = np.repeat(np.arange(model.n_particles), np.diff(model.ring_ptr))
    length = np.linalg.norm(state.x[model.ring_nbr] - state.x[rows], axis=1)
    potential = 0.25 * np.sum(E[rows] * (length - ring_rest) ** 2)
    free = model.inv_mass > 0
    kinetic = 0.5 * np.sum(model.mass[free, None] * state.v[free] ** 2)
    return float(kinetic + potential)
