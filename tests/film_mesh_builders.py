"""Small film meshes, Model/State builders and a frame stepper for the core kernel tests.

Independent of core/tools.py so the kernel tests do not wait on the mesh builders.
"""
from __future__ import annotations

from collections.abc import Iterator

import numba
import numpy as np
import pytest

# Re-exported: one copy of these builders for the kernel tests and bench_accuracy.
from bubble_ros.apps.accuracy_cases import (  # noqa: F401 (re-exports)
    RHO_WATER,
    barycentric_areas,
    delaunay_film,
    disc_film,
    disc_points,
    make_model,
    make_state,
)
from bubble_ros.core.integrate import advance_frame, symplectic_euler
from bubble_ros.core.model import Control, Model, State


@pytest.fixture(autouse=True, scope="module")
def one_numba_thread() -> Iterator[None]:
    """Tiny meshes gain nothing from threads and a shared machine makes OpenMP barriers slow."""
    old = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(old)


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
