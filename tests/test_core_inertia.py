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
from bubble_ros.core.inertia import (
    AIR_DENSITY,
    HEX_SPACING,
    air_loaded_inv_mass,
    air_mass,
    film_velocity,
    reload_air_inertia,
)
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


def _mesh(model) -> dict:
    return {"triangles": model.triangles, "vt_ptr": model.vt_ptr, "vt_tri": model.vt_tri}


def _film_velocity_reference(x: np.ndarray, v: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Area-weighted mean of the triangles' vertex-mean velocities around each vertex, in numpy."""
    area = 0.5 * np.linalg.norm(np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]]), axis=1)
    num, den = np.zeros_like(v), np.zeros(x.shape[0])
    for c in range(3):
        np.add.at(num, tri[:, c], area[:, None] * v[tri].mean(axis=1))
        np.add.at(den, tri[:, c], area)
    return num / den[:, None]


def test_film_velocity_is_the_area_weighted_mean_of_the_triangles(disc):
    x, model, _ = disc
    v = np.random.default_rng(4).normal(size=x.shape)
    np.testing.assert_allclose(film_velocity(x, v, **_mesh(model)), _film_velocity_reference(x, v, model.triangles),
                               rtol=1e-12, atol=1e-14)
    lone = np.vstack([x, [[1.0, 1.0, 0.0]]])                          # a vertex without triangles keeps its own v
    vl = np.vstack([v, [[3.0, -2.0, 1.0]]])
    u = film_velocity(lone, vl, model.triangles, np.append(model.vt_ptr, model.vt_ptr[-1]), model.vt_tri)
    np.testing.assert_array_equal(u[-1], vl[-1])
    with pytest.raises(FilmError, match="one mesh"):
        film_velocity(x[:-1], v, **_mesh(model))
    with pytest.raises(FilmError, match="integer"):
        film_velocity(x, v, model.triangles.astype(float), model.vt_ptr, model.vt_tri)


SPEEDS = st_.integers(-500, 500).map(lambda c: c / 100)     # m/s, no subnormals


@settings(max_examples=40, deadline=None)
@given(seed=st_.integers(0, 2**32 - 1), k=st_.sampled_from([0.0, 20.0]), speed=SPEEDS)
def test_air_taken_on_comes_in_at_its_films_velocity(disc, seed, k, speed):
    """Areas a -> a·g (g in [0.02, 50]) per particle: an air-loaded particle that gets heavier keeps its momentum
    relative to its film's velocity u (v - u scaled by m_old/m_new, so the motion relative to the film never gains
    kinetic energy), one that gets lighter keeps its velocity (air shed at its speed), kinematic ones keep theirs."""
    x, model, area0 = disc
    rng = np.random.default_rng(seed)
    area1 = area0 * np.exp(rng.uniform(np.log(0.02), np.log(50.0), area0.shape))
    v = speed * rng.normal(size=x.shape)
    inv = air_loaded_inv_mass(model.mass, model.inv_mass, area0, k)
    free = inv > 0
    u = _film_velocity_reference(x, v, model.triangles)
    v0, inv0 = v.copy(), inv.copy()
    reload_air_inertia(model.mass, inv, area1, v, k, x=x, **_mesh(model))
    np.testing.assert_array_equal(inv, air_loaded_inv_mass(model.mass, model.inv_mass, area1, k))   # the same inertia
    grew = free & (area1 > area0)
    shrink = (inv / np.where(free, inv0, 1.0))[:, None]                # m_old / m_new
    np.testing.assert_allclose((v - u)[grew], (shrink * (v0 - u))[grew], rtol=1e-9, atol=1e-12 * (1 + abs(speed)))
    inertia0, inertia1 = 1.0 / inv0[grew], 1.0 / inv[grew]
    relative = np.einsum("ij,ij->i", (v - u)[grew], (v - u)[grew]) * inertia1
    assert np.all(relative <= np.einsum("ij,ij->i", (v0 - u)[grew], (v0 - u)[grew]) * inertia0 * (1 + 1e-9))
    np.testing.assert_array_equal(v[~grew], v0[~grew])


