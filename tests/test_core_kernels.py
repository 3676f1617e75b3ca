"""Force kernels and integrators against plain numpy, thread-count independence and basic physics."""
from __future__ import annotations

import numba
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st_

from bubble_ros.core.effects import area_tension, surface_tension as st
from bubble_ros.core.errors import FilmError
from bubble_ros.core.integrate import (
    DEFAULT_MAX_SUBSTEPS,
    Integrator,
    advance_frame,
    implicit_euler,
    max_stable_step,
    substep_plan,
    substeps_for,
    symplectic_euler,
)
from bubble_ros.core.model import Control
from film_mesh_builders import grid_film, make_model, make_state, one_numba_thread  # noqa: F401 (one_numba_thread is an autouse fixture)


@pytest.fixture(scope="module")
def film():
    """Jittered, lifted, stretched grid with random velocities, E and rest lengths."""
    x, tri, border = grid_film(n=9, size=0.1, jitter=0.3, seed=1)
    model = make_model(x, tri, border)
    rng = np.random.default_rng(7)
    xs = x * 1.1
    xs[:, 2] = rng.normal(0.0, 2e-3, size=len(x))
    v = rng.normal(0.0, 0.1, size=x.shape)
    E = rng.uniform(0.03, 0.09, size=len(x))
    rest = (model.rest_length * rng.uniform(0.8, 1.0, size=model.n_springs))[model.ring_spring]
    return model, np.ascontiguousarray(xs), v, E, rest


def scatter_spring_forces(model, x, v, rest, E, kd):
    """Plain numpy, per directed spring, scattered with np.add.at (Algorithm 1 written per spring)."""
    rows = np.repeat(np.arange(model.n_particles), np.diff(model.ring_ptr))
    d = x[model.ring_nbr] - x[rows]
    length = np.linalg.norm(d, axis=1)
    u = d / length[:, None]
    dvu = np.sum((v[model.ring_nbr] - v[rows]) * u, axis=1)
    coef = E[rows] * (length - rest) + kd * dvu
    f = np.zeros_like(x)
    np.add.at(f, rows, coef[:, None] * u)
    return f


def with_threads(n, fn, *args):
    old = numba.get_num_threads()
    numba.set_num_threads(n)
    try:
        return fn(*args)
    finally:
        numba.set_num_threads(old)


def test_spring_kernel_matches_numpy_scatter(film):
    model, x, v, E, rest = film
    f = np.zeros_like(x)
    st.spring_forces(x, v, model.ring_ptr, model.ring_nbr, rest, E, 3e-6, f)
    ref = scatter_spring_forces(model, x, v, rest, E, 3e-6)
    scale = np.abs(ref).max()
    assert scale > 0
    np.testing.assert_allclose(f, ref, rtol=0, atol=1e-12 * scale)


def test_spring_kernel_accumulates(film):
    model, x, v, E, rest = film
    f = np.ones_like(x)
    st.spring_forces(x, v, model.ring_ptr, model.ring_nbr, rest, E, 0.0, f)
    ref = 1.0 + scatter_spring_forces(model, x, v, rest, E, 0.0)
    np.testing.assert_allclose(f, ref, rtol=1e-12)


