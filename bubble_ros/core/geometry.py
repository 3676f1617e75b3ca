"""Per-vertex mesh geometry kernels: Meyer mixed Voronoi areas, normals, area gradient, volume, thickness.

Every per-vertex quantity is a gather over the vertex→triangle CSR (`vt_ptr`, `vt_tri`), so each output
entry is written by one loop iteration only and serial/parallel runs give the same bits. The once-per-frame
areas, normals and film volumes (MeshGeometry) take one parallel pass over the triangles (each corner's share,
each triangle's normal and volume term) and one gather over the vertices.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True, inline="always")
def _corner(tri: np.ndarray, t: int, i: int) -> tuple[int, int]:
    """The two other vertices (j, k) of triangle t, in the triangle's cyclic order after i."""
    a, b, c = tri[t, 0], tri[t, 1], tri[t, 2]
    if a == i:
        return b, c
    if b == i:
        return c, a
    return a, b


@njit(cache=True, inline="always")
def _mixed_area(cross: float, dot_p: float, dot_q: float, dot_r: float, lpq: float, lpr: float) -> float:
    """Meyer's mixed-area share of one triangle corner p (angle dots at p, q, r; |pq|², |pr|²; |pq × pr|)."""
    if cross <= 0.0:
        return 0.0
    area = 0.5 * cross
    if dot_p < 0.0:
        return 0.5 * area
    if dot_q < 0.0 or dot_r < 0.0:
        return 0.25 * area
    return (lpr * dot_q / cross + lpq * dot_r / cross) / 8.0


@njit(cache=True, inline="always")
def _corner_terms(pq0, pq1, pq2, pr0, pr1, pr2, qr0, qr1, qr2, lpq, lpr):  # pragma: no cover - numba
    """Corner p of a triangle from its own edge vectors pq, pr, qr (q, r the next corners): its mixed-area share
    and the normal pq × pr."""
    n0 = pq1 * pr2 - pq2 * pr1
    n1 = pq2 * pr0 - pq0 * pr2
    n2 = pq0 * pr1 - pq1 * pr0
    area = _mixed_area(np.sqrt(n0 * n0 + n1 * n1 + n2 * n2), pq0 * pr0 + pq1 * pr1 + pq2 * pr2,
                       -(pq0 * qr0 + pq1 * qr1 + pq2 * qr2), pr0 * qr0 + pr1 * qr1 + pr2 * qr2, lpq, lpr)
    return area, n0, n1, n2


@njit(cache=True, parallel=True)
def triangle_terms(x, triangles, corner_area, tri_normal, tri_volume):  # pragma: no cover - numba
    """Per triangle (a, b, c): each corner's mixed-area share (corner_area (T,3)), the area-weighted normal
    (b − a) × (c − a) (tri_normal (T,3)) and x_a·(x_b × x_c)/6 (tri_volume (T,)).

    Each corner is evaluated with corner p's own cyclic edge vectors pq, pr, qr (q, r the next corners), so
    the values are those a per-vertex loop over the corner gives, bit for bit (a − b = −(b − a) exactly)."""
    for t in prange(triangles.shape[0]):
        a, b, c = triangles[t, 0], triangles[t, 1], triangles[t, 2]
        ab0 = x[b, 0] - x[a, 0]
        ab1 = x[b, 1] - x[a, 1]
        ab2 = x[b, 2] - x[a, 2]
        bc0 = x[c, 0] - x[b, 0]
        bc1 = x[c, 1] - x[b, 1]
        bc2 = x[c, 2] - x[b, 2]
        ca0 = x[a, 0] - x[c, 0]
        ca1 = x[a, 1] - x[c, 1]
        ca2 = x[a, 2] - x[c, 2]
        ac0 = x[c, 0] - x[a, 0]
        ac1 = x[c, 1] - x[a, 1]
        ac2 = x[c, 2] - x[a, 2]
        ba0 = x[a, 0] - x[b, 0]
        ba1 = x[a, 1] - x[b, 1]
        ba2 = x[a, 2] - x[b, 2]
        cb0 = x[b, 0] - x[c, 0]
        cb1 = x[b, 1] - x[c, 1]
        cb2 = x[b, 2] - x[c, 2]
        lab = ab0 * ab0 + ab1 * ab1 + ab2 * ab2
        lbc = bc0 * bc0 + bc1 * bc1 + bc2 * bc2
        lca = ac0 * ac0 + ac1 * ac1 + ac2 * ac2
        area_a, na0, na1, na2 = _corner_terms(ab0, ab1, ab2, ac0, ac1, ac2, bc0, bc1, bc2, lab, lca)   # pq ab, pr ac
        area_b = _corner_terms(bc0, bc1, bc2, ba0, ba1, ba2, ca0, ca1, ca2, lbc, lab)[0]              # pq bc, pr ba
        area_c = _corner_terms(ca0, ca1, ca2, cb0, cb1, cb2, ab0, ab1, ab2, lca, lbc)[0]              # pq ca, pr cb
        corner_area[t, 0] = area_a
        corner_area[t, 1] = area_b
        corner_area[t, 2] = area_c
        tri_normal[t, 0] = na0
        tri_normal[t, 1] = na1
        tri_normal[t, 2] = na2
        tri_volume[t] = (x[a, 0] * (x[b, 1] * x[c, 2] - x[b, 2] * x[c, 1])
                         + x[a, 1] * (x[b, 2] * x[c, 0] - x[b, 0] * x[c, 2])
                         + x[a, 2] * (x[b, 0] * x[c, 1] - x[b, 1] * x[c, 0])) / 6.0