def test_a_film_dragged_by_its_wire_keeps_the_wires_speed_while_its_rim_cells_grow(disc):
    """The fig10a defect in miniature: the wire and the film move at 15 m/s and the cells next to the wire grow 6×
    in a frame (their air ×15, as A^1.5). Taking the air on at rest cut those particles to 1/12 of the wire's speed
    every frame, so the rim stayed behind and its edges reached 60 × rest; the air comes in with its film now."""
    x, model, area0 = disc
    free = model.inv_mass > 0
    rim = np.zeros(x.shape[0], bool)
    for b in model.boundary:                                         # the free neighbours of the wire particles
        rim[model.ring_nbr[model.ring_ptr[b]:model.ring_ptr[b + 1]]] = True
    rim &= free
    area1 = np.where(rim, 6.0 * area0, area0)
    inv = air_loaded_inv_mass(model.mass, model.inv_mass, area0, 0.0)
    v = np.tile([15.0, 0.0, 0.0], (x.shape[0], 1))
    before = 1.0 / inv[rim]
    reload_air_inertia(model.mass, inv, area1, v, 0.0, x=x, **_mesh(model))
    assert rim.sum() > 20 and np.all((1.0 / inv[rim]) / before > 10.0)   # the inertia grew more than tenfold
    np.testing.assert_allclose(v, np.tile([15.0, 0.0, 0.0], (x.shape[0], 1)), rtol=1e-13, atol=1e-12)


def test_reload_keeps_kinematic_and_air_free_particles_at_their_speed():
    """Kinematic particles (inv_mass 0) keep 0 and their velocity; a particle whose air the topology code dropped
    (inv_mass = 1/m exactly: new, freed at pinch-off, refilled seam) gets its air back at its speed; an air-loaded
    one moving through its resting film slows towards the film's velocity."""
    mass = np.full(3, 1e-7)
    inv = np.array([0.0, 1.0 / mass[1], 0.5 / mass[2]])
    x = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.01, 0.0]])
    mesh = {"x": x, "triangles": np.array([[0, 1, 2]], np.int32), "vt_ptr": np.array([0, 1, 2, 3], np.int32),
            "vt_tri": np.zeros(3, np.int32)}
    v = np.array([[1.0, 1.0, 1.0], [1.0, 1.0, 1.0], [4.0, 4.0, 4.0]])
    reload_air_inertia(mass, inv, np.full(3, 1e-4), v, 0.0, **mesh)
    assert inv[0] == 0.0
    np.testing.assert_array_equal(v[:2], 1.0)
    assert np.all((2.0 < v[2]) & (v[2] < 4.0))                      # u = (1 + 1 + 4) / 3 = 2: towards it
    with pytest.raises(FilmError, match="must match"):
        reload_air_inertia(mass, inv, np.full(2, 1e-4), v, 0.0, **mesh)
    with pytest.raises(FilmError, match="float64"):
        reload_air_inertia(mass, inv.astype(np.float32), np.full(3, 1e-4), v, 0.0, **mesh)


def test_straight_gesture_with_air_inertia_stays_on_the_wire():
    """fig8's `straight` gesture at 300 particles with the air-loaded inertia and no air drag at all (the pressure
    drag relaxes the normal motion to the air and the linear drag every motion, and either hides the pump): holding v
    while the inertia grew pumped energy into the stretching patches (½ Δm v² per frame); once the guard burst the
    film at t ≈ 3.9 s, now (drag off) it runs at 4.6 m/s behind a 0.9 m/s wand (ratio 5.1). Taking the air on at
    rest gives 1.4 m/s, taking it on at its film's velocity 1.8 m/s. Now: no redo, no burst, the film no faster than
    3 × the wand."""
    from bubble_ros.apps.render_scenes import wand_controls
    from bubble_ros.core.driver import SimulationDriver
    from bubble_ros.core.scene import load_scene
    from bubble_ros.core.simulation import Simulation
    scene = load_scene("fig8")
    effects = {**scene.effects, "air_drag": dataclasses.replace(scene.effects["air_drag"], drag_coefficient=0.0,
                                                                  rate=0.0)}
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
