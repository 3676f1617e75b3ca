"""Hard cases: with the substep bound the film stays finite and its energy bounded; without it, it
explodes; implicit Euler is stable at the full frame step and damps modes by 1/sqrt(1 + h²ω²)."""
from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as hs
from scipy.linalg import eigh

from bubble_ros.core.effects import area_tension, surface_tension as st
from bubble_ros.core.integrate import implicit_euler, substep_plan
from film_mesh_builders import (  # noqa: F401 (one_numba_thread is an autouse fixture)
    barycentric_areas,
    disc_film,
    grid_film,
    make_model,
    make_state,
    one_numba_thread,
    run_frame,
    sliver_film,
)

FRAME = 0.02


def film_case(mesh=grid_film, w_e=0.03, thickness=None, age=0.0, stretch=1.2, seed=0, **mesh_args):
    """A film whose particles carry w_e mm^3 of liquid each (or a uniform thickness), stretched and rippled."""
    x, tri, border = mesh(**mesh_args)
    area = barycentric_areas(x, tri)
    water = thickness * area if thickness is not None else np.full(len(x), st.water_per_particle(w_e))
    model = make_model(x, tri, border, water=water)
    state = make_state(model, x * stretch, water / area, age)
    state.x[:, 2] += np.random.default_rng(seed).normal(0.0, 2e-3, size=len(x))
    state.x[border, 2] = 0.0
    return model, state


def energy(effect, model, state) -> float:
    """Kinetic + potential of the film for the spring or the area model (free particles)."""
    free = model.inv_mass > 0
    kinetic = 0.5 * float(np.sum(model.mass[free, None] * state.v[free] ** 2))
    if isinstance(effect, st.SurfaceTension):
        E = effect.elasticity_of(model, state)
        rows = np.repeat(np.arange(model.n_particles), np.diff(model.ring_ptr))
        length = np.linalg.norm(state.x[model.ring_nbr] - state.x[rows], axis=1)
        return kinetic + 0.25 * float(np.sum(E[rows] * (length - effect.ring_rest) ** 2))
    t = model.triangles
    x = state.x
    area = 0.5 * np.linalg.norm(np.cross(x[t[:, 1]] - x[t[:, 0]], x[t[:, 2]] - x[t[:, 0]]), axis=1).sum()
    return kinetic + 2.0 * effect.gamma * float(area)


def area_floor(model, state, effect) -> float:
    """Energy of the flat film spanning the (fixed) boundary: the area model's minimum."""
    flat = state.x.copy()
    flat[:, 2] = 0.0
    t = model.triangles
    area = 0.5 * np.linalg.norm(np.cross(flat[t[:, 1]] - flat[t[:, 0]], flat[t[:, 2]] - flat[t[:, 0]]),
                                axis=1).sum()
    return 2.0 * effect.gamma * float(area) if isinstance(effect, area_tension.AreaTension) else 0.0


def assert_bounded(effect, model, state, frames=5, substeps=None, factor=10.0) -> int:
    """Run frames; positions stay finite and the energy above its floor stays within factor of the start
    (symplectic Euler's energy oscillates by up to (1 + hω/2)/(1 - hω/2) ≈ 5 in a mode at hω = 1.4)."""
    floor = area_floor(model, state, effect)
    start = energy(effect, model, state) - floor
    assert start > 0
    used = 0
    for _ in range(frames):
        used = max(used, run_frame(model, state, [effect], FRAME, substeps))
        assert np.all(np.isfinite(state.x)) and np.all(np.isfinite(state.v))
        assert energy(effect, model, state) - floor <= factor * start
    return used


def blows_up(effect, model, state, frames=5, substeps=1) -> bool:
    """True if the film goes non-finite or its energy grows a million-fold."""
    floor = area_floor(model, state, effect)
    start = energy(effect, model, state) - floor
    with np.errstate(all="ignore"):
        for _ in range(frames):
            run_frame(model, state, [effect], FRAME, substeps)
            e = energy(effect, model, state) - floor
            if not np.isfinite(e) or e > 1e6 * start:
                return True
    return False


SPRING_CORNERS = list(itertools.product((12.0, 13.0), (0.02, 0.05), (0.0, 1e-4), (0.0, 20.0)))


@pytest.mark.parametrize("w_E,w_e,kd,age", SPRING_CORNERS)
def test_spring_model_stable_at_every_table2_corner(w_E, w_e, kd, age):
    model, state = film_case(w_e=w_e, age=age, n=7)
    effect = st.build({"w_E": w_E, "w_e": w_e, "kd": kd}, model)
    assert_bounded(effect, model, state)


