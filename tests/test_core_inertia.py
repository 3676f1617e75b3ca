"""Air-loaded inertia (core/inertia.py): sigma_eff = rho e + 2 rho_air / k moves the membrane modes of a
5 cm disc from 59.3 / 94.5 Hz (vacuum, test_core_closed_forms) to 8.3 / 16.6 Hz when each mode gets the
air of its own wavenumber j/a; with the mesh's k = pi/dx the fundamental carries less air (as claimed)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.special import j0, j1

from bubble_ros.core.effects import surface_tension as st
from bubble_ros.core.errors import FilmError
from bubble_ros.core.inertia import AIR_DENSITY, HEX_SPACING, air_loaded_inv_mass, air_mass
from bubble_ros.core.integrate import substep_plan, symplectic_euler
from film_mesh_builders import RHO_WATER, barycentric_areas, disc_film, make_model, make_state, one_numba_thread  # noqa: F401
from test_core_closed_forms import GAMMA, RADIUS, THICKNESS, measured_hz, pretensioned_springs

J11 = 3.8317


def vacuum_hz(j: float) -> float:
    return j / (2 * np.pi * RADIUS) * np.sqrt(2 * GAMMA / (RHO_WATER * THICKNESS))


def air_loaded_hz(j: float) -> float:
    """physics-references: f = f_vac sqrt(rho e / (rho e + 2 rho_air / k)), k = j / a."""
    sigma = RHO_WATER * THICKNESS
    return vacuum_hz(j) * np.sqrt(sigma / (sigma + 2 * AIR_DENSITY * RADIUS / j))


@pytest.fixture(scope="module")
def disc():
    x, tri, rim = disc_film(RADIUS, rings=8)
    return x, make_model(x, tri, rim, thickness=THICKNESS), barycentric_areas(x, tri)


def ring_frequency(disc, wavenumber: float, mode: str, periods: float = 4.0) -> float:
    """Excite (0,1) or (1,1) on pre-tensioned springs, run with the air-loaded bound, measure the probe."""
    x, model, area = disc
    inv = air_loaded_inv_mass(model.mass, model.inv_mass, area, wavenumber)
    m = dataclasses.replace(model, inv_mass=inv)
    state = make_state(m, x, THICKNESS)
    r, theta = np.hypot(x[:, 0], x[:, 1]), np.arctan2(x[:, 1], x[:, 0])
    if mode == "01":
        state.x[:, 2] = 1e-5 * j0(2.4048 * r / RADIUS)
        probe, j = int(np.argmin(r)), 2.4048
    else:
        state.x[:, 2] = 1e-5 * j1(J11 * r / RADIUS) * np.cos(theta)
        probe, j = int(np.argmin(np.hypot(x[:, 0] - 0.48 * RADIUS, x[:, 1]))), J11
    E, rest = pretensioned_springs(m, x)
    h = substep_plan(0.02, st.spring_omega_sq(state.x, m.ring_ptr, m.ring_nbr, rest, E, inv), 0.0).h
    f = np.zeros_like(state.x)
    z = np.empty(int(periods / air_loaded_hz(j) / h) + 1)
    for n in range(z.shape[0]):
        f[:] = 0.0
        st.spring_forces(state.x, state.v, m.ring_ptr, m.ring_nbr, rest, E, 0.0, f)
        symplectic_euler(state.x, state.v, f, inv, h)
        z[n] = state.x[probe, 2]
    return measured_hz(z, h)


@pytest.mark.parametrize("mode,j,closed", [("01", 2.4048, 8.31), ("11", J11, 16.6)])
def test_each_mode_with_the_air_of_its_own_wavenumber(disc, mode, j, closed):
    assert air_loaded_hz(j) == pytest.approx(closed, abs=0.05)
    assert ring_frequency(disc, j / RADIUS, mode) == pytest.approx(air_loaded_hz(j), rel=0.03)


def test_mesh_wavenumber_loads_the_fundamental_with_the_shortest_waves_air(disc):
    """Default k_i = pi/dx_i: the fundamental is slower than in vacuum but faster than a real film, at the
    frequency its J0²-weighted mean air load predicts."""
    x, model, area = disc
    weight = j0(2.4048 * np.hypot(x[:, 0], x[:, 1]) / RADIUS) ** 2 * area
    sigma_air = 2 * AIR_DENSITY * HEX_SPACING * np.sqrt(area) / np.pi      # kg/m^2 per particle
    sigma = RHO_WATER * THICKNESS
    predicted = vacuum_hz(2.4048) * np.sqrt(sigma / (sigma + np.sum(weight * sigma_air) / np.sum(weight)))
    measured = ring_frequency(disc, 0.0, "01")
    assert measured == pytest.approx(predicted, rel=0.03)
    assert air_loaded_hz(2.4048) * 1.5 < measured < vacuum_hz(2.4048) / 1.5


def test_air_mass_is_inertia_only_and_kinematic_particles_stay_fixed(disc):
    x, model, area = disc
    inv = air_loaded_inv_mass(model.mass, model.inv_mass, area, 0.0)
    free = model.inv_mass > 0
    assert np.all(inv[~free] == 0.0)                                  # exact: kinematic ones keep 0
    np.testing.assert_allclose(1.0 / inv[free], model.mass[free] + air_mass(area, 0.0)[free], rtol=1e-12)
    k = 2.4048 / RADIUS
    np.testing.assert_allclose(air_mass(area, k), 2 * AIR_DENSITY * area / k, rtol=1e-12)
    same = model.inv_mass.copy()
    air_loaded_inv_mass(model.mass, same, area, k, out=same)          # in place, as Simulation does:
    # the same computation on the same machine, so the same bits
    np.testing.assert_array_equal(same, air_loaded_inv_mass(model.mass, model.inv_mass, area, k))
    with pytest.raises(FilmError, match="air_wavenumber"):
        air_loaded_inv_mass(model.mass, model.inv_mass, area, -1.0)


def test_simulation_uses_air_inertia_but_film_weight(tmp_path):
    from bubble_ros.core.scene import load_scene
    from bubble_ros.core.simulation import Simulation
    scene = load_scene("default")
    scene = dataclasses.replace(scene, tool=dataclasses.replace(scene.tool, particles=400, air_mass=True))
    sim = Simulation(scene)
    m, s = sim.model, sim.state
    free = m.inv_mass > 0
    np.testing.assert_allclose(1.0 / m.inv_mass[free], m.mass[free] + air_mass(s.area, 0.0)[free], rtol=1e-12)
    assert np.all(m.mass[free] * m.inv_mass[free] < 0.5)              # a 1 um film: air outweighs the water
    f = np.zeros_like(s.x)
    gravity = dict(sim.effects)["gravity"]
    gravity.apply(m, s, None, f, 0.0)
    np.testing.assert_allclose(f[free, 2], -9.81 * m.mass[free], rtol=1e-12)
