"""Small Model/State builders for the effect tests (plain numpy, independent of core/tools.py)."""
from __future__ import annotations

import numpy as np
from scipy.spatial import Delaunay

from bubble_ros.core.model import Control, FilmState, Model, State


def model_from_mesh(x: np.ndarray, triangles: np.ndarray, boundary: np.ndarray | None = None,
                    mass: float | np.ndarray = 1e-6, film_sizes: list[int] | None = None) -> Model:
    """CSR one-ring and vertex→triangle CSR of a triangle mesh; boundary particles are kinematic."""
    n = x.shape[0]
    tri = np.ascontiguousarray(triangles, dtype=np.int32)
    e = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    e = np.unique(np.sort(e, axis=1), axis=0)
    si, sj = e[:, 0].astype(np.int32), e[:, 1].astype(np.int32)
    rest = np.linalg.norm(x[sj] - x[si], axis=1)
    src = np.concatenate([si, sj])
    dst = np.concatenate([sj, si])
    spr = np.concatenate([np.arange(len(si)), np.arange(len(si))]).astype(np.int32)
    order = np.lexsort((dst, src))
    src, dst, spr = src[order], dst[order], spr[order]
    ring_ptr = np.zeros(n + 1, dtype=np.int32)
    np.add.at(ring_ptr, src + 1, 1)
    ring_ptr = np.cumsum(ring_ptr).astype(np.int32)
    vt_v = tri.reshape(-1)
    vt_t = np.repeat(np.arange(tri.shape[0], dtype=np.int32), 3)
    o = np.lexsort((vt_t, vt_v))
    vt_ptr = np.zeros(n + 1, dtype=np.int32)
    np.add.at(vt_ptr, vt_v + 1, 1)
    vt_ptr = np.cumsum(vt_ptr).astype(np.int32)
    m = np.broadcast_to(np.asarray(mass, dtype=np.float64), (n,)).copy()
    inv = 1.0 / m
    b = np.zeros(0, dtype=np.int32) if boundary is None else np.asarray(boundary, dtype=np.int32)
    inv[b] = 0.0
    sizes = film_sizes or [n]
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int32)
    film_of_vertex = np.repeat(np.arange(len(sizes), dtype=np.int32), sizes)
    return Model(generation=0, triangles=tri, spring_i=si, spring_j=sj, rest_length=rest,
                 ring_ptr=ring_ptr, ring_nbr=dst.astype(np.int32), ring_rest=rest[spr], ring_spring=spr,
                 vt_ptr=vt_ptr, vt_tri=vt_t[o].astype(np.int32), mass=m, inv_mass=inv,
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


def barycentric_areas(x: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """A third of each incident triangle's area per vertex (independent of core.geometry's Voronoi areas)."""
    a = 0.5 * np.linalg.norm(np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]]), axis=1)
    out = np.zeros(x.shape[0])
    np.add.at(out, tri.ravel(), np.repeat(a / 3.0, 3))
    return out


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


def grid(nx: int, ny: int, dx: float, plane: str = "xy") -> tuple[np.ndarray, np.ndarray]:
    """Structured grid of nx × ny vertices (row-major, j rows) split into triangles along one diagonal."""
    i, j = np.meshgrid(np.arange(nx), np.arange(ny))
    i, j = i.ravel(), j.ravel()
    tri = []
    for b in range(ny - 1):
        for a in range(nx - 1):
            v = b * nx + a
            tri.append([v, v + 1, v + nx + 1])
            tri.append([v, v + nx + 1, v + nx])
    tri = np.array(tri, dtype=np.int32)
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
    for _ in range(subdivisions):
        cache: dict[tuple[int, int], int] = {}

        def mid(a: int, b: int) -> int:
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = verts[a] + verts[b]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]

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


def still_control() -> Control:
    return Control()
