"""Plain vectorised numpy of the spring + damping + semi-implicit Euler step: the correctness oracle.

Identical physics to `effects.surface_tension.spring_forces` and `integrate.symplectic_euler`, written
per directed CSR entry with no loops, so tests can compare the numba kernels against it and the
benchmark can time it as the numpy peer. Also builds a small valence-6 triangulated disc in CSR form
so tests and benchmarks do not depend on the tool/mesh builders.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def csr_rows(ring_ptr: np.ndarray) -> np.ndarray:
    """Row (vertex) index of every CSR entry, int32 (nnz,)."""
    counts: np.ndarray = np.diff(ring_ptr.astype(np.int64))
    return np.repeat(np.arange(counts.shape[0], dtype=np.int32), counts)


def spring_forces(
    x: np.ndarray,
    v: np.ndarray,
    ring_ptr: np.ndarray,
    ring_nbr: np.ndarray,
    ring_rest: np.ndarray,
    E: np.ndarray,
    kd: float,
    f: np.ndarray,
    rows: np.ndarray | None = None,
) -> None:
    """Accumulate f_i += E_i Σ_j (|x_j−x_i| − l_ij) u_ij + kd Σ_j ((v_j−v_i)·u_ij) u_ij into f (N,3)."""
    if rows is None:
        rows = csr_rows(ring_ptr)
    d = x[ring_nbr] - x[rows]
    length = np.sqrt(np.einsum("ij,ij->i", d, d))
    u = d / length[:, None]
    dv = v[ring_nbr] - v[rows]
    coef = E[rows] * (length - ring_rest) + kd * np.einsum("ij,ij->i", dv, u)
    fk = coef[:, None] * u
    n = x.shape[0]
    for c in range(3):
        f[:, c] += np.bincount(rows, weights=fk[:, c], minlength=n)


def symplectic_euler(x: np.ndarray, v: np.ndarray, f: np.ndarray, inv_mass: np.ndarray, h: float) -> None:
    """Semi-implicit Euler in place (paper Eq. 12-13): v += h f / m; x += h v; inv_mass 0 stays put."""
    v += (h * inv_mass)[:, None] * f
    x += np.where(inv_mass != 0.0, h, 0.0)[:, None] * v


def step(
    x: np.ndarray,
    v: np.ndarray,
    ring_ptr: np.ndarray,
    ring_nbr: np.ndarray,
    ring_rest: np.ndarray,
    E: np.ndarray,
    kd: float,
    inv_mass: np.ndarray,
    h: float,
    f: np.ndarray,
    rows: np.ndarray | None = None,
) -> None:
    """One substep: f = 0, spring + damping forces, semi-implicit Euler; x, v, f updated in place."""
    f[:] = 0.0
    spring_forces(x, v, ring_ptr, ring_nbr, ring_rest, E, kd, f, rows)
    symplectic_euler(x, v, f, inv_mass, h)


@dataclass
class DiscMesh:
    """A flat triangulated disc in the z=0 plane with its CSR one-ring (int32 indices, float64 rest)."""

    x: np.ndarray          # (N,3) float64
    triangles: np.ndarray  # (T,3) int32
    boundary: np.ndarray   # (B,) int32 rim vertices (on an edge used by one triangle)
    ring_ptr: np.ndarray   # (N+1,) int32
    ring_nbr: np.ndarray   # (nnz,) int32, sorted within each row
    ring_rest: np.ndarray  # (nnz,) float64, edge length in x

    @property
    def n_springs(self) -> int:
        return int(self.ring_nbr.shape[0] // 2)


def disc_mesh(n_target: int, radius: float = 0.5) -> DiscMesh:
    """Triangulated square grid cut to a disc of about n_target vertices; interior valence 6."""
    side = int(np.ceil(np.sqrt(n_target * 4.0 / np.pi))) + 1
    g = np.arange(side, dtype=np.float64) - (side - 1) / 2.0
    gx, gy = np.meshgrid(g, g, indexing="xy")
    inside_grid = (gx**2 + gy**2) <= ((side - 1) / 2.0) ** 2
    ids = -np.ones((side, side), dtype=np.int64)
    ids[inside_grid] = np.arange(int(inside_grid.sum()))
    a, b = ids[:-1, :-1], ids[:-1, 1:]
    c, d = ids[1:, :-1], ids[1:, 1:]
    tris = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)])
    tris = tris[(tris >= 0).all(axis=1)]
    used = np.zeros(ids.max() + 1, dtype=bool)
    used[tris.ravel()] = True
    remap = np.cumsum(used) - 1
    tris = remap[tris].astype(np.int32)
    pts = np.stack([gx[inside_grid], gy[inside_grid]], -1)[used]
    scale = radius / max(float(np.abs(pts).max()), 1.0)
    x = np.zeros((pts.shape[0], 3))
    x[:, :2] = pts * scale
    e = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    e, uses = np.unique(np.sort(e, axis=1), axis=0, return_counts=True)
    boundary = np.unique(e[uses == 1]).astype(np.int32)
    src = np.concatenate([e[:, 0], e[:, 1]])
    dst = np.concatenate([e[:, 1], e[:, 0]])
    order = np.lexsort((dst, src))
    src, dst = src[order], dst[order]
    n = x.shape[0]
    ring_ptr = np.zeros(n + 1, dtype=np.int32)
    ring_ptr[1:] = np.cumsum(np.bincount(src, minlength=n))
    rest = np.linalg.norm(x[dst] - x[src], axis=1)
    return DiscMesh(x, tris, boundary, ring_ptr, dst.astype(np.int32), rest)