@pytest.mark.parametrize("gamma,w_e", list(itertools.product((0.02, 0.08), (0.02, 0.05))))
def test_area_model_stable_at_every_corner(gamma, w_e):
    model, state = film_case(w_e=w_e, n=7)
    effect = area_tension.build({"gamma": gamma}, model)
    assert_bounded(effect, model, state, frames=15)


def test_exact_area_form_stable_with_the_bound_for_small_ripples():
    model, state = film_case(w_e=0.02, n=7)
    state.x[:, 2] *= 0.05                                  # 0.1 mm ripples: linear regime
    effect = area_tension.build({"form": "exact"}, model)
    assert_bounded(effect, model, state, frames=10, factor=3.0)


@pytest.mark.parametrize("make", [lambda m: st.build({}, m), lambda m: area_tension.build({"gamma": 0.08}, m)])
def test_thinnest_film_fastest_waves(make):
    model, state = film_case(thickness=0.1e-6, n=7)
    effect = make(model)
    used = assert_bounded(effect, model, state)
    assert used > 10                                  # the bound really asked for many substeps
    model, state = film_case(thickness=0.1e-6, n=7)
    assert blows_up(make(model), model, state)        # and one step per frame explodes


def jerk(model, state, offset):
    """Move the wire (kinematic particles) by a large step in one frame."""
    state.x[model.boundary] += offset


@pytest.mark.parametrize("which", ["springs", "area"])
def test_wand_jerk_stays_bounded(which):
    model, state = film_case(w_e=0.02, n=7, stretch=1.0)
    effect = st.build({"kd": 1e-7}, model) if which == "springs" else area_tension.build({}, model)
    run_frame(model, state, [effect])
    jerk(model, state, np.array([0.05, 0.0, 0.3]))   # 30 cm in one frame (15 m/s) on a 12 cm film
    # the frozen cotangent form exchanges energy at its weight refreshes: bounded, not conserved
    assert_bounded(effect, model, state, frames=10, factor=10.0 if which == "springs" else 20.0)
    assert np.abs(state.x).max() < 1.5


def test_very_high_damping_needs_its_term_in_the_bound():
    model, state = film_case(w_e=0.02, n=7)
    effect = st.build({"kd": 1e-4, "w_E": 13.0}, model)
    omega_sq = effect.omega_sq_bound(model, state)
    damping = effect.damping_rate(model, state)
    with_damping = substep_plan(FRAME, omega_sq, damping).n
    without = substep_plan(FRAME, omega_sq, 0.0).n
    assert with_damping > 5 * without
    assert_bounded(effect, model, state, frames=2)
    model, state = film_case(w_e=0.02, n=7)
    assert blows_up(effect, model, state, frames=2, substeps=without)


@pytest.mark.parametrize("which", ["springs", "area"])
def test_slivers_and_tiny_triangles(which):
    model, state = film_case(mesh=sliver_film, w_e=0.03)
    effect = st.build({}, model) if which == "springs" else area_tension.build({}, model)
    plan = substep_plan(FRAME, effect.omega_sq_bound(model, state), effect.damping_rate(model, state))
    assert not plan.clamped
    assert_bounded(effect, model, state, frames=3)


def test_without_the_bound_a_frame_step_explodes():
    for make in (lambda m: st.build({"w_E": 13.0, "w_e": 0.02}, m), lambda m: area_tension.build({}, m)):
        model, state = film_case(w_e=0.02, n=7)
        effect = make(model)
        assert substep_plan(FRAME, effect.omega_sq_bound(model, state), 0.0).n > 1
        assert blows_up(effect, model, state, substeps=1)


# ---------------------------------------------------------------- implicit Euler at h = 0.02


def implicit_frames(effect, model, state, frames):
    """Implicit Euler, one Newton step per frame, no substeps; returns the CG reports."""
    reports = []
    for _ in range(frames):
        f = np.zeros_like(state.x)
        effect.apply(model, state, None, f, FRAME)
        jac = effect.jacobian(model, state)
        reports.append(implicit_euler(state.x, state.v, f, model.mass, model.inv_mass, model.ring_ptr,
                                      model.ring_nbr, jac.ring_rest, jac.ring_k, jac.kd, FRAME))
        assert np.all(np.isfinite(state.x)) and np.all(np.isfinite(state.v))
    return reports