def test_kernels_give_identical_bits_on_one_and_two_threads(film):
    model, x, v, E, rest = film
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs 2 numba threads")

    def springs():
        f = np.zeros_like(x)
        st.spring_forces(x, v, model.ring_ptr, model.ring_nbr, rest, E, 1e-6, f)
        return f

    def area():
        f = np.zeros_like(x)
        area_tension.area_tension_forces(x, model.triangles, model.vt_ptr, model.vt_tri, 0.03, f)
        return f

    def integrate():
        xs, vs = x.copy(), v.copy()
        symplectic_euler(xs, vs, springs(), model.inv_mass, 1e-4)
        return np.concatenate([xs, vs])

    def implicit():
        xs, vs = x.copy(), v.copy()
        k = st.symmetric_ring_stiffness(model.ring_ptr, model.ring_nbr, E)
        rep = implicit_euler(xs, vs, springs(), model.mass, model.inv_mass, model.ring_ptr, model.ring_nbr,
                             rest, k, 1e-6, 0.02)
        return np.concatenate([xs, vs, [[rep.iterations, rep.relative_residual, 0.0]]])

    def film_springs():
        f = np.zeros_like(x)
        spring_rest = model.rest_length * 0.9
        st.film_spring_forces(x, v, model, spring_rest, np.full(len(x), 1e-6), np.zeros(1), 12.3, 10.0, 1e-6,
                              np.zeros((model.n_springs, st.SPRING_TERMS)), f)
        return f

    def power():
        from bubble_ros.core.spectral import power_lambda_max, start_vector
        p = start_vector(len(x))
        lam = power_lambda_max(x, model.ring_ptr, model.ring_nbr, rest, E, model.inv_mass, p, 6)
        return np.concatenate([p, [[lam, 0.0, 0.0]]])

    for fn in (springs, area, integrate, implicit, film_springs, power):
        one = with_threads(1, fn)
        two = with_threads(2, fn)
        assert np.all(np.isfinite(one))
        assert one.tobytes() == two.tobytes(), fn.__name__   # same machine, same inputs: same bits


def test_per_spring_pass_gives_the_bits_of_the_per_vertex_pass(film):
    """film_spring_forces (each root once per spring, then gathered) equals spring_forces with E = Eq. 4 bit for
    bit, a collapsed spring (zero length: no force) included, in a young and an old film."""
    model, x, v, _, _ = film
    rng = np.random.default_rng(11)
    xs = x.copy()
    s = model.n_springs // 2
    xs[model.spring_j[s]] = xs[model.spring_i[s]]            # one collapsed spring
    spring_rest = model.rest_length * rng.uniform(0.8, 1.0, size=model.n_springs)
    thickness = rng.uniform(0.2e-6, 3e-6, size=len(x))
    params = st.parse_params({})
    for age in (0.0, 100.0):
        E = st.elasticity(thickness, age, params)
        want = np.ones_like(x)                                  # both add into f
        st.spring_forces(xs, v, model.ring_ptr, model.ring_nbr, spring_rest[model.ring_spring], E, 1e-6, want)
        got = np.ones_like(x)
        st.film_spring_forces(xs, v, model, spring_rest, thickness, np.array([age]), params.w_E,
                              params.marangoni_lifetime, 1e-6, np.zeros((model.n_springs, st.SPRING_TERMS)), got)
        assert np.all(np.isfinite(got))
        assert got.tobytes() == want.tobytes()


def test_serial_python_and_parallel_spring_kernel_agree(film):
    model, x, v, E, rest = film
    f_par = np.zeros_like(x)
    f_py = np.zeros_like(x)
    st.spring_forces(x, v, model.ring_ptr, model.ring_nbr, rest, E, 1e-6, f_par)
    st.spring_forces.py_func(x, v, model.ring_ptr, model.ring_nbr, rest, E, 1e-6, f_py)
    np.testing.assert_allclose(f_par, f_py, rtol=0, atol=1e-14 * np.abs(f_py).max())


def test_zero_force_at_rest_length():
    x, tri, border = grid_film(n=7, jitter=0.3, seed=2)
    model = make_model(x, tri, border)
    E = np.full(len(x), 0.06)
    f = np.zeros_like(x)
    st.spring_forces(x, np.zeros_like(x), model.ring_ptr, model.ring_nbr, model.ring_rest, E, 1e-6, f)
    assert np.abs(f).max() <= 1e-15 * 0.06 * model.ring_rest.max()


def test_newton_third_law_with_uniform_elasticity(film):
    model, x, v, _, rest = film
    E = np.full(len(x), 0.07)
    f = np.zeros_like(x)
    st.spring_forces(x, v, model.ring_ptr, model.ring_nbr, rest, E, 2e-6, f)
    assert np.abs(f).max() > 1e-6
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-13 * np.abs(f).sum())
    torque = np.cross(x, f).sum(axis=0)
    np.testing.assert_allclose(torque, 0.0, atol=1e-12 * np.abs(np.cross(x, f)).sum())


