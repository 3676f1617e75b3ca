"""Per-vertex mesh geometry kernels: Meyer mixed Voronoi areas, normals, area gradient, volume, thickness.

Every per-vertex quantity is a gather over the vertex→triangle CSR (`vt_ptr`, `vt_tri`), so each output
entry is written by one loop iteration only and serial/parallel runs give the same bits.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _corner(tri: np.ndarray, t: int, i: int) -> tuple[int, int]:
    """The two other vertices (j, k) of triangle t, in the triangle's cyclic order after i."""
    a, b, c = tri[t, 0], tri[t, 1], tri[t, 2]
    if a == i:
        return b, c
    if b == i:
        return c, a
    return a, b


@njit(cache=True)
def voronoi_areas(x: np.ndarray, triangles: np.ndarray, vt_ptr: np.ndarray, vt_tri: np.ndarray) -> np.ndarray:
    """Meyer et al. (2003) mixed Voronoi area of every vertex (N,), m^2; 0 for a vertex in no triangle."""
    n = vt_ptr.shape[0] - 1
    out = np.zeros(n)
    for i in range(n):
        acc = 0.0
        for e in range(vt_ptr[i], vt_ptr[i + 1]):
            t = vt_tri[e]
            j, k = _corner(triangles, t, i)
            pq0 = x[j, 0] - x[i, 0]
            pq1 = x[j, 1] - x[i, 1]
            pq2 = x[j, 2] - x[i, 2]
            pr0 = x[k, 0] - x[i, 0]
            pr1 = x[k, 1] - x[i, 1]
            pr2 = x[k, 2] - x[i, 2]
            qr0 = x[k, 0] - x[j, 0]
            qr1 = x[k, 1] - x[j, 1]
            qr2 = x[k, 2] - x[j, 2]
            c0 = pq1 * pr2 - pq2 * pr1
            c1 = pq2 * pr0 - pq0 * pr2
            c2 = pq0 * pr1 - pq1 * pr0
            cross = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
            if cross <= 0.0:
                continue
            area = 0.5 * cross
            dot_p = pq0 * pr0 + pq1 * pr1 + pq2 * pr2            # angle at i
            dot_q = -(pq0 * qr0 + pq1 * qr1 + pq2 * qr2)          # angle at j
            dot_r = pr0 * qr0 + pr1 * qr1 + pr2 * qr2             # angle at k
            if dot_p < 0.0:
                acc += 0.5 * area
            elif dot_q < 0.0 or dot_r < 0.0:
                acc += 0.25 * area
            else:
                lpq = pq0 * pq0 + pq1 * pq1 + pq2 * pq2
                lpr = pr0 * pr0 + pr1 * pr1 + pr2 * pr2
                acc += (lpr * dot_q / cross + lpq * dot_r / cross) / 8.0
        out[i] = acc
    return out


@njit(cache=True)
def vertex_normals(x: np.ndarray, triangles: np.ndarray, vt_ptr: np.ndarray, vt_tri: np.ndarray) -> np.ndarray:
    """Area-weighted unit normals (N,3) following the triangles' orientation; 0 for an isolated vertex."""
    n = vt_ptr.shape[0] - 1
    out = np.zeros((n, 3))
    for i in range(n):
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for e in range(vt_ptr[i], vt_ptr[i + 1]):
            t = vt_tri[e]
            a, b, c = triangles[t, 0], triangles[t, 1], triangles[t, 2]
            u0 = x[b, 0] - x[a, 0]
            u1 = x[b, 1] - x[a, 1]
            u2 = x[b, 2] - x[a, 2]
            w0 = x[c, 0] - x[a, 0]
            w1 = x[c, 1] - x[a, 1]
            w2 = x[c, 2] - x[a, 2]
            s0 += u1 * w2 - u2 * w1
            s1 += u2 * w0 - u0 * w2
            s2 += u0 * w1 - u1 * w0
        norm = np.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
        if norm > 0.0:
            out[i, 0] = s0 / norm
            out[i, 1] = s1 / norm
            out[i, 2] = s2 / norm
    return out


