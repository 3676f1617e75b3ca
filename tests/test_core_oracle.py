"""The numpy oracle's own physics, and the shipped numba kernels against it over many substeps."""
from __future__ import annotations

import numpy as np
from hypothesis import given, settings, strategies as st

from bubble_ros.core import oracle

E_MEAN, MASS, KD, H = 0.06, 1.0e-6, 1.0e-6, 5.0e-4


def perturbed_disc(n: int, seed: int = 0) -> tuple[oracle.DiscMesh, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Disc with out-of-plane noise, random velocities, varying E_i and a kinematic rim."""
    mesh = oracle.disc_mesh(n)
    rng = np.random.default_rng(seed)
    spacing = float(mesh.ring_rest.min())
    x = mesh.x + 0.05 * spacing * rng.standard_normal(mesh.x.shape)
    v = 1e-2 * rng.standard_normal(mesh.x.shape)
    E = E_MEAN * (1.0 + 0.3 * rng.random(x.shape[0]))
    inv_mass = np.full(x.shape[0], 1.0 / MASS)
    inv_mass[mesh.boundary] = 0.0
    return mesh, x, v, E, inv_mass


def forces(mesh: oracle.DiscMesh, x: np.ndarray, v: np.ndarray, E: np.ndarray, kd: float) -> np.ndarray:
    f = np.zeros_like(x)
    oracle.spring_forces(x, v, mesh.ring_ptr, mesh.ring_nbr, mesh.ring_rest, E, kd, f)
    return f


def test_disc_mesh_is_a_symmetric_valence_6_csr() -> None:
    mesh = oracle.disc_mesh(2000)
    n = mesh.x.shape[0]
    valence = np.diff(mesh.ring_ptr)
    interior = np.setdiff1d(np.arange(n), mesh.boundary)
    assert 1800 < n < 2200
    assert np.all(valence[interior] == 6)
    rows = oracle.csr_rows(mesh.ring_ptr)
    pairs = set(zip(rows.tolist(), mesh.ring_nbr.tolist(), strict=True))
    assert all((j, i) in pairs for i, j in pairs)
    assert mesh.n_springs * 2 == mesh.ring_nbr.shape[0]
    np.testing.assert_allclose(mesh.ring_rest, np.linalg.norm(mesh.x[mesh.ring_nbr] - mesh.x[rows], axis=1))


def test_rest_state_has_no_force() -> None:
    mesh = oracle.disc_mesh(500)
    E = np.full(mesh.x.shape[0], E_MEAN)
    f = forces(mesh, mesh.x, np.zeros_like(mesh.x), E, KD)
    assert np.abs(f).max() < 1e-15


def test_uniform_elasticity_forces_sum_to_zero() -> None:
    mesh, x, v, _, _ = perturbed_disc(800)
    f = forces(mesh, x, v, np.full(x.shape[0], E_MEAN), KD)
    assert np.abs(f.sum(axis=0)).max() < 1e-12 * np.abs(f).sum()


def test_rigid_motion_is_not_damped() -> None:
    mesh = oracle.disc_mesh(600)
    E = np.zeros(mesh.x.shape[0])
    omega = np.array([0.3, -0.2, 0.9])
    v = np.cross(omega, mesh.x) + np.array([0.1, 0.2, -0.3])
    assert np.abs(forces(mesh, mesh.x, v, E, 1e-3)).max() < 1e-15


def test_single_stretched_spring_matches_hand_computation() -> None:
    x = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    v = np.array([[0.0, 0.0, 0.0], [0.5, 1.0, 0.0]])
    ring_ptr = np.array([0, 1, 2], dtype=np.int32)
    ring_nbr = np.array([1, 0], dtype=np.int32)
    ring_rest = np.array([1.5, 1.5])
    E = np.array([3.0, 5.0])
    f = np.zeros_like(x)
    oracle.spring_forces(x, v, ring_ptr, ring_nbr, ring_rest, E, 0.1, f)
    np.testing.assert_allclose(f[0], [3.0 * 0.5 + 0.1 * 0.5, 0.0, 0.0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(f[1], [-(5.0 * 0.5 + 0.1 * 0.5), 0.0, 0.0], rtol=1e-12, atol=1e-12)


def test_kinematic_particles_stay_put() -> None:
    mesh, x, v, E, inv_mass = perturbed_disc(400)
    x1, v1, f = x.copy(), v.copy(), np.zeros_like(x)
    oracle.step(x1, v1, mesh.ring_ptr, mesh.ring_nbr, mesh.ring_rest, E, KD, inv_mass, H, f)
    b = mesh.boundary
    np.testing.assert_array_equal(x1[b], x[b])        # exact: inv_mass 0 adds exact zeros
    np.testing.assert_array_equal(v1[b], v[b])
    assert np.abs(x1 - x).max() > 0.0


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_forces_rotate_with_the_film(seed: int) -> None:
    mesh, x, v, E, _ = perturbed_disc(150, seed)
    q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((3, 3)))
    f = forces(mesh, x, v, E, KD)
    fr = forces(mesh, x @ q.T, v @ q.T, E, KD)
    np.testing.assert_allclose(fr, f @ q.T, rtol=1e-9, atol=1e-12 * np.abs(f).max())


def test_numba_kernels_match_the_oracle_over_many_substeps() -> None:
    import bubble_ros.core.effects.surface_tension as st_mod
    import bubble_ros.core.integrate as ig_mod
    mesh, x, v, E, inv_mass = perturbed_disc(3000, seed=7)
    xo, vo, fo = x.copy(), v.copy(), np.zeros_like(x)
    xn, vn, fn = x.copy(), v.copy(), np.zeros_like(x)
    rows = oracle.csr_rows(mesh.ring_ptr)
    for k in range(300):
        oracle.step(xo, vo, mesh.ring_ptr, mesh.ring_nbr, mesh.ring_rest, E, KD, inv_mass, H, fo, rows)
        fn[:] = 0.0
        st_mod.spring_forces(xn, vn, mesh.ring_ptr, mesh.ring_nbr, mesh.ring_rest, E, KD, fn)
        if k == 0:
            np.testing.assert_allclose(fn, fo, rtol=1e-10, atol=1e-12 * np.abs(fo).max())
        ig_mod.symplectic_euler(xn, vn, fn, inv_mass, H)
    assert np.abs(vo - v).max() > 1e-4  # the film really moved
    np.testing.assert_allclose(xn - x, xo - x, rtol=1e-10, atol=1e-10 * np.abs(xo - x).max())
    np.testing.assert_allclose(vn, vo, rtol=1e-10, atol=1e-10 * np.abs(vo).max())


def test_surface_tension_effect_applies_the_oracle_forces() -> None:
    import bubble_ros.apps.bench_film as bench
    import bubble_ros.core.effects.surface_tension as st_mod
    from bubble_ros.core.model import Control
    p = bench.make_problem(1500, seed=3)
    model, state = bench.disc_model_state(p)
    effect = st_mod.build({}, model)
    got = np.zeros_like(state.x)
    effect.apply(model, state, Control(), got, H)
    E = effect.elasticity_of(model, state)
    want = forces(p.mesh, state.x, state.v, E, effect.params.kd)
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12 * np.abs(want).max())
