"""Wire tools, slerp boundary placement, Delaunay film meshes, CSR one-rings and solution control."""
from __future__ import annotations

import numpy as np
import pytest

from bubble_ros.core.errors import FilmError
from bubble_ros.core.model import Control
from bubble_ros.core.params import Physics
from bubble_ros.core.tools import (
    Ring,
    Rope,
    SolutionControl,
    ToolKind,
    ToolParams,
    boundary_parameters,
    build_film_model,
    film_arrays,
    film_mesh,
    loop_plane,
    slerp_on_loop,
)
from bubble_ros.core.topology import boundary_edge_count, edges_of


def _segment_distance(p: np.ndarray, wire: np.ndarray) -> np.ndarray:
    """Distance of each point to the closed polyline wire."""
    a, b = wire, np.roll(wire, -1, axis=0)
    d = b - a
    t = np.clip(np.einsum("pkc,kc->pk", p[:, None, :] - a[None], d) / np.einsum("kc,kc->k", d, d), 0.0, 1.0)
    q = a[None] + t[..., None] * d[None]
    return np.linalg.norm(q - p[:, None, :], axis=2).min(axis=1)


def test_ring_boundary_by_slerp_lies_exactly_on_the_circle():
    ring = Ring(ToolParams(kind=ToolKind.SINGLE_RING, wire_points=16, ring_radius=0.25))
    u = np.linspace(0.0, 1.0, 101, endpoint=False)
    p = slerp_on_loop(ring.points, u)
    r = np.linalg.norm(p - ring.center, axis=1)
    assert np.allclose(r, 0.25, atol=1e-12)
    assert np.allclose((p - ring.center) @ ring.normal, 0.0, atol=1e-12)
    assert np.allclose(slerp_on_loop(ring.points, np.arange(16) / 16), ring.points, atol=1e-12)


def test_boundary_parameters_split_the_loop_at_the_two_tips():
    rope = Rope(ToolParams())
    u = boundary_parameters(rope.points, 20)
    assert u.shape == (40,)
    assert u[0] == pytest.approx(0.0, abs=1e-12) and u[20] == pytest.approx(0.5)
    assert np.all(np.diff(u) > 0) and u[-1] < 1.0
    p = slerp_on_loop(rope.points, u)
    assert np.allclose(p[0], rope.left) and np.allclose(p[20], rope.right)
    # points stay close to the rope polyline (slerp about the centroid bulges a chord only slightly)
    seg = np.linalg.norm(np.diff(rope.points, axis=0), axis=1).max()
    assert _segment_distance(p, rope.points).max() < 0.1 * seg


@pytest.mark.parametrize("kind", [ToolKind.TWO_WAND, ToolKind.SINGLE_RING])
def test_film_mesh_is_a_valid_disc(kind):
    params = ToolParams(kind=kind, particles=600)
    wire = Rope(params).points if kind is ToolKind.TWO_WAND else Ring(params).points
    mesh = film_mesh(wire, 600)
    n, tri = mesh.x.shape[0], mesh.triangles
    assert abs(n - 600) < 0.05 * 600
    assert np.all(np.isfinite(mesh.x))
    assert np.array_equal(np.unique(tri), np.arange(n))               # no unused vertex
    c, axes, _ = loop_plane(wire)
    p2 = (mesh.x - c) @ axes.T
    e1, e2 = p2[tri[:, 1]] - p2[tri[:, 0]], p2[tri[:, 2]] - p2[tri[:, 0]]
    assert np.all(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] > 0)        # all counter-clockwise, none flat
    si, _ = edges_of(tri)
    assert n - si.shape[0] + tri.shape[0] == 1                           # Euler characteristic of a disc
    assert boundary_edge_count(tri) == mesh.n_boundary                   # the rim is exactly the wire boundary
    assert np.allclose(mesh.x[: mesh.n_boundary], slerp_on_loop(wire, mesh.boundary_wire))


def test_csr_one_rings_are_consistent():
    model, state = build_film_model(Ring(ToolParams(kind=ToolKind.SINGLE_RING)).points,
                                    ToolParams(kind=ToolKind.SINGLE_RING, particles=400))
    n = model.n_particles
    rows = np.repeat(np.arange(n), np.diff(model.ring_ptr))
    assert model.ring_ptr[0] == 0 and model.ring_ptr[-1] == 2 * model.n_springs
    pairs = set(zip(rows.tolist(), model.ring_nbr.tolist(), strict=True))
    assert all((j, i) in pairs for i, j in pairs)                        # symmetric
    s = model.ring_spring
    lo, hi = np.minimum(rows, model.ring_nbr), np.maximum(rows, model.ring_nbr)
    assert np.array_equal(model.spring_i[s], lo) and np.array_equal(model.spring_j[s], hi)
    assert np.array_equal(model.ring_rest, model.rest_length[s])
    assert np.allclose(model.rest_length, np.linalg.norm(state.x[model.spring_j] - state.x[model.spring_i], axis=1))
    vt_rows = np.repeat(np.arange(n), np.diff(model.vt_ptr))
    assert np.all(np.any(model.triangles[model.vt_tri] == vt_rows[:, None], axis=1))
    assert model.vt_tri.shape[0] == 3 * model.triangles.shape[0]
    assert np.all(model.inv_mass[model.boundary] == 0.0) and np.sum(model.inv_mass > 0) == n - model.boundary.shape[0]