@njit(cache=True)
def cotangent_area_gradient(x: np.ndarray, triangles: np.ndarray, vt_ptr: np.ndarray, vt_tri: np.ndarray) -> np.ndarray:
    """Gradient of the total mesh area with respect to each vertex (N,3): ½ Σ_t n̂_t × (x_k − x_j).

    Equal to the cotangent form ½ Σ_j (cot α_ij + cot β_ij)(x_i − x_j); −2γ times it is the tension force.
    """
    n = vt_ptr.shape[0] - 1
    out = np.zeros((n, 3))
    for i in range(n):
        g0 = 0.0
        g1 = 0.0
        g2 = 0.0
        for e in range(vt_ptr[i], vt_ptr[i + 1]):
            t = vt_tri[e]
            j, k = _corner(triangles, t, i)
            u0 = x[j, 0] - x[i, 0]
            u1 = x[j, 1] - x[i, 1]
            u2 = x[j, 2] - x[i, 2]
            w0 = x[k, 0] - x[i, 0]
            w1 = x[k, 1] - x[i, 1]
            w2 = x[k, 2] - x[i, 2]
            c0 = u1 * w2 - u2 * w1
            c1 = u2 * w0 - u0 * w2
            c2 = u0 * w1 - u1 * w0
            norm = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
            if norm <= 0.0:
                continue
            c0 /= norm
            c1 /= norm
            c2 /= norm
            d0 = x[k, 0] - x[j, 0]
            d1 = x[k, 1] - x[j, 1]
            d2 = x[k, 2] - x[j, 2]
            g0 += 0.5 * (c1 * d2 - c2 * d1)
            g1 += 0.5 * (c2 * d0 - c0 * d2)
            g2 += 0.5 * (c0 * d1 - c1 * d0)
        out[i, 0] = g0
        out[i, 1] = g1
        out[i, 2] = g2
    return out


@njit(cache=True)
def enclosed_volume(x: np.ndarray, triangles: np.ndarray) -> float:
    """Signed volume enclosed by a closed oriented triangle mesh (divergence theorem), m^3."""
    vol = 0.0
    for t in range(triangles.shape[0]):
        a, b, c = triangles[t, 0], triangles[t, 1], triangles[t, 2]
        vol += (x[a, 0] * (x[b, 1] * x[c, 2] - x[b, 2] * x[c, 1])
                + x[a, 1] * (x[b, 2] * x[c, 0] - x[b, 0] * x[c, 2])
                + x[a, 2] * (x[b, 0] * x[c, 1] - x[b, 1] * x[c, 0]))
    return vol / 6.0


@njit(cache=True)
def film_volumes(x: np.ndarray, triangles: np.ndarray, film_of_vertex: np.ndarray, n_films: int) -> np.ndarray:
    """Signed enclosed volume per film (F,), triangles summed in order (deterministic)."""
    out = np.zeros(n_films)
    for t in range(triangles.shape[0]):
        a, b, c = triangles[t, 0], triangles[t, 1], triangles[t, 2]
        out[film_of_vertex[a]] += (x[a, 0] * (x[b, 1] * x[c, 2] - x[b, 2] * x[c, 1])
                                   + x[a, 1] * (x[b, 2] * x[c, 0] - x[b, 0] * x[c, 2])
                                   + x[a, 2] * (x[b, 0] * x[c, 1] - x[b, 1] * x[c, 0])) / 6.0
    return out


@njit(cache=True)
def update_thickness(water: np.ndarray, area: np.ndarray, thickness: np.ndarray) -> None:
    """e_i = water_i / A_i in metres, in place; 0 where a vertex has no area (isolated or dead)."""
    for i in range(water.shape[0]):
        if area[i] > 0.0:
            thickness[i] = water[i] / area[i]
        else:
            thickness[i] = 0.0


def triangle_areas(x: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area of each triangle (T,), vectorised numpy."""
    a = x[triangles[:, 1]] - x[triangles[:, 0]]
    b = x[triangles[:, 2]] - x[triangles[:, 0]]
    return 0.5 * np.linalg.norm(np.cross(a, b), axis=1)
