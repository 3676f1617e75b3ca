"""Air inflow (Eq. 5–6, 9), air flow transfer (Algorithm 2, Eq. 7–8) and air pressure (Eq. 10–11, Boyle)."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _effect_meshes import barycentric_areas, disc, grid, icosphere, model_from_mesh, state_for
from bubble_ros.core.effects import air_inflow, air_pressure, air_transfer
from bubble_ros.core.errors import FilmError
from bubble_ros.core.model import Control, FilmState


def _wands(v_left, v_right, left=(-0.1, 0.0, 0.0), right=(0.1, 0.0, 0.0), **kw) -> Control:
    return Control(left=np.array(left, float), right=np.array(right, float),
                   left_velocity=np.array(v_left, float), right_velocity=np.array(v_right, float), **kw)


def _disc_setup(rings: int = 8):
    x, tri, boundary = disc(0.1, rings)
    model = model_from_mesh(x, tri, boundary)
    return model, state_for(model, x, 1e-6)


def _force(effect, model, state, control, h=0.02):
    f = np.zeros_like(state.x)
    effect.apply(model, state, control, f, h)
    assert np.all(np.isfinite(f))
    return f


# ---------------------------------------------------------------- air inflow (Eq. 5, 6, 9)

def test_inflow_pushes_the_film_against_the_wand_motion_with_eq5_magnitude():
    model, state = _disc_setup()
    prm = {"h_wire": 0.4, "area_wm": 0.3, "gain": 2.0}
    effect = air_inflow.build(prm, model)
    f = _force(effect, model, state, _wands((0, 0, 1.0), (0, 0, 0.5)))
    free = model.inv_mass > 0
    assert np.all(f[~free] == 0.0)
    assert np.all(f[free, 2] < 0.0)                         # wands move +z, film bulges −z
    assert np.allclose(f[:, :2], 0.0, atol=1e-15)
    i = 0                                                   # centre particle: d_L = d_R = 0.1 m
    air_z = -0.4 * 0.3 * (1.0 / 1.1 + 0.5 / 1.1)
    area = barycentric_areas(state.x, model.triangles)[i]
    assert f[i, 2] == pytest.approx(2.0 * area * air_z, rel=1e-12)


def test_inflow_gate_wands_moving_together_do_not_inflate():
    model, state = _disc_setup()
    effect = air_inflow.build({}, model)
    assert np.all(_force(effect, model, state, _wands((1.0, 0, 0), (-1.0, 0, 0))) == 0.0)   # cos θ = −1
    assert np.all(_force(effect, model, state, _wands((0, 0, 1.0), (0, 0, 1.0), left_tracked=False,
                                                      right_tracked=False)) == 0.0)
    one = _force(effect, model, state, _wands((0, 0, 1.0), (0, 0, 0)))                    # one wand blows
    assert one[0, 2] < 0.0


def test_inflow_acts_only_on_attached_films_and_end_particles_option():
    model, state = _disc_setup()
    state.film_state[0] = FilmState.BUBBLE
    assert np.all(_force(air_inflow.build({}, model), model, state, _wands((0, 0, 1), (0, 0, 1))) == 0.0)
    state.film_state[0] = FilmState.ATTACHED
    f = _force(air_inflow.build({"target": "end_particles"}, model), model, state, _wands((0, 0, 1), (0, 0, 1)))
    pushed = np.flatnonzero(f[:, 2] != 0.0)
    assert pushed.size > 0 and np.all(np.isin(pushed, air_inflow.end_particles(model).nonzero()[0]))


def test_area_weighted_inflow_total_is_resolution_independent():
    totals = []
    for rings in (6, 12):
        model, state = _disc_setup(rings)
        totals.append(_force(air_inflow.build({}, model), model, state, _wands((0, 0, 1), (0, 0, 1)))[:, 2].sum())
    assert totals[1] == pytest.approx(totals[0], rel=0.1)      # only the free fraction of the disc changes


# ---------------------------------------------------------------- air transfer (Algorithm 2, Eq. 7, 8)

def _strip(nx=12, ny=5, dx=0.02):
    """Flat strip in the xy-plane; the right column is the wire (end particles), wands to the right."""
    x, tri = grid(nx, ny, dx)
    right = np.flatnonzero(np.isclose(x[:, 0], x[:, 0].max()))
    model = model_from_mesh(x, tri, right)
    return model, state_for(model, x, 1e-6), x, dx


def _wands_right(v=(1.0, 0.0, 0.0)) -> Control:
    return _wands(v, v, left=(0.3, -0.05, 0.0), right=(0.3, 0.15, 0.0))


def test_transfer_front_moves_one_ring_per_interval_against_the_wand_motion():
    model, state, x, dx = _strip()
    effect = air_transfer.build({"lambda_air": 0.6, "decay_time": 0.5, "gain": 0.0}, model)
    ctl = _wands_right()
    xmax = x[:, 0].max()
    for k in range(1, 6):
        _force(effect, model, state, ctl, 0.02)
        has_air = np.linalg.norm(state.air, axis=1) > 0
        cols = np.round((xmax - x[has_air, 0]) / dx).astype(int)
        assert cols.max() == k                      # one ring further each interval
        assert np.all(state.air[has_air, 0] < 0)    # air flows left, opposite the wand
    assert np.all(state.air[np.isclose(x[:, 0], xmax)] == 0.0)   # senders' air deleted (Algorithm 2 line 9)


def test_transfer_is_bounded_decays_and_substep_independent():
    model, state, x, dx = _strip()
    prm = {"decay_time": 0.2}
    effect = air_transfer.build(prm, model)
    ctl = _wands_right()
    seed_max = 0.0
    for _ in range(40):
        _force(effect, model, state, ctl, 0.02)
        seed_max = max(seed_max, np.abs(effect._seed).max())
        assert np.linalg.norm(state.air, axis=1).max() <= seed_max * (1 + 1e-12)
    # substeps: 4 × 5 ms propagate exactly like one 20 ms frame
    model2, state2, *_ = _strip()
    e2 = air_transfer.build(prm, model2)
    for _ in range(40 * 4):
        _force(e2, model2, state2, ctl, 0.005)
    assert np.array_equal(state.air, state2.air)
    # the wand stops: the air leaves through the far edge and decays to nothing
    for _ in range(30):
        _force(effect, model, state, Control(), 0.02)
    assert np.all(state.air == 0.0)


def test_transfer_gate_lambda_air_blocks_air_across_the_flow():
    model, state, x, dx = _strip()
    effect = air_transfer.build({"gain": 0.0}, model)
    for _ in range(3):
        _force(effect, model, state, _wands_right((0.0, 0.0, 1.0)), 0.02)   # air normal to the flat film
    assert np.all(state.air == 0.0)


def test_transfer_force_is_the_normal_projection_of_the_air():
    model, state, x, dx = _strip()
    tilt = np.deg2rad(30.0)
    state.x[:, 2] = state.x[:, 0] * np.tan(tilt)           # tilted plane, normal (−sin, 0, cos)
    state.air[:] = np.array([-2.0, 0.0, 0.0])
    effect = air_transfer.build({"gain": 3.0, "interval": 1.0}, model)   # no propagation in this substep
    f = _force(effect, model, state, Control(), 0.01)
    n = np.array([-np.sin(tilt), 0.0, np.cos(tilt)])
    area = barycentric_areas(state.x, model.triangles)
    free = model.inv_mass > 0
    expected = 3.0 * area[free, None] * (-2.0 * n[0]) * n
    assert np.allclose(f[free], expected, rtol=1e-9, atol=1e-18)


# ---------------------------------------------------------------- air pressure (Eq. 10, 11, Boyle)

def _bubble(radius=0.1, sub=2):
    x, tri = icosphere(sub, radius)
    model = model_from_mesh(x, tri, mass=1e-6)
    state = state_for(model, x, 1e-6, FilmState.BUBBLE)
    return model, state


def test_paper_pressure_scales_with_compression_p0v0_over_v():
    model, state = _bubble()
    state.air[:] = np.array([1.0, 0.0, 0.0])
    effect = air_pressure.build({"form": "paper"}, model)
    f1 = _force(effect, model, state, Control())
    v = effect.volumes[0]
    assert state.film_volume0[0] == pytest.approx(v)          # stored at the first apply
    state.film_volume0[0] = 2.0 * v                            # the bubble is now compressed to V0/2
    f2 = _force(effect, model, state, Control())
    assert effect.pressures[0] == pytest.approx(2.0 * air_pressure.PAPER_P0)
    assert np.allclose(f2, 2.0 * f1, rtol=1e-12)
    assert np.abs(f1).max() > 0


def test_physical_pressure_is_young_laplace_radial_and_balanced():
    r = 0.1
    model, state = _bubble(r, 3)
    effect = air_pressure.build({"form": "physical", "gamma": 0.03}, model)
    f = _force(effect, model, state, Control())
    v = effect.volumes[0]
    r0 = (3 * v / (4 * np.pi)) ** (1 / 3)
    assert effect.pressures[0] - 101325.0 == pytest.approx(4 * 0.03 / r0, rel=1e-9)   # ΔP = 4γ/R at V0
    assert np.allclose(f.sum(axis=0), 0.0, atol=1e-12 * np.abs(f).sum())
    radial = np.einsum("ij,ij->i", f, state.x / r)
    assert np.all(radial > 0)
    assert radial.sum() == pytest.approx(4 * 0.03 / r0 * 4 * np.pi * r0 ** 2, rel=0.02)  # ΔP·area
    state.film_volume0[0] = 1.001 * v                          # squeezed: pressure rises (Boyle)
    f2 = _force(effect, model, state, Control())
    assert np.einsum("ij,ij->i", f2, state.x).sum() > radial.sum() * r * 10


def test_physical_pressure_stiffness_bounds_the_breathing_mode():
    model, state = _bubble(0.1, 2)
    effect = air_pressure.build({"form": "physical", "atmospheric_pressure": 1000.0}, model)
    f0 = _force(effect, model, state, Control())
    bound = effect.omega_sq_bound(model, state)
    eps = 1e-7
    dx = state.x / np.linalg.norm(state.x, axis=1, keepdims=True) * eps
    state.x += dx
    f1 = _force(effect, model, state, Control())
    omega_sq = -np.sum((f1 - f0) * dx) / np.sum(model.mass[:, None] * dx * dx)
    assert omega_sq > 0
    assert omega_sq <= bound <= 3.0 * omega_sq
    assert air_pressure.build({"form": "paper"}, model).omega_sq_bound(model, state) == 0.0


def test_films_feel_no_pressure_and_parameters_are_validated():
    model, state = _disc_setup()
    effect = air_pressure.build({"form": "physical"}, model)
    assert np.all(_force(effect, model, state, Control()) == 0.0)
    with pytest.raises(FilmError, match="lambda_air"):
        air_transfer.build({"lambda_air": 1.5}, model)
    with pytest.raises(FilmError, match="form"):
        air_pressure.build({"form": "magic"}, model)
    with pytest.raises(FilmError, match="h_wire"):
        air_inflow.build({"h_wire": -1.0}, model)


def test_per_frame_normals_from_simulation_are_used_when_present():
    model, state = _disc_setup()
    n = model.n_particles
    state.normal = np.tile([1.0, 0.0, 0.0], (n, 1))           # Simulation's per-frame fields (State.normal/area)
    state.area = np.full(n, 2e-4)
    f = _force(air_inflow.build({"gain": 1.0}, model), model, state, _wands((1.0, 0, 0), (1.0, 0, 0)))
    free = model.inv_mass > 0
    assert np.allclose(f[free, 1:], 0.0) and np.all(f[free, 0] < 0.0)
    assert f[0, 0] == pytest.approx(2e-4 * -0.5 * 0.5 * 2.0 / 1.1, rel=1e-12)


def test_transfer_gather_weights_by_a_dir_and_gates_at_lambda_air():
    # j = 0 at the origin; senders 1 and 2 whose air points toward j at cos α = 0.65 and 0.95
    x = np.array([[0.0, 0, 0], [1.0, 0, 0], [0.0, 1.0, 0]])
    ring_ptr = np.array([0, 2, 3, 4], dtype=np.int32)
    ring_nbr = np.array([1, 2, 0, 0], dtype=np.int32)
    air = np.zeros((3, 3))
    for i, c in ((1, 0.65), (2, 0.95)):
        toward = -x[i] / np.linalg.norm(x[i])
        side = np.cross(toward, [0, 0, 1.0])
        air[i] = 2.0 * i * (c * toward + np.sqrt(1 - c * c) * side)
    alive = np.ones(3, dtype=bool)
    out = np.zeros((3, 3))
    air_transfer.transfer_air(x, air, ring_ptr, ring_nbr, alive, 0.6, 0.9, out)
    expected = 0.9 * (0.65 * air[1] + 0.95 * air[2]) / (0.65 + 0.95)      # Eq. 8
    assert np.allclose(out[0], expected, rtol=1e-12)
    air_transfer.transfer_air(x, air, ring_ptr, ring_nbr, alive, 0.7, 0.9, out)
    assert np.allclose(out[0], 0.9 * air[2], rtol=1e-12)                   # 0.65 < λ_air: gated out
    assert np.all(out[1:] == 0.0)                                          # nothing flows back to the senders


@settings(max_examples=25, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**31 - 1), lam=st.floats(0.0, 0.95),
       decay=st.one_of(st.just(0.0), st.floats(1e-6, 1.0)))
def test_transfer_never_grows_the_air_on_any_field(seed, lam, decay):
    x, tri = icosphere(1, 0.1)
    model = model_from_mesh(x, tri)
    rng = np.random.default_rng(seed)
    air = rng.normal(size=x.shape) * (rng.random(len(x)) < 0.5)[:, None]
    alive = rng.random(len(x)) > 0.1
    out = np.empty_like(air)
    air_transfer.transfer_air(x, air, model.ring_ptr, model.ring_nbr, alive, lam, decay, out)
    assert np.all(np.isfinite(out))
    if decay > 0.0:   # scale first: norms of ~1e-159 vectors would underflow in the squares
        assert np.linalg.norm(out / decay, axis=1).max() <= np.linalg.norm(air, axis=1).max() * (1 + 1e-12)
    else:
        assert np.all(out == 0.0)
    assert np.all(out[~alive] == 0.0)


def test_physical_pressure_does_not_depend_on_the_winding():
    x, tri = icosphere(2, 0.1)
    forces = []
    for t in (tri, tri[:, [0, 2, 1]]):
        model = model_from_mesh(x, t)
        state = state_for(model, x, 1e-6, FilmState.BUBBLE)
        effect = air_pressure.build({"form": "physical"}, model)
        forces.append(_force(effect, model, state, Control()))
        assert effect.volumes[0] > 0
    assert np.allclose(forces[0], forces[1], rtol=1e-9, atol=0.0)
    assert np.all(np.einsum("ij,ij->i", forces[1], x) > 0)          # outward for either winding


def test_particle_weighting_is_the_papers_per_particle_force():
    model, state = _disc_setup()
    effect = air_inflow.build({"weighting": "particle", "gain": 1.0, "h_wire": 0.5, "area_wm": 0.5}, model)
    f = _force(effect, model, state, _wands((0, 0, 1.0), (0, 0, 1.0)))
    assert f[0, 2] == pytest.approx(-0.25 * 2.0 / 1.1, rel=1e-12)      # proj_n air_i itself, newtons
    with pytest.raises(FilmError, match="weighting"):
        air_inflow.build({"weighting": "volume"}, model)


def test_transfer_force_is_reused_within_a_frame_only_while_its_inputs_are_unchanged():
    """Substeps of one frame reuse the force; new air, normals, a dead particle or a burst film recompute it."""
    model, state, x, dx = _strip()
    n = model.n_particles
    state.normal = np.tile([0.0, 0.0, 1.0], (n, 1))
    state.area = np.full(n, dx * dx)
    state.air[:] = np.array([0.0, 0.0, 1.0])
    effect = air_transfer.build({"gain": 2.0, "interval": 1.0}, model)
    first = _force(effect, model, state, Control(), 0.01)
    assert np.array_equal(_force(effect, model, state, Control(), 0.01), first)      # reused, same bits
    fresh = air_transfer.build({"gain": 2.0, "interval": 1.0}, model)
    state.air[:] = np.array([0.0, 0.0, 2.0])
    effect.propagate(model, state, Control())                  # a propagation changes the air: recompute
    state.air[:] = np.array([0.0, 0.0, 2.0])
    assert np.array_equal(_force(effect, model, state, Control(), 0.01), _force(fresh, model, state, Control(), 0.01))
    state.normal = np.tile([0.0, 1.0, 0.0], (n, 1))            # next frame: new normals
    assert np.abs(_force(effect, model, state, Control(), 0.01)[:, 2]).max() == 0.0
    state.alive[5] = False                                     # a burst particle mid-frame
    assert np.all(_force(effect, model, state, Control(), 0.01)[5] == 0.0)
    state.film_state[0] = FilmState.BURSTING                   # only attached films feel the transfer
    assert np.all(_force(effect, model, state, Control(), 0.01) == 0.0)
