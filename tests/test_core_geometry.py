"""Geometry kernels against closed forms: areas, normals, volume, area gradient, thickness, compaction."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull, Delaunay

from bubble_ros.core.geometry import (
    cotangent_area_gradient,
    enclosed_volume,
    film_volumes,
    triangle_areas,
    update_thickness,
    vertex_normals,
    voronoi_areas,
)
from bubble_ros.core.model import FilmState, State
from bubble_ros.core.topology import compact, edges_of, make_model, vertex_triangle_csr


def _grid(nx: int, ny: int, dx: float) -> tuple[np.ndarray, np.ndarray]:
    xs, ys = np.meshgrid(np.arange(nx) * dx, np.arange(ny) * dx, indexing="ij")
    x = np.stack([xs.ravel(), ys.ravel(), np.zeros(nx * ny)], axis=1)
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return x, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]).astype(np.int32)


def _sphere(n: int, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """n Fibonacci points on a sphere, hull triangles oriented outward."""
    k = np.arange(n) + 0.5
    phi, z = np.pi * (1 + 5 ** 0.5) * k, 1 - 2 * k / n
    r = np.sqrt(1 - z * z)
    x = radius * np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
    tri = ConvexHull(x).simplices.astype(np.int32)
    cen = x[tri].mean(axis=1)
    nrm = np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]])
    flip = np.einsum("ij,ij->i", nrm, cen) < 0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    return x, tri


def _csr(x, tri):
    return vertex_triangle_csr(x.shape[0], tri)


def test_flat_grid_areas_sum_to_total_area():
    x, tri = _grid(9, 7, 0.05)
    a = voronoi_areas(x, tri, *_csr(x, tri))
    assert a.sum() == pytest.approx(8 * 0.05 * 6 * 0.05, rel=1e-12)
    interior = (x[:, 0] > 0) & (x[:, 0] < 0.4 - 1e-9) & (x[:, 1] > 0) & (x[:, 1] < 0.3 - 1e-9)
    assert np.allclose(a[interior], 0.05 ** 2)


def test_mixed_areas_partition_an_irregular_mesh_with_obtuse_triangles():
    rng = np.random.default_rng(3)
    p = rng.random((300, 2))
    tri = Delaunay(p).simplices.astype(np.int32)
    x = np.column_stack([p, np.zeros(300)])
    a = voronoi_areas(x, tri, *_csr(x, tri))
    assert np.all(a > 0)
    assert a.sum() == pytest.approx(triangle_areas(x, tri).sum(), rel=1e-12)


def test_sphere_area_and_volume_converge_to_closed_forms():
    r = 0.5
    errors = []
    for n in (200, 800, 3200):
        x, tri = _sphere(n, r)
        a = voronoi_areas(x, tri, *_csr(x, tri)).sum()
        v = enclosed_volume(x, tri)
        errors.append((abs(a / (4 * np.pi * r * r) - 1), abs(v / (4 / 3 * np.pi * r ** 3) - 1)))
    ea, ev = np.array(errors).T
    assert np.all(np.diff(ea) < 0) and np.all(np.diff(ev) < 0)
    assert ea[-1] < 2e-3 and ev[-1] < 2e-3


def test_sphere_normals_point_outward_and_volume_sign_follows_orientation():
    x, tri = _sphere(500, 1.0)
    n = vertex_normals(x, tri, *_csr(x, tri))
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)
    assert np.min(np.einsum("ij,ij->i", n, x)) > 0.99
    assert enclosed_volume(x, tri[:, [0, 2, 1]]) == pytest.approx(-enclosed_volume(x, tri))
    fov = np.zeros(x.shape[0], np.int32)
    assert film_volumes(x, tri, fov, 1)[0] == pytest.approx(enclosed_volume(x, tri))


def test_area_gradient_matches_finite_differences():
    x, tri = _sphere(120, 0.3)
    x = x + np.random.default_rng(1).normal(0.0, 0.01, x.shape)
    g = cotangent_area_gradient(x, tri, *_csr(x, tri))
    eps = 1e-6
    for i in (0, 17, 90):
        for c in range(3):
            xp, xm = x.copy(), x.copy()
            xp[i, c] += eps
            xm[i, c] -= eps
            fd = (triangle_areas(xp, tri).sum() - triangle_areas(xm, tri).sum()) / (2 * eps)
            assert g[i, c] == pytest.approx(fd, rel=1e-5, abs=1e-9)


def test_thickness_is_water_over_area_and_zero_without_area():
    water, area, out = np.array([1e-10, 2e-10, 3e-10]), np.array([1e-4, 0.0, 3e-4]), np.empty(3)
    update_thickness(water, area, out)
    np.testing.assert_allclose(out, [1e-6, 0.0, 1e-6], rtol=1e-12, atol=1e-18)   # np.allclose's atol=1e-8 was 1 %


def test_compaction_drops_dead_vertices_springs_triangles_and_empty_films():
    x, tri = _grid(4, 4, 0.1)
    n = x.shape[0]
    si, sj = edges_of(tri)
    rest = np.linalg.norm(x[sj] - x[si], axis=1)
    model = make_model(3, tri, si, sj, rest, np.ones(n), np.ones(n), np.zeros(0, np.int32), np.zeros(0),
                       np.zeros(n, np.int32), 1)
    state = State(x=x.copy(), v=np.zeros_like(x), water=np.ones(n), thickness=np.ones(n), air=np.zeros_like(x),
                  alive=np.ones(n, bool), film_state=np.array([FilmState.BUBBLE], np.uint8),
                  film_age=np.zeros(1), film_volume0=np.zeros(1))
    state.alive[5] = False
    m2, s2, index = compact(model, state, 4)
    assert m2.generation == 4 and m2.n_particles == n - 1 and index[5] == -1
    assert m2.triangles.shape[0] == tri.shape[0] - np.sum(np.any(tri == 5, axis=1))
    assert m2.n_springs == si.shape[0] - np.sum((si == 5) | (sj == 5))
    assert np.allclose(s2.x, np.delete(x, 5, axis=0))
    assert np.allclose(m2.rest_length, np.linalg.norm(s2.x[m2.spring_j] - s2.x[m2.spring_i], axis=1))
    state.alive[:] = False
    m3, s3, _ = compact(model, state, 5)
    assert m3.n_particles == 0 and m3.n_films == 0 and s3.film_state.shape == (0,)