@njit(cache=True, parallel=True)
def vertex_corners(triangles, vt_ptr, vt_tri):  # pragma: no cover - numba
    """The flat corner index 3t + k of each vertex→triangle entry (vertex i is corner k of triangle t)."""
    out = np.empty(vt_tri.shape[0], dtype=np.int64)
    for i in prange(vt_ptr.shape[0] - 1):
        for e in range(vt_ptr[i], vt_ptr[i + 1]):
            t = vt_tri[e]
            k = 0 if triangles[t, 0] == i else (1 if triangles[t, 1] == i else 2)
            out[e] = 3 * t + k
    return out


@njit(cache=True, parallel=True)
def gather_vertex_terms(vt_ptr, vt_corner, corner_area, tri_normal, area, normal):  # pragma: no cover - numba
    """area_i = Σ its corners' mixed-area shares, normal_i = the unit sum of its triangles' normals (0 if none),
    summed in vertex→triangle order: one write per vertex, the same bits on any thread count."""
    flat = corner_area.reshape(-1)
    for i in prange(vt_ptr.shape[0] - 1):
        acc = 0.0
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for e in range(vt_ptr[i], vt_ptr[i + 1]):
            q = vt_corner[e]
            t = q // 3
            acc += flat[q]
            s0 += tri_normal[t, 0]
            s1 += tri_normal[t, 1]
            s2 += tri_normal[t, 2]
        area[i] = acc
        norm = np.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
        if norm > 0.0:
            normal[i, 0] = s0 / norm
            normal[i, 1] = s1 / norm
            normal[i, 2] = s2 / norm
        else:
            normal[i, 0] = 0.0
            normal[i, 1] = 0.0
            normal[i, 2] = 0.0


@njit(cache=True)
def sum_film_volumes(triangles, film_of_vertex, tri_volume, n_films):  # pragma: no cover - numba
    """Signed enclosed volume per film (F,): tri_volume summed in triangle order into the film of its first vertex."""
    out = np.zeros(n_films)
    for t in range(triangles.shape[0]):
        out[film_of_vertex[triangles[t, 0]]] += tri_volume[t]
    return out


