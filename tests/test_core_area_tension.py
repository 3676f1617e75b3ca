"""Frozen cotangent weights on the meshes a blown film really has: obtuse (non-Delaunay) needles and
the doubled, near-degenerate triangles a pinch-off zips into its seam."""
from __future__ import annotations

import numpy as np
import pytest

from bubble_ros.core.effects import area_tension
from bubble_ros.core.errors import FilmError
from film_mesh_builders import grid_film, make_model, make_state, one_numba_thread, sliver_film  # noqa: F401

GAMMA = 0.03


def stretched_film(stretch: float = 5.0, seed: int = 2):
    """A jittered Delaunay grid stretched along x after meshing (as blowing stretches the film without
    re-meshing) and rippled: many obtuse corners, negative cotangent sums, no slivers."""
    x, tri, border = grid_film(n=9, size=0.1, jitter=0.3, seed=seed)
    model = make_model(x, tri, border)
    y = x.copy()
    y[:, 0] *= stretch
    y[:, 2] = 0.01 * np.sin(40 * x[:, 0]) * np.cos(30 * x[:, 1])
    return model, np.ascontiguousarray(y)


def sliver_ratio(x, tri):
    """Per triangle twice-area / longest edge², the quantity the sliver floor compares with sliver_sine."""
    e = [x[tri[:, (c + 1) % 3]] - x[tri[:, c]] for c in range(3)]
    cross = np.linalg.norm(np.cross(e[0], -e[2]), axis=1)
    return cross / np.max([np.sum(d * d, axis=1) for d in e], axis=0)


def frozen_force(model, x, k):
    f = np.zeros_like(x)
    area_tension.zero_rest_spring_forces(x, model.ring_ptr, model.ring_nbr, k, f)
    return f


def exact_force(model, x):
    f = np.zeros_like(x)
    area_tension.area_tension_forces(x, model.triangles, model.vt_ptr, model.vt_tri, GAMMA, f)
    return f


def laplacian(model, k):
    n = model.n_particles
    rows = np.repeat(np.arange(n), np.diff(model.ring_ptr))
    L = np.zeros((n, n))
    np.add.at(L, (rows, model.ring_nbr), -k)
    np.add.at(L, (rows, rows), k)
    return L


def test_signed_weights_equal_the_area_gradient_on_obtuse_needles():
    model, y = stretched_film()
    assert sliver_ratio(y, model.triangles).min() > area_tension.SLIVER_SINE     # no slivers: no floor
    k = area_tension.cotangent_ring_stiffness(y, model.triangles, model.vt_ptr, model.vt_tri,
                                              model.ring_ptr, model.ring_nbr, GAMMA)
    assert (k < 0).sum() > 10                                 # non-Delaunay: negative weights really occur
    f_exact = exact_force(model, y)
    np.testing.assert_allclose(frozen_force(model, y, k), f_exact, rtol=0, atol=1e-12 * np.abs(f_exact).max())
    # clipping the negative weights (the old k⁺) is far off: the needles' positive weights go unbalanced
    clipped = frozen_force(model, y, np.maximum(k, 0.0))
    free = model.inv_mass > 0
    ratio = np.linalg.norm(clipped[free], axis=1).max() / np.linalg.norm(f_exact[free], axis=1).max()
    assert ratio > 2.0


@pytest.mark.parametrize("mesh", ["stretched", "sliver", "fin"])
def test_weights_are_symmetric_bounded_and_their_laplacian_semidefinite(mesh):
    if mesh == "stretched":
        model, y = stretched_film()
    else:
        x, tri, border = sliver_film()
        if mesh == "fin":   # a pinch-off seam: a triangle zipped onto itself (both windings) and a needle
            x = np.vstack([x, x[0] + [0.001, 0.0005, 0.0]])
            tri = np.vstack([tri, [[0, 1, len(x) - 1], [1, 0, len(x) - 1]]]).astype(np.int32)
        model = make_model(x, tri, border)
        y = x.copy()
        y[:, 2] = 0.002 * np.sin(60 * x[:, 0])
    k = area_tension.cotangent_ring_stiffness(y, model.triangles, model.vt_ptr, model.vt_tri,
                                              model.ring_ptr, model.ring_nbr, GAMMA)
    L = laplacian(model, k)
    assert np.array_equal(L, L.T)                                     # k_ij == k_ji bit for bit
    assert np.abs(k).max() <= 2.0 * GAMMA / area_tension.SLIVER_SINE * (1 + 1e-12)   # two triangles per edge
    assert np.linalg.eigvalsh(L).min() >= -1e-12 * np.abs(L).max()   # passive frozen springs


def test_floored_slivers_pull_less_than_the_exact_gradient():
    """A near-degenerate seam triangle keeps a bounded stiffness and never pulls harder than −2γ∇A."""
    x = np.array([[0.0, 0.0, 0.0], [0.02, 0.0, 0.0], [0.01, 2e-5, 0.0]])
    tri = np.array([[0, 1, 2], [1, 0, 2]], dtype=np.int32)        # zipped onto itself: both windings
    model = make_model(x, tri, np.zeros(0, dtype=np.int32))
    k = area_tension.cotangent_ring_stiffness(x, model.triangles, model.vt_ptr, model.vt_tri,
                                              model.ring_ptr, model.ring_nbr, GAMMA)
    f_frozen, f_exact = frozen_force(model, x, k), exact_force(model, x)
    assert np.abs(k).max() <= 2.0 * GAMMA / area_tension.SLIVER_SINE
    assert np.all(np.linalg.norm(f_frozen, axis=1) <= np.linalg.norm(f_exact, axis=1) + 1e-15)
    np.testing.assert_allclose(f_frozen.sum(axis=0), 0.0, atol=1e-18)     # momentum kept


def test_jacobian_is_positive_and_bound_covers_the_signed_weights():
    model, y = stretched_film()
    state = make_state(model, y, 1e-6)
    effect = area_tension.build({"gamma": GAMMA}, model)
    bound = effect.omega_sq_bound(model, state)
    k = effect.ring_k
    assert (k < 0).any()
    jac = effect.jacobian(model, state)
    assert np.all(jac.ring_k >= 0.0) and np.array_equal(jac.ring_k, np.maximum(k, 0.0))
    free = model.inv_mass > 0
    Kf = laplacian(model, k)[np.ix_(free, free)]
    w = model.inv_mass[free]
    true = np.abs(np.linalg.eigvals(w[:, None] * Kf)).max()
    assert true <= bound


def test_sliver_sine_parameter_is_range_checked():
    assert area_tension.parse_params({}).sliver_sine == area_tension.SLIVER_SINE
    with pytest.raises(FilmError, match="sliver_sine"):
        area_tension.parse_params({"sliver_sine": 0.9})
