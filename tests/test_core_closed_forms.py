"""Closed forms from docs/physics-references: circular membrane fundamental, Young-Laplace."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.special import j0

from _effect_meshes import icosphere
from bubble_ros.apps import accuracy_cases
from bubble_ros.apps.accuracy_cases import membrane_f01
from bubble_ros.core.effects import area_tension, surface_tension as st
from bubble_ros.core.integrate import substep_plan, symplectic_euler
from film_mesh_builders import RHO_WATER, disc_film, make_model, make_state, one_numba_thread  # noqa: F401 (one_numba_thread is an autouse fixture)

GAMMA = 0.03
THICKNESS = 1e-6
RADIUS = 0.05
J01 = 2.4048


def fundamental_hz() -> float:
    """Vacuum f_01 = j_01/(2 pi a) sqrt(2 gamma/(rho e)): 59.3 Hz for a = 5 cm, e = 1 um."""
    return membrane_f01(RADIUS, THICKNESS, GAMMA)


def measured_hz(z: np.ndarray, h: float) -> float:
    """Frequency from upward zero crossings (linearly interpolated) of a sampled signal."""
    hz = accuracy_cases.measured_hz(z, np.arange(len(z)) * h)
    assert np.isfinite(hz)                                  # at least 3 upward crossings
    return hz


def pretensioned_springs(model, x):
    """Spring rest lengths giving each edge the tension gamma (cot a + cot b) l of the film."""
    k = area_tension.cotangent_ring_stiffness(x, model.triangles, model.vt_ptr, model.vt_tri,
                                              model.ring_ptr, model.ring_nbr, GAMMA)
    E = st.elasticity(np.full(len(x), THICKNESS), 0.0, st.Params())
    rows = np.repeat(np.arange(len(x)), np.diff(model.ring_ptr))
    rest = model.ring_rest * (1.0 - k / E[rows])
    assert rest.min() > 0.0
    return E, rest


def simulate_centre(model, state, forces, omega_sq, periods=4.0):
    """Semi-implicit Euler with the bound's substep; returns (centre z samples, h)."""
    h = substep_plan(0.02, omega_sq, 0.0).h
    steps = int(periods / fundamental_hz() / h)
    centre = int(np.argmin(np.hypot(state.x[:, 0], state.x[:, 1])))
    f = np.zeros_like(state.x)
    z = np.empty(steps)
    for n in range(steps):
        f[:] = 0.0
        forces(state, f)
        symplectic_euler(state.x, state.v, f, model.inv_mass, h)
        z[n] = state.x[centre, 2]
    return z, h


@pytest.fixture(scope="module")
def disc():
    x, tri, rim = disc_film(RADIUS, rings=8)
    model = make_model(x, tri, rim, thickness=THICKNESS)
    return x, model


def excited_state(model, x):
    state = make_state(model, x, THICKNESS)
    state.x[:, 2] = 1e-5 * j0(J01 * np.hypot(x[:, 0], x[:, 1]) / RADIUS)
    return state


def test_membrane_fundamental_with_area_tension(disc):
    x, model = disc
    state = excited_state(model, x)
    effect = area_tension.build({"gamma": GAMMA}, model)
    z, h = simulate_centre(model, state, lambda s, f: effect.apply(model, s, None, f, 0.0),
                           effect.omega_sq_bound(model, state))
    assert measured_hz(z, h) == pytest.approx(fundamental_hz(), rel=0.02)
    assert fundamental_hz() == pytest.approx(59.3, abs=0.05)


def test_membrane_fundamental_with_pretensioned_springs(disc):
    x, model = disc
    state = excited_state(model, x)
    E, rest = pretensioned_springs(model, x)

    def forces(s, f):
        st.spring_forces(s.x, s.v, model.ring_ptr, model.ring_nbr, rest, E, 0.0, f)

    omega_sq = st.spring_omega_sq(state.x, model.ring_ptr, model.ring_nbr, rest, E, model.inv_mass)
    z, h = simulate_centre(model, state, forces, omega_sq)
    assert measured_hz(z, h) == pytest.approx(fundamental_hz(), rel=0.02)
    assert np.abs(state.x[:, :2] - x[:, :2]).max() < 1e-6     # flat pretension is in in-plane equilibrium


def test_paper_springs_at_rest_length_carry_no_tension(disc):
    """Rest length = initial length (the paper) gives a slack film: no linear restoring force at all."""
    x, model = disc
    state = excited_state(model, x)
    E = st.elasticity(np.full(len(x), THICKNESS), 0.0, st.Params())
    f = np.zeros_like(x)
    st.spring_forces(state.x, state.v, model.ring_ptr, model.ring_nbr, model.ring_rest, E, 0.0, f)
    g = np.zeros_like(x)
    area_tension.area_tension_forces(state.x, model.triangles, model.vt_ptr, model.vt_tri, GAMMA, g)
    assert np.abs(f[:, 2]).max() < 1e-3 * np.abs(g[:, 2]).max()


def pressure_forces(x, tri, dp):
    """f_i = dP grad_i V = dP/3 Σ_t A_t n_t over the triangles of vertex i (outward triangles)."""
    an = 0.5 * np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]])
    f = np.zeros_like(x)
    for c in range(3):
        np.add.at(f, tri[:, c], dp * an / 3.0)
    return f


def young_laplace_residuals(radius: float, level: int, dp: float) -> tuple[float, np.ndarray]:
    """(net radial force / total radial tension, per-vertex radial force / its radial tension)."""
    x, tri = icosphere(subdivisions=level, radius=radius)
    model = make_model(x, tri, np.zeros(0, dtype=np.int32))
    tension = np.zeros_like(x)
    area_tension.area_tension_forces(x, model.triangles, model.vt_ptr, model.vt_tri, GAMMA, tension)
    np.testing.assert_allclose(tension.sum(axis=0), 0.0, atol=1e-12 * np.abs(tension).sum())
    rhat = x / np.linalg.norm(x, axis=1, keepdims=True)
    radial_tension = np.sum(tension * rhat, axis=1)
    radial = np.sum((tension + pressure_forces(x, tri, dp)) * rhat, axis=1)
    return float(radial.sum() / np.abs(radial_tension).sum()), radial / np.abs(radial_tension)


@pytest.mark.parametrize("radius", [0.5, 0.02])
def test_young_laplace_sphere_equilibrium(radius):
    dp = 4 * GAMMA / radius                                 # 0.24 Pa at R = 0.5 m, 6 Pa at 2 cm
    net, per_vertex = young_laplace_residuals(radius, 3, dp)
    assert abs(net) < 0.01
    assert np.median(np.abs(per_vertex)) < 0.01
    assert np.abs(per_vertex).max() < 0.15                  # the 12 valence-5 vertices: 13 %
    assert young_laplace_residuals(radius, 3, 0.9 * dp)[0] < -0.05
    assert young_laplace_residuals(radius, 3, 1.1 * dp)[0] > 0.05
    coarse, _ = young_laplace_residuals(radius, 2, dp)
    assert abs(net) < 0.5 * abs(coarse)                     # converges with refinement (1.5 % -> 0.4 %)