@pytest.mark.parametrize("which", ["springs", "area"])
def test_implicit_stable_at_frame_step_through_a_jerk(which):
    model, state = film_case(thickness=0.1e-6, n=7)
    effect = st.build({"w_E": 13.0, "kd": 1e-4}, model) if which == "springs" \
        else area_tension.build({"gamma": 0.08}, model)
    floor = area_floor(model, state, effect)
    start = energy(effect, model, state) - floor
    implicit_frames(effect, model, state, 3)
    jerk(model, state, np.array([0.0, 0.05, 0.3]))
    after = energy(effect, model, state) - floor
    reports = implicit_frames(effect, model, state, 10)
    assert energy(effect, model, state) - floor <= max(start, after)
    assert all(r.iterations <= 100 for r in reports)
    assert np.abs(state.x).max() < 1.0


def transverse_modes(model, x, rest, E):
    """Generalised eigenpairs (ω², M-orthonormal shapes) of the flat pretensioned film's z motion."""
    free = np.nonzero(model.inv_mass > 0)[0]
    K = np.zeros((len(free), len(free)))
    eps = 1e-9
    for col, i in enumerate(free):
        f = np.zeros_like(x)
        y = x.copy()
        y[i, 2] = eps
        st.spring_forces(y, np.zeros_like(y), model.ring_ptr, model.ring_nbr, rest, E, 0.0, f)
        K[:, col] = -f[free, 2] / eps
    K = 0.5 * (K + K.T)
    w2, phi = eigh(K, np.diag(model.mass[free]))
    return free, w2, phi


@pytest.mark.parametrize("mode", [0, 5])
def test_implicit_damps_a_mode_by_the_implicit_euler_factor(mode):
    x, tri, rim = disc_film(0.05, rings=6)
    model = make_model(x, tri, rim, thickness=1e-6)
    k = area_tension.cotangent_ring_stiffness(x, model.triangles, model.vt_ptr, model.vt_tri,
                                              model.ring_ptr, model.ring_nbr, 0.03)
    E = st.elasticity(np.full(len(x), 1e-6), 0.0, st.Params())
    rows = np.repeat(np.arange(len(x)), np.diff(model.ring_ptr))
    rest = model.ring_rest * (1.0 - k / E[rows])
    free, w2, phi = transverse_modes(model, x, rest, E)
    state = make_state(model, x, 1e-6)
    state.x[free, 2] = 1e-6 * phi[:, mode] / np.abs(phi[:, mode]).max()
    m = model.mass[free]
    omega = np.sqrt(w2[mode])

    def amplitude():
        q = phi[:, mode] @ (m * state.x[free, 2])
        qdot = phi[:, mode] @ (m * state.v[free, 2])
        return np.hypot(omega * q, qdot)

    a0 = amplitude()
    factor = 1.0 / np.sqrt(1.0 + (FRAME * omega) ** 2)
    assert factor < 0.5                                  # a frame-sized step really is stiff here
    ratios = []
    for _ in range(2):
        before = amplitude()
        f = np.zeros_like(state.x)
        st.spring_forces(state.x, state.v, model.ring_ptr, model.ring_nbr, rest, E, 0.0, f)
        implicit_euler(state.x, state.v, f, model.mass, model.inv_mass, model.ring_ptr, model.ring_nbr, rest,
                       np.ascontiguousarray(E[rows]), 0.0, FRAME, tolerance=1e-12)
        ratios.append(amplitude() / before)
    np.testing.assert_allclose(ratios, factor, rtol=1e-4)     # measured: equal to ~1e-15
    assert amplitude() < a0


# ---------------------------------------------------------------- random parameters never give NaN


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(w_E=hs.floats(12.0, 13.0), w_e=hs.floats(0.02, 0.05), kd=hs.floats(0.0, 1e-4),
       age=hs.floats(0.0, 30.0), gamma=hs.floats(0.02, 0.08), thickness=hs.floats(0.1e-6, 10e-6),
       seed=hs.integers(0, 1000), area_model=hs.booleans())
def test_random_parameters_never_give_nan(w_E, w_e, kd, age, gamma, thickness, seed, area_model):
    model, state = film_case(thickness=thickness, age=age, seed=seed, n=5)
    effect = area_tension.build({"gamma": gamma}, model) if area_model \
        else st.build({"w_E": w_E, "w_e": w_e, "kd": kd}, model)
    for _ in range(2):
        run_frame(model, state, [effect])
        assert np.all(np.isfinite(state.x)) and np.all(np.isfinite(state.v))
        assert np.abs(state.x).max() < 1.0