class MeshGeometry:
    """The once-per-frame geometry of one topology (Meyer areas, unit normals, film volumes) in one triangle pass
    and one vertex gather; holds the per-topology corner index and per-triangle workspace."""

    def __init__(self, triangles: np.ndarray, vt_ptr: np.ndarray, vt_tri: np.ndarray, film_of_vertex: np.ndarray,
                 n_films: int) -> None:
        self.triangles = triangles
        self.vt_ptr = vt_ptr
        self.film_of_vertex = film_of_vertex
        self.n_films = int(n_films)
        self.vt_corner = vertex_corners(triangles, vt_ptr, vt_tri)
        n_tri = triangles.shape[0]
        self._corner_area = np.empty((n_tri, 3))
        self._tri_normal = np.empty((n_tri, 3))
        self._tri_volume = np.empty(n_tri)

    def compute(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(area (N,) m², normal (N,3), film_volume (F,) m³) at positions x, as new arrays: the same bits as
        voronoi_areas, vertex_normals and film_volumes."""
        n = self.vt_ptr.shape[0] - 1
        area = np.empty(n)
        normal = np.empty((n, 3))
        triangle_terms(x, self.triangles, self._corner_area, self._tri_normal, self._tri_volume)
        gather_vertex_terms(self.vt_ptr, self.vt_corner, self._corner_area, self._tri_normal, area, normal)
        return area, normal, sum_film_volumes(self.triangles, self.film_of_vertex, self._tri_volume, self.n_films)


def voronoi_areas(x: np.ndarray, triangles: np.ndarray, vt_ptr: np.ndarray, vt_tri: np.ndarray) -> np.ndarray:
    """Meyer et al. (2003) mixed Voronoi area of every vertex (N,), m^2; 0 for a vertex in no triangle."""
    return MeshGeometry(triangles, vt_ptr, vt_tri, np.zeros(vt_ptr.shape[0] - 1, np.int32), 1).compute(x)[0]


def vertex_normals(x: np.ndarray, triangles: np.ndarray, vt_ptr: np.ndarray, vt_tri: np.ndarray) -> np.ndarray:
    """Area-weighted unit normals (N,3) following the triangles' orientation; 0 for an isolated vertex."""
    return MeshGeometry(triangles, vt_ptr, vt_tri, np.zeros(vt_ptr.shape[0] - 1, np.int32), 1).compute(x)[1]


@njit(cache=True, parallel=True)
def add_area_gradient(x: np.ndarray, triangles: np.ndarray, vt_ptr: np.ndarray, vt_tri: np.ndarray, half_scale: float,
                      out: np.ndarray) -> None:  # pragma: no cover - numba
    """out_i += half_scale Σ_t n̂_t × (x_k − x_j): 0.5 gives ∇_i(area), −γ the tension force −2γ ∇_i(area)."""
    for i in prange(vt_ptr.shape[0] - 1):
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
            g0 += half_scale * (c1 * d2 - c2 * d1)
            g1 += half_scale * (c2 * d0 - c0 * d2)
            g2 += half_scale * (c0 * d1 - c1 * d0)
        out[i, 0] += g0
        out[i, 1] += g1
        out[i, 2] += g2


def cotangent_area_gradient(x: np.ndarray, triangles: np.ndarray, vt_ptr: np.ndarray, vt_tri: np.ndarray) -> np.ndarray:
    """Gradient of the total mesh area with respect to each vertex (N,3): ½ Σ_t n̂_t × (x_k − x_j).

    Equal to the cotangent form ½ Σ_j (cot α_ij + cot β_ij)(x_i − x_j); −2γ times it is the tension force.
    """
    out = np.zeros((vt_ptr.shape[0] - 1, 3))
    add_area_gradient(x, triangles, vt_ptr, vt_tri, 0.5, out)
    return out


@njit(cache=True, parallel=True)
def vertex_area_vectors(x, triangles, vt_ptr, vt_tri, alive, area_vec, area):  # pragma: no cover - numba
    """area_vec_i = (1/3) Σ_t A_t n_t over live incident triangles (= ∂V/∂x_i on a closed mesh); area_i = Σ_t A_t/3."""
    for i in prange(x.shape[0]):
        ax = 0.0
        ay = 0.0
        az = 0.0
        a = 0.0
        if alive[i]:
            for k in range(vt_ptr[i], vt_ptr[i + 1]):
                t = vt_tri[k]
                p = triangles[t, 0]
                q = triangles[t, 1]
                r = triangles[t, 2]
                if not (alive[p] and alive[q] and alive[r]):
                    continue
                ux = x[q, 0] - x[p, 0]
                uy = x[q, 1] - x[p, 1]
                uz = x[q, 2] - x[p, 2]
                wx = x[r, 0] - x[p, 0]
                wy = x[r, 1] - x[p, 1]
                wz = x[r, 2] - x[p, 2]
                cx = uy * wz - uz * wy
                cy = uz * wx - ux * wz
                cz = ux * wy - uy * wx
                ax += cx / 6.0
                ay += cy / 6.0
                az += cz / 6.0
                a += np.sqrt(cx * cx + cy * cy + cz * cz) / 6.0
        area_vec[i, 0] = ax
        area_vec[i, 1] = ay
        area_vec[i, 2] = az
        area[i] = a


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
def live_film_volumes(x, triangles, film_of_vertex, alive, n_films):  # pragma: no cover - numba
    """film_volumes over live triangles only (a bursting film's dead triangles enclose nothing)."""
    vol = np.zeros(n_films)
    for t in range(triangles.shape[0]):
        p = triangles[t, 0]
        q = triangles[t, 1]
        r = triangles[t, 2]
        if not (alive[p] and alive[q] and alive[r]):
            continue
        cx = x[q, 1] * x[r, 2] - x[q, 2] * x[r, 1]
        cy = x[q, 2] * x[r, 0] - x[q, 0] * x[r, 2]
        cz = x[q, 0] * x[r, 1] - x[q, 1] * x[r, 0]
        vol[film_of_vertex[p]] += (x[p, 0] * cx + x[p, 1] * cy + x[p, 2] * cz) / 6.0
    return vol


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
