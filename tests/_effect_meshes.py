"""Small Model/State builders for the effect tests (plain numpy, independent of core/tools.py)."""
from __future__ import annotations

import numpy as np
from scipy.spatial import Delaunay

# Re-exported: one copy of these builders for the tests and bench_accuracy.
from bubble_ros.apps.accuracy_cases import (  # noqa: F401 (re-exports)
    barycentric_areas,
    grid,
    icosphere,
    model_from_mesh,
    state_for,
)
from bubble_ros.core.model import Control


def disc(radius: float = 0.1, rings: int = 12) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flat disc in the z=0 plane from concentric rings (Delaunay); returns x, triangles, boundary indices."""
    pts = [np.zeros(2)]
    for r in range(1, rings + 1):
        k = 6 * r
        a = np.arange(k) * 2 * np.pi / k + 0.3 * r
        pts.append(np.stack([np.cos(a), np.sin(a)], 1) * radius * r / rings)
    p = np.vstack([np.atleast_2d(q) for q in pts])
    tri = Delaunay(p).simplices.astype(np.int32)
    x = np.column_stack([p, np.zeros(len(p))])
    boundary = np.arange(len(p) - 6 * rings, len(p), dtype=np.int32)
    return x, orient_up(x, tri), boundary


def orient_up(x: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Flip triangles so their normals have a positive z component (flat meshes)."""
    n = np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]])
    tri = tri.copy()
    flip = n[:, 2] < 0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    return tri


def still_control() -> Control:
    return Control()


def brute_force_self_contacts(effect, model, state, pairs: list[int] | None = None) -> np.ndarray:  # noqa: ANN001
    """All-pairs reference of the collision effect's self-contact forces (non-neighbours closer than the
    contact distance), for the tests of its broad phase; `pairs` (if given) gets the count of ordered pairs."""
    x, v, m = state.x, state.v, model.mass
    p = effect.params
    d_c, w2, c = effect.contact_distance, p.contact_omega ** 2, 2 * p.damping_ratio * p.contact_omega
    diff = x[:, None, :] - x[None, :, :]
    dist = np.linalg.norm(diff, axis=2)
    close = (dist < d_c) & (dist > 0)
    for i in range(len(x)):
        close[i, model.ring_nbr[model.ring_ptr[i]:model.ring_ptr[i + 1]]] = False
    i_idx, j_idx = np.nonzero(close)
    if pairs is not None:
        pairs.append(len(i_idx))
    ref = np.zeros_like(x)
    if len(i_idx):
        u = diff[i_idx, j_idx] / dist[i_idx, j_idx, None]
        mu = 2 * m[i_idx] * m[j_idx] / (m[i_idx] + m[j_idx])
        vn = np.einsum("ij,ij->i", v[i_idx] - v[j_idx], u)
        np.add.at(ref, i_idx, (mu * (w2 * (d_c - dist[i_idx, j_idx]) - c * vn))[:, None] * u)
    return ref