@pytest.mark.parametrize("seed", range(5))
def test_damping_never_adds_energy(film, seed):
    model, x, _, _, rest = film
    v = np.random.default_rng(seed).normal(0.0, 1.0, size=x.shape)
    f = np.zeros_like(x)
    st.spring_forces(x, v, model.ring_ptr, model.ring_nbr, rest, np.zeros(len(x)), 1e-4, f)
    power = float(np.sum(f * v))
    assert power < 0.0
    # a velocity-only damping substep cannot raise the kinetic energy
    inv_mass = np.full(len(x), 1.0 / 1e-7)
    h = 0.5 * max_stable_step(0.0, st.valence_damping_rate(model.ring_ptr, inv_mass, 1e-4))
    xs, vs = x.copy(), v.copy()
    symplectic_euler(xs, vs, f, inv_mass, h)
    assert np.sum(vs**2) <= np.sum(v**2)


def test_area_tension_is_minus_two_gamma_area_gradient(film):
    model, x, _, _, _ = film
    gamma = 0.03
    f = np.zeros_like(x)
    area_tension.area_tension_forces(x, model.triangles, model.vt_ptr, model.vt_tri, gamma, f)

    def area(y):
        t = model.triangles
        return 0.5 * np.linalg.norm(np.cross(y[t[:, 1]] - y[t[:, 0]], y[t[:, 2]] - y[t[:, 0]]), axis=1).sum()

    eps = 1e-7
    for i in (0, 17, 40, 60):
        for c in range(3):
            xp, xm = x.copy(), x.copy()
            xp[i, c] += eps
            xm[i, c] -= eps
            grad = (area(xp) - area(xm)) / (2 * eps)
            assert f[i, c] == pytest.approx(-2 * gamma * grad, rel=1e-5, abs=1e-10)


def test_area_tension_matches_cotangent_one_ring():
    x, tri, border = grid_film(n=7, jitter=0.05, seed=4)
    model = make_model(x, tri, border)
    y = x.copy()
    y[:, 2] = 0.01 * np.sin(20 * y[:, 0]) * np.cos(30 * y[:, 1])
    f = np.zeros_like(y)
    area_tension.area_tension_forces(y, model.triangles, model.vt_ptr, model.vt_tri, 0.05, f)
    k = area_tension.cotangent_ring_stiffness(y, model.triangles, model.vt_ptr, model.vt_tri,
                                              model.ring_ptr, model.ring_nbr, 0.05)
    interior = np.setdiff1d(np.arange(len(x)), border)
    rows = np.repeat(np.arange(len(x)), np.diff(model.ring_ptr))
    assert np.all(k[np.isin(rows, interior)] > 0)        # no clamping on this mesh
    cot = np.zeros_like(y)
    np.add.at(cot, rows, k[:, None] * (y[model.ring_nbr] - y[rows]))
    assert np.abs(f[interior]).max() > 1e-4
    np.testing.assert_allclose(f[interior], cot[interior], rtol=0, atol=1e-12 * np.abs(f).max())


def test_elasticity_values_units_and_switch():
    p = st.Params()
    e = np.array([1e-6])
    marangoni = st.elasticity(e, 0.0, p)[0]
    gibbs = st.elasticity(e, 20.0, p)[0]
    assert marangoni == pytest.approx(0.025 * 2 * 12.3 * 0.25 / 2.25)      # 0.0683 N/m
    assert gibbs == pytest.approx(0.025 * 4 * 12.3 * 0.25 / 2.25**2)       # 0.0607 N/m
    assert 0.05 < gibbs < marangoni < 0.08                                 # ~ 2 gamma
    # paper form: 2 w_E e k/(e+2k) scaled by ELASTICITY_UNIT / k
    k = st.SURFACTANT_K
    assert marangoni == pytest.approx(st.ELASTICITY_UNIT / k * 2 * p.w_E * 1e-6 * k / (1e-6 + 2 * k))
    bad = st.elasticity(np.array([np.nan, -1.0, np.inf, 0.0, 1.0]), np.array([0.0, 0, 0, 20, 20]), p)
    assert np.all(np.isfinite(bad)) and np.all(bad >= 0) and bad.max() <= 2 * 13 * st.ELASTICITY_UNIT


