"""Power-iteration bound of the springs: a lower estimate of the true λ_max that, times its margin, covers
it and stays ≤ Gershgorin; with it the stability hard cases stay bounded at fewer substeps."""
from __future__ import annotations

import numpy as np
import pytest

from bubble_ros.core.effects import surface_tension as st
from bubble_ros.core.integrate import substep_plan
from bubble_ros.core.spectral import power_lambda_max, start_vector
from film_mesh_builders import grid_film, make_model, one_numba_thread  # noqa: F401 (autouse fixture)
from test_core_kernels import numeric_stiffness
from test_core_stability import FRAME, SPRING_CORNERS, assert_bounded, blows_up, film_case, jerk

POWER = {"bound": "power"}


def dense_lambda_max(model, y, rest, E) -> float:
    """Largest |eigenvalue| of M⁻¹K from finite differences of spring_forces (free particles)."""
    def forces(z):
        f = np.zeros_like(z)
        st.spring_forces(z, np.zeros_like(z), model.ring_ptr, model.ring_nbr, rest, E, 0.0, f)
        return f
    free = np.repeat(model.inv_mass > 0, 3)
    K = numeric_stiffness(model, y, forces)[np.ix_(free, free)]
    w = np.repeat(model.inv_mass, 3)[free]
    return float(np.linalg.eigvals(w[:, None] * K).real.max())


@pytest.mark.parametrize("rest_scale,seed", [(0.9, 5), (1.0, 6), (1.1, 7)])
def test_power_estimate_converges_to_the_true_lambda_max_from_below(rest_scale, seed):
    """Stretched (0.9), at rest (1.0) and partly compressed (1.1) springs on a jittered rippled grid."""
    x, tri, border = grid_film(n=6, size=0.05, jitter=0.3, seed=seed)
    model = make_model(x, tri, border)
    rng = np.random.default_rng(seed)
    y = np.ascontiguousarray(x * 1.1)
    y[:, 2] = rng.normal(0.0, 1e-3, size=len(x))
    E = rng.uniform(0.05, 0.07, size=len(x))
    rest = model.ring_rest * rest_scale
    true = dense_lambda_max(model, y, rest, E)
    gershgorin = st.spring_omega_sq(y, model.ring_ptr, model.ring_nbr, rest, E, model.inv_mass)
    p = start_vector(len(x))
    few = power_lambda_max(y, model.ring_ptr, model.ring_nbr, rest, E, model.inv_mass, p, 8)
    many = power_lambda_max(y, model.ring_ptr, model.ring_nbr, rest, E, model.inv_mass, p, 400)
    assert few <= many * (1 + 1e-12)
    assert many <= true * (1 + 1e-9)          # a Rayleigh quotient of a PSD majorant: never above λ_max
    assert many >= 0.97 * true                # converged (compressed springs only lower the true value)
    assert 1.15 * few >= true                 # the default margin covers 8 cold iterations here
    assert 1.15 * many <= gershgorin          # and is tighter than Gershgorin


def test_bound_is_at_most_gershgorin_and_fresh_after_a_topology_change():
    model, state = film_case(n=9)
    power = st.build(POWER, model)
    gersh = st.build({}, model)
    g = gersh.omega_sq_bound(model, state)
    b = [power.omega_sq_bound(model, state) for _ in range(5)]
    assert all(0.0 < v <= g for v in b)
    assert b[-1] >= b[0] * (1 - 1e-12)          # warm start only improves the estimate
    power.rebuild(model)                         # new topology: cold iterations again, same kind of value
    assert power.omega_sq_bound(model, state) == pytest.approx(b[-1], rel=0.05)


def substeps(effect, model, state) -> int:
    return substep_plan(FRAME, effect.omega_sq_bound(model, state), effect.damping_rate(model, state)).n


@pytest.mark.parametrize("w_E,w_e,kd,age", SPRING_CORNERS)
def test_power_bound_stable_at_every_table2_corner(w_E, w_e, kd, age):
    model, state = film_case(w_e=w_e, age=age, n=7)
    params = {"w_E": w_E, "w_e": w_e, "kd": kd}
    n_power = substeps(st.build(dict(params, **POWER), model), model, state)
    n_gersh = substeps(st.build(params, model), model, state)
    assert n_power <= n_gersh
    assert_bounded(st.build(dict(params, **POWER), model), model, state)


@pytest.mark.parametrize("safety", [0.8, 0.9])
def test_power_bound_thinnest_film_and_jerk_at_high_safety(safety):
    from film_mesh_builders import run_frame
    model, state = film_case(thickness=0.1e-6, n=7)
    effect = st.build(POWER, model)
    used = 0
    for _ in range(5):
        used = max(used, run_frame(model, state, [effect], FRAME, None, safety))
        assert np.all(np.isfinite(state.x))
    assert used > 5
    model, state = film_case(w_e=0.02, n=7, stretch=1.0)
    effect = st.build(dict(POWER, kd=1e-7), model)
    run_frame(model, state, [effect], FRAME, None, safety)
    jerk(model, state, np.array([0.05, 0.0, 0.3]))
    for _ in range(10):
        run_frame(model, state, [effect], FRAME, None, safety)
        assert np.all(np.isfinite(state.x)) and np.abs(state.x).max() < 1.5


def test_power_bound_slivers_and_high_damping():
    model, state = film_case(mesh=__import__("film_mesh_builders").sliver_film, w_e=0.03)
    effect = st.build(POWER, model)
    assert substeps(effect, model, state) <= substeps(st.build({}, model), model, state)
    assert_bounded(effect, model, state, frames=3)
    model, state = film_case(w_e=0.02, n=7)
    effect = st.build(dict(POWER, kd=1e-4, w_E=13.0), model)
    assert_bounded(effect, model, state, frames=2)


def test_without_margin_and_with_one_substep_it_still_explodes():
    """The tighter bound is not vacuous: one step per frame on the same film explodes."""
    model, state = film_case(w_e=0.02, n=7)
    effect = st.build(dict(POWER, w_E=13.0), model)
    assert substeps(effect, model, state) > 1
    assert blows_up(effect, model, state, substeps=1)


def test_power_bound_params_are_checked():
    from bubble_ros.core.errors import FilmError
    model, _ = film_case(n=5)
    for bad in ({"bound": "exact"}, {"power_margin": 0.9}, {"power_iterations": 0}, {"power_iterations": 2.5}):
        with pytest.raises(FilmError, match="surface_tension"):
            st.build(bad, model)