def test_hundred_thousand_particles_build():
    params = ToolParams(particles=100_000)
    f = film_arrays(Rope(params).points, params, 1.0)
    n = f.x.shape[0]
    assert abs(n - 100_000) < 5_000
    assert np.all(np.isfinite(f.x)) and np.all(f.rest_length > 0) and np.all(f.mass > 0)
    assert n - f.spring_i.shape[0] + f.triangles.shape[0] == 1


def test_rope_keeps_length_and_pins_its_tips():
    params = ToolParams(wire_top_length=0.8, physics=Physics(h_wire=0.5))
    rope = Rope(params)
    closed = lambda p: np.linalg.norm(np.diff(np.concatenate([p, p[:1]]), axis=0), axis=1)  # noqa: E731
    left, right = np.array([-0.2, 0.1, 1.2]), np.array([0.25, 0.3, 1.4])
    for _ in range(100):
        rope.update(Control(left=left, right=right), 0.02)
    assert np.allclose(rope.points[0], left) and np.allclose(rope.points[rope.half], right)
    assert np.allclose(closed(rope.points), rope.rest, rtol=0.02)
    assert rope.points[:, 2].min() < min(left[2], right[2]) - 0.3          # the bottom strand hangs
    assert rope.tip_distance() == pytest.approx(np.linalg.norm(right - left))


def test_ring_turns_towards_its_motion_and_stays_rigid():
    params = ToolParams(kind=ToolKind.SINGLE_RING, ring_normal0=(1.0, 0.0, 0.0), ring_radius=0.2)
    ring = Ring(params)
    for _ in range(100):
        ring.update(Control(right=np.array([0.0, 0.0, 1.0]), right_velocity=np.array([0.0, 0.0, 1.0])), 0.02)
    assert abs(ring.normal[2]) > 0.99
    assert np.allclose(np.linalg.norm(ring.points - ring.center, axis=1), 0.2)
    assert ring.through_plane_speed() == pytest.approx(1.0, rel=0.02)


def test_solution_level_scales_particles_and_prestretch():
    params = ToolParams(particles=1000)
    wire = Rope(params).points
    full, half = film_arrays(wire, params, 1.0), film_arrays(wire, params, 0.5)
    assert abs(half.x.shape[0] / full.x.shape[0] - 0.5) < 0.08
    stretch = lambda f: np.median(np.linalg.norm(f.x[f.spring_j] - f.x[f.spring_i], axis=1) / f.rest_length)  # noqa
    assert stretch(full) == pytest.approx(1.0) and stretch(half) == pytest.approx(np.sqrt(2.0), rel=1e-6)
    sc = SolutionControl(1.0, 0.25, 0.5)
    levels = []
    while sc.can_make_film():
        levels.append(sc.level)
        sc.use_for_bubble()
    assert levels == [1.0, 0.75, 0.5]


def test_bad_inputs_raise_film_error():
    wire = Rope(ToolParams()).points
    with pytest.raises(FilmError, match="solution level"):
        film_arrays(wire, ToolParams(), 0.0)
    flat = np.stack([np.linspace(0, 1, 16), np.zeros(16), np.zeros(16)], axis=1)
    with pytest.raises(FilmError, match="too flat"):
        film_mesh(np.concatenate([flat, flat[::-1]]), 200)
    with pytest.raises(FilmError, match="ring_normal0"):
        Ring(ToolParams(kind=ToolKind.SINGLE_RING, ring_normal0=(0.0, 0.0, 0.0)))


def test_interior_is_lifted_between_the_heights_of_a_saddle_wire():
    theta = 2 * np.pi * np.arange(64) / 64
    wire = np.stack([0.3 * np.cos(theta), 0.3 * np.sin(theta), 0.05 * np.cos(2 * theta)], axis=1)
    mesh = film_mesh(wire, 500)
    z = mesh.x[mesh.n_boundary:, 2]
    assert z.min() > -0.05 and z.max() < 0.05 and z.std() > 0.005
    near_x = np.abs(mesh.x[:, 1]) < 0.03                        # along the x axis the saddle is up
    assert np.all(mesh.x[near_x & (np.abs(mesh.x[:, 0]) > 0.2), 2] > 0.0)
