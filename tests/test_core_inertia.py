"""Air-loaded inertia (core/inertia.py): sigma_eff = rho e + 2 rho_air / k moves the membrane modes of a
5 cm disc from 59.3 / 94.5 Hz (vacuum, test_core_closed_forms) to 8.3 / 16.6 Hz when each mode gets the
air of its own wavenumber j/a; with the mesh's k = pi/dx the fundamental carries less air (as claimed)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st_
from scipy.special import j0, j1

from bubble_ros.core.effects import surface_tension as st
from bubble_ros.core.errors import FilmError
from bubble_ros.core.inertia import AIR_DENSITY, HEX_SPACING, air_loaded_inv_mass, air_mass, reload_air_inertia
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
    gravity.frame(m, s, None, f, 0.0)
    np.testing.assert_allclose(f[free, 2], -9.81 * m.mass[free], rtol=1e-12)


def _kinetic(inv_mass: np.ndarray, v: np.ndarray) -> np.ndarray:
    free = inv_mass > 0
    return np.where(free, 0.5 * np.einsum("ij,ij->i", v, v) / np.where(free, inv_mass, 1.0), 0.0)


SPEEDS = st_.integers(-500, 500).map(lambda c: c / 100)     # m/s, no subnormals


@settings(max_examples=60, deadline=None)
@given(st_.lists(st_.tuples(st_.floats(1e-6, 1e-2), st_.floats(0.02, 50.0), SPEEDS), min_size=1, max_size=12),
       st_.sampled_from([0.0, 20.0]))
def test_reloading_the_air_never_adds_kinetic_energy(rows, k):
    """Area a -> a·g per frame: an air-loaded particle that gets heavier keeps its momentum (air taken on at
    rest), one that gets lighter keeps its velocity (air shed at its speed); neither raises ½ m_eff v²."""
    area0 = np.array([r[0] for r in rows])
    area1 = area0 * np.array([r[1] for r in rows])
    v = np.outer(np.array([r[2] for r in rows]), [0.3, -0.5, 0.8])
    mass = RHO_WATER * 1e-6 * area0                                  # a 1 um film
    inv = air_loaded_inv_mass(mass, 1.0 / mass, area0, k)
    before_p, before_e = v / inv[:, None], _kinetic(inv, v)
    v0 = v.copy()
    reload_air_inertia(mass, inv, area1, v, k)
    np.testing.assert_array_equal(inv, air_loaded_inv_mass(mass, 1.0 / mass, area1, k))   # the same inertia
    assert np.all(_kinetic(inv, v) <= before_e * (1 + 1e-12))
    grew = area1 > area0
    np.testing.assert_allclose((v / inv[:, None])[grew], before_p[grew], rtol=1e-12, atol=0.0)
    np.testing.assert_array_equal(v[~grew], v0[~grew])


def test_reload_keeps_kinematic_and_air_free_particles_at_their_speed():
    """Kinematic particles (inv_mass 0) keep 0 and their velocity; a particle whose air the topology code dropped
    (inv_mass = 1/m exactly: new, freed at pinch-off, refilled seam) gets its air back at its speed."""
    mass = np.full(3, 1e-7)
    inv = np.array([0.0, 1.0 / mass[1], 0.5 / mass[2]])
    v = np.ones((3, 3))
    reload_air_inertia(mass, inv, np.full(3, 1e-4), v, 0.0)
    assert inv[0] == 0.0
    np.testing.assert_array_equal(v[:2], 1.0)
    assert np.all(v[2] < 1.0)
    with pytest.raises(FilmError, match="must match"):
        reload_air_inertia(mass, inv, np.full(2, 1e-4), v, 0.0)
    with pytest.raises(FilmError, match="float64"):
        reload_air_inertia(mass, inv.astype(np.float32), np.full(3, 1e-4), v, 0.0)


def test_straight_gesture_with_air_inertia_stays_on_the_wire():
    """fig8's `straight` gesture at 300 particles with the air-loaded inertia and no pressure drag (which relaxes
    the normal motion to the air and so hid the pump): holding v while the inertia grew pumped energy into the
    stretching patches (½ Δm v² per frame, 20 % of the film's kinetic energy per frame at t = 3.6 s), the film
    tore and the guard burst it at t ≈ 3.9 s with particles at 5.3 m/s behind a 0.9 m/s wand. Now: no redo, no
    burst, the film no faster than 3 × the wand."""
    from bubble_ros.apps.render_scenes import wand_controls
    from bubble_ros.core.driver import SimulationDriver
    from bubble_ros.core.scene import load_scene
    from bubble_ros.core.simulation import Simulation
    scene = load_scene("fig8")
    effects = {**scene.effects, "air_drag": dataclasses.replace(scene.effects["air_drag"], drag_coefficient=0.0)}
    scene = dataclasses.replace(scene, tool=dataclasses.replace(scene.tool, particles=300, air_mass=True),
                                input=dataclasses.replace(scene.input, duration_s=4.5), effects=effects)
    sim = Simulation(scene)
    driver = SimulationDriver(sim)
    film_speed = wand_speed = 0.0
    for stamp, control, _ in wand_controls(scene):
        if driver.on_control(stamp, control) is None:
            continue
        free = (sim.model.inv_mass > 0) & sim.state.alive
        film_speed = max(film_speed, float(np.linalg.norm(sim.state.v[free], axis=1).max()))
        wand_speed = max(wand_speed, float(np.linalg.norm(control.left_velocity)),
                         float(np.linalg.norm(control.right_velocity)))
    assert sim.time > 4.0
    assert sim.counters["guard_frames_redone"] == 0 and sim.counters["guard_films_burst"] == 0
    assert np.all(np.isfinite(sim.state.x)) and np.all(np.isfinite(sim.state.v))
    assert wand_speed > 0.5 and film_speed < 3.0 * wand_speed