@pytest.mark.parametrize("field,value", [("w_E", 11.9), ("w_E", 13.1), ("w_e", 0.01), ("w_e", 0.06),
                                         ("kd", -1.0), ("kd", 1.0), ("rest_fraction", 0.0),
                                         ("w_E", float("nan")), ("w_E", "abc")])
def test_surface_tension_params_reject_out_of_range(field, value):
    with pytest.raises(FilmError, match=field):
        st.parse_params({field: value})


def test_params_reject_unknown_and_area_range():
    with pytest.raises(FilmError, match="unknown"):
        st.parse_params({"stiffness": 1.0})
    with pytest.raises(FilmError, match="gamma"):
        area_tension.parse_params({"gamma": 0.1})
    assert area_tension.build({}, make_model(*grid_film(3))).gamma == 0.03   # exact: physics.gamma's default literal


def test_substeps_satisfy_the_bound_and_are_minimal():
    for omega_sq, damping in [(0.0, 0.0), (1e6, 0.0), (2.3e7, 40.0), (0.0, 5e3), (1e9, 1e4)]:
        n = substeps_for(0.02, omega_sq, damping, 0.8)
        h = 0.02 / n
        assert h * h * omega_sq + 2 * h * damping < 4 * 0.64
        if n > 1:
            hp = 0.02 / (n - 1)
            assert hp * hp * omega_sq + 2 * hp * damping >= 4 * 0.64


def test_substeps_report_clamping():
    plan = substep_plan(0.02, 1e14, 0.0, max_substeps=100)
    assert plan.clamped and plan.n == 100 and plan.required > 100
    with pytest.raises(FilmError, match="max_substeps"):
        substeps_for(0.02, 1e14, 0.0, max_substeps=100)
    assert not substep_plan(0.02, 1e6, 0.0).clamped
    assert substep_plan(0.02, 1e6, 0.0).n < DEFAULT_MAX_SUBSTEPS
    for bad in (float("nan"), -1.0, float("inf")):
        with pytest.raises(FilmError, match="omega_sq"):
            substeps_for(0.02, bad, 0.0)
    assert Integrator("implicit") is Integrator.IMPLICIT


def test_integrators_leave_kinematic_particles_alone(film):
    model, x, v, E, rest = film
    f = np.zeros_like(x)
    st.spring_forces(x, v, model.ring_ptr, model.ring_nbr, rest, E, 1e-6, f)
    f[model.boundary] = np.inf            # even a bad force on the wire does not leak
    b = model.boundary
    xs, vs = x.copy(), v.copy()
    symplectic_euler(xs, vs, f, model.inv_mass, 1e-4)
    assert np.array_equal(vs[b], v[b]) and np.array_equal(xs[b], x[b])   # exact: never touched
    f[b] = 0.0
    for h in (0.02, 1e-3):
        xs, vs = x.copy(), v.copy()
        k = st.symmetric_ring_stiffness(model.ring_ptr, model.ring_nbr, E)
        implicit_euler(xs, vs, f, model.mass, model.inv_mass, model.ring_ptr, model.ring_nbr, rest, k, 1e-6, h)
        assert np.array_equal(xs[b], x[b]) and np.array_equal(vs[b], v[b])   # exact: never touched
        free = model.inv_mass > 0
        assert np.all(np.isfinite(xs)) and not np.array_equal(xs[free], x[free])


def test_implicit_matches_explicit_for_a_small_step(film):
    """As h -> 0 one Newton step of implicit Euler agrees with semi-implicit Euler to O(h²)."""
    model, x, v, E, rest = film
    k = st.symmetric_ring_stiffness(model.ring_ptr, model.ring_nbr, E)
    errors = []
    for h in (1e-6, 5e-7):
        f = np.zeros_like(x)
        st.spring_forces(x, v, model.ring_ptr, model.ring_nbr, rest, E, 1e-7, f)
        xe, ve = x.copy(), v.copy()
        symplectic_euler(xe, ve, f, model.inv_mass, h)
        xi, vi = x.copy(), v.copy()
        implicit_euler(xi, vi, f, model.mass, model.inv_mass, model.ring_ptr, model.ring_nbr, rest, k, 1e-7, h,
                       tolerance=1e-13)
        errors.append(np.abs(vi - ve).max() / np.abs(ve - v).max())
    assert errors[0] < 0.05 and errors[1] < 0.6 * errors[0]


def numeric_stiffness(model, x, fn):
    """Dense -df/dx by central differences of a force function (3N x 3N)."""
    n = 3 * len(x)
    K = np.zeros((n, n))
    eps = 1e-8
    for a in range(n):
        xp, xm = x.copy(), x.copy()
        xp.flat[a] += eps
        xm.flat[a] -= eps
        K[:, a] = -(fn(xp) - fn(xm)).ravel() / (2 * eps)
    return K


@pytest.mark.parametrize("effect", ["springs", "area"])
def test_gershgorin_bound_covers_the_true_highest_frequency(effect):
    x, tri, border = grid_film(n=6, size=0.05, jitter=0.3, seed=5)
    model = make_model(x, tri, border)
    rng = np.random.default_rng(1)
    y = np.ascontiguousarray(x * 1.15)
    y[:, 2] = rng.normal(0.0, 1e-3, size=len(x))
    E = rng.uniform(0.05, 0.07, size=len(x))
    rest = model.ring_rest * 0.9

    def forces(z):
        f = np.zeros_like(z)
        if effect == "springs":
            st.spring_forces(z, np.zeros_like(z), model.ring_ptr, model.ring_nbr, rest, E, 0.0, f)
        else:
            area_tension.area_tension_forces(z, model.triangles, model.vt_ptr, model.vt_tri, 0.03, f)
        return f

    if effect == "springs":
        bound = st.spring_omega_sq(y, model.ring_ptr, model.ring_nbr, rest, E, model.inv_mass)
    else:
        bound = area_tension.area_omega_sq(y, model.triangles, model.vt_ptr, model.vt_tri, 0.03, model.inv_mass)
    free = np.repeat(model.inv_mass > 0, 3)
    K = numeric_stiffness(model, y, forces)[np.ix_(free, free)]
    w = np.repeat(model.inv_mass, 3)[free]
    true = np.abs(np.linalg.eigvals(w[:, None] * K)).max()
    assert true <= bound <= 6.0 * true


@settings(max_examples=30, deadline=None, derandomize=True)
@given(seed=st_.integers(0, 2**31 - 1), rest_scale=st_.floats(0.3, 2.0), stretch=st_.floats(0.7, 1.3),
       bump=st_.floats(0.0, 5e-3))
def test_block_gershgorin_bound_covers_the_true_highest_frequency_stretched_or_compressed(seed, rest_scale,
                                                                                         stretch, bump):
    """The block bound (exact diagonal blocks, signed geometric stiffness) stays above the true λ_max of M⁻¹K for
    stretched and compressed springs, and never above the scalar Gershgorin bound 2 Σ_j E max(1, |g|)."""
    x, tri, border = grid_film(n=6, size=0.05, jitter=0.3, seed=seed % 1000)
    model = make_model(x, tri, border)
    rng = np.random.default_rng(seed)
    y = np.ascontiguousarray(x * stretch)
    y[:, 2] = rng.normal(0.0, bump + 1e-9, size=len(x))
    E = rng.uniform(0.05, 0.07, size=len(x))
    rest = model.ring_rest * rest_scale

    def forces(z):
        f = np.zeros_like(z)
        st.spring_forces(z, np.zeros_like(z), model.ring_ptr, model.ring_nbr, rest, E, 0.0, f)
        return f

    bound = st.spring_omega_sq(y, model.ring_ptr, model.ring_nbr, rest, E, model.inv_mass)
    free = np.repeat(model.inv_mass > 0, 3)
    K = numeric_stiffness(model, y, forces)[np.ix_(free, free)]
    w = np.repeat(model.inv_mass, 3)[free]
    true = np.abs(np.linalg.eigvals(w[:, None] * K)).max()
    rows = np.repeat(np.arange(len(x)), np.diff(model.ring_ptr))
    length = np.linalg.norm(y[model.ring_nbr] - y[rows], axis=1)
    scalar = np.bincount(rows, weights=E[rows] * np.maximum(1.0, np.abs(length - rest) / length), minlength=len(x))
    assert true <= bound * (1 + 1e-9)
    assert bound <= (2.0 * model.inv_mass * scalar).max() * (1 + 1e-12)


def _unscaled_block_bound(y, model, rest, E, inv_mass):
    """The block bound without the symmetric scaling: max_i E_i inv_m_i (min(row sum of K_ii, Σ‖C_ij‖) + Σ‖C_ij‖)."""
    rows = np.repeat(np.arange(len(y)), np.diff(model.ring_ptr))
    e = y[model.ring_nbr] - y[rows]
    length = np.linalg.norm(e, axis=1)
    u = e / length[:, None]
    g = (length - rest) / length
    blocks = g[:, None, None] * np.eye(3) + (1.0 - g)[:, None, None] * u[:, :, None] * u[:, None, :]
    k_ii = np.zeros((len(y), 3, 3))
    np.add.at(k_ii, rows, blocks)
    off = np.bincount(rows, weights=np.maximum(1.0, np.abs(g)), minlength=len(y))
    diag = np.minimum(np.abs(k_ii).sum(axis=2).max(axis=1), off)
    return float((E * inv_mass * (diag + off)).max())


@settings(max_examples=30, deadline=None, derandomize=True)
@given(seed=st_.integers(0, 2**31 - 1), spread=st_.floats(1.0, 30.0), stretch=st_.floats(0.8, 1.2),
       light=st_.integers(0, 3))
def test_symmetrically_scaled_bound_covers_the_true_highest_frequency_with_uneven_masses(seed, spread, stretch,
                                                                                         light):
    """With masses spread by up to 30× and a few light vertices (seam slivers), the bound (the smaller of the
    unscaled rows and the rows of D^½ L D^½) stays above the true λ_max of M⁻¹K and never above the unscaled one."""
    x, tri, border = grid_film(n=6, size=0.05, jitter=0.3, seed=seed % 1000)
    model = make_model(x, tri, border)
    rng = np.random.default_rng(seed)
    inv_mass = model.inv_mass * rng.uniform(1.0, spread, size=len(x))
    inv_mass[rng.choice(np.flatnonzero(inv_mass > 0), size=light, replace=False)] *= 20.0
    y = np.ascontiguousarray(x * stretch)
    y[:, 2] = rng.normal(0.0, 1e-3, size=len(x))
    E = rng.uniform(0.01, 0.07, size=len(x))
    rest = model.ring_rest

    def forces(z):
        f = np.zeros_like(z)
        st.spring_forces(z, np.zeros_like(z), model.ring_ptr, model.ring_nbr, rest, E, 0.0, f)
        return f

    bound = st.spring_omega_sq(y, model.ring_ptr, model.ring_nbr, rest, E, inv_mass)
    free = np.repeat(inv_mass > 0, 3)
    K = numeric_stiffness(model, y, forces)[np.ix_(free, free)]
    true = np.abs(np.linalg.eigvals(np.repeat(inv_mass, 3)[free][:, None] * K)).max()
    assert true <= bound * (1 + 1e-9)
    assert bound <= _unscaled_block_bound(y, model, rest, E, inv_mass) * (1 + 1e-12)


def test_one_light_vertex_no_longer_sets_the_bound_at_its_neighbours_stiffness():
    """A vertex 20× lighter than the rest (a seam sliver) is a local mode at about its own K_ii/m: the scaled bound
    is at least 30 % below the unscaled one there, and still above the true λ_max."""
    x, tri, border = grid_film(n=6, size=0.05, jitter=0.0)
    model = make_model(x, tri, border)
    inv_mass = model.inv_mass.copy()
    centre = int(np.argmin(np.linalg.norm(x - x.mean(axis=0), axis=1)))
    inv_mass[centre] *= 20.0
    E = np.full(len(x), 0.06)
    bound = st.spring_omega_sq(x, model.ring_ptr, model.ring_nbr, model.ring_rest, E, inv_mass)
    unscaled = _unscaled_block_bound(x, model, model.ring_rest, E, inv_mass)

    def forces(z):
        f = np.zeros_like(z)
        st.spring_forces(z, np.zeros_like(z), model.ring_ptr, model.ring_nbr, model.ring_rest, E, 0.0, f)
        return f

    free = np.repeat(inv_mass > 0, 3)
    K = numeric_stiffness(model, x, forces)[np.ix_(free, free)]
    true = np.abs(np.linalg.eigvals(np.repeat(inv_mass, 3)[free][:, None] * K)).max()
    assert true <= bound <= 0.7 * unscaled


def test_coincident_vertices_and_degenerate_triangles_stay_finite():
    x, tri, border = grid_film(n=5, jitter=0.0)
    model = make_model(x, tri, border)
    y = x.copy()
    y[6] = y[7]                            # a zero-length spring and two zero-area triangles
    E = np.full(len(x), 0.06)
    f = np.zeros_like(y)
    st.spring_forces(y, np.zeros_like(y), model.ring_ptr, model.ring_nbr, model.ring_rest, E, 1e-6, f)
    area_tension.area_tension_forces(y, model.triangles, model.vt_ptr, model.vt_tri, 0.03, f)
    assert np.all(np.isfinite(f))
    for bound in (st.spring_omega_sq(y, model.ring_ptr, model.ring_nbr, model.ring_rest, E, model.inv_mass),
                  area_tension.area_omega_sq(y, model.triangles, model.vt_ptr, model.vt_tri, 0.03, model.inv_mass)):
        assert np.isfinite(bound) and bound > 0
        assert substep_plan(0.02, bound, 0.0).n >= 1


def test_advance_frame_reports_clamping_and_satisfies_the_bound():
    x, tri, border = grid_film(n=6, jitter=0.2)
    model = make_model(x, tri, border)
    state = make_state(model, x * 1.1, 1e-6)
    effect = st.build({"kd": 1e-6}, model)
    omega_sq, damping = effect.omega_sq_bound(model, state), effect.damping_rate(model, state)
    report = advance_frame(model, state, Control(), [effect], 0.02)
    assert not report.clamped and report.substeps >= substep_plan(0.02, omega_sq, damping).n
    assert report.omega_sq >= omega_sq and state.time == pytest.approx(0.02)
    clamped = advance_frame(model, state, Control(), [effect], 0.02, max_substeps=3)
    assert clamped.clamped and clamped.substeps == 3
    implicit = advance_frame(model, state, Control(), [effect], 0.02, integrator=Integrator.IMPLICIT)
    assert implicit.substeps == 1 and implicit.cg_iterations > 0
    assert np.all(np.isfinite(state.x))


def test_frozen_area_form_equals_exact_at_refresh_and_refreshes_only_when_due():
    x, tri, border = grid_film(n=7, jitter=0.05, seed=4)
    model = make_model(x, tri, border)
    state = make_state(model, x, 1e-6)
    state.x[:, 2] = 0.01 * np.sin(20 * x[:, 0]) * np.cos(30 * x[:, 1])
    frozen = area_tension.build({"refresh_s": 0.05}, model)
    exact = area_tension.build({"form": "exact"}, model)
    frozen.omega_sq_bound(model, state)
    f_frozen, f_exact = np.zeros_like(x), np.zeros_like(x)
    frozen.apply(model, state, None, f_frozen, 1e-4)
    exact.apply(model, state, None, f_exact, 1e-4)
    interior = np.setdiff1d(np.arange(len(x)), border)
    np.testing.assert_allclose(f_frozen[interior], f_exact[interior], atol=1e-12 * np.abs(f_exact).max())
    k0 = frozen.ring_k.copy()
    state.x[:, 2] *= 2.0
    state.time = 0.03
    frozen.omega_sq_bound(model, state)
    assert np.array_equal(frozen.ring_k, k0)          # not due yet (exact: the cached stiffness kept)
    state.time = 0.05
    frozen.apply(model, state, None, f_frozen, 1e-4)
    assert np.array_equal(frozen.ring_k, k0)          # apply never refreshes
    frozen.omega_sq_bound(model, state)
    assert not np.array_equal(frozen.ring_k, k0)
    with pytest.raises(FilmError, match="form"):
        area_tension.parse_params({"form": "paper"})
