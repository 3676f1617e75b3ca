"""Air inflow (Eq. 5–6, 9), air flow transfer (Algorithm 2, Eq. 7–8) and air pressure (Eq. 10–11, Boyle)."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from _effect_meshes import barycentric_areas, disc, grid, icosphere, model_from_mesh, state_for
from bubble_ros.core.effects import air_drag, air_inflow, air_pressure, air_transfer
from bubble_ros.core.errors import FilmError
from bubble_ros.core.integrate import relaxed_euler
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

def _air(effect, model, state, control, dt=0.02):
    """The air velocity an effect's per-frame work writes (state.air_velocity starts at zero)."""
    state.air_velocity = np.zeros((model.n_particles, 3))
    effect.frame(model, state, control, np.zeros_like(state.x), dt)
    f = _force(effect, model, state, control)
    assert np.all(f == 0.0)                                  # the air effects add no force of their own
    assert np.all(np.isfinite(state.air_velocity))
    return state.air_velocity.copy()


def test_inflow_is_eq5_air_against_the_wand_motion_capped_at_the_wand_speed():
    model, state = _disc_setup()
    effect = air_inflow.build({"h_wire": 0.4, "area_wm": 0.3, "gain": 2.0}, model)
    u = _air(effect, model, state, _wands((0, 0, 1.0), (0, 0, 0.5)))
    free = model.inv_mass > 0
    assert np.all(u[~free] == 0.0)
    assert np.all(u[free, 2] < 0.0)                          # wands move +z, the air at the film −z
    assert np.allclose(u[:, :2], 0.0, atol=1e-15)
    air_z = -2.0 * 0.4 * 0.3 * (1.0 / 1.1 + 0.5 / 1.1)      # centre particle: d_L = d_R = 0.1 m
    assert u[0, 2] == pytest.approx(air_z, rel=1e-12)
    strong = air_inflow.build({"h_wire": 5.0, "area_wm": 20.0, "gain": 10.0}, model)
    capped = _air(strong, model, state, _wands((0, 0, 1.0), (0, 0, 0.5)))
    assert np.linalg.norm(capped, axis=1).max() == pytest.approx(1.0, rel=1e-12)   # never faster than a wand


def test_inflow_gate_wands_moving_together_do_not_inflate():
    model, state = _disc_setup()
    effect = air_inflow.build({}, model)
    assert np.all(_air(effect, model, state, _wands((1.0, 0, 0), (-1.0, 0, 0))) == 0.0)   # cos θ = −1
    assert np.all(_air(effect, model, state, _wands((0, 0, 1.0), (0, 0, 1.0), left_tracked=False,
                                                    right_tracked=False)) == 0.0)
    one = _air(effect, model, state, _wands((0, 0, 1.0), (0, 0, 0)))                    # one wand blows
    assert one[0, 2] < 0.0


def test_inflow_acts_only_on_attached_films_and_end_particles_option():
    model, state = _disc_setup()
    state.film_state[0] = FilmState.BUBBLE
    assert np.all(_air(air_inflow.build({}, model), model, state, _wands((0, 0, 1), (0, 0, 1))) == 0.0)
    state.film_state[0] = FilmState.ATTACHED
    u = _air(air_inflow.build({"target": "end_particles"}, model), model, state, _wands((0, 0, 1), (0, 0, 1)))
    pushed = np.flatnonzero(u[:, 2] != 0.0)
    assert pushed.size > 0 and np.all(np.isin(pushed, air_inflow.end_particles(model).nonzero()[0]))


def test_inflow_air_at_a_point_is_resolution_independent():
    centres = []
    for rings in (6, 12):
        model, state = _disc_setup(rings)
        centres.append(_air(air_inflow.build({}, model), model, state, _wands((0, 0, 1), (0, 0, 1)))[0])
    assert np.allclose(centres[0], centres[1], rtol=1e-12)


def test_inflow_rejects_the_old_force_weighting():
    model, _ = _disc_setup()
    with pytest.raises(FilmError, match="weighting"):
        air_inflow.build({"weighting": "particle"}, model)


# ---------------------------------------------------------------- air transfer (Algorithm 2, Eq. 7, 8)

def _strip(nx=12, ny=5, dx=0.02):
    """Flat strip in the xy-plane; the right column is the wire (end particles), wands to the right."""
    x, tri = grid(nx, ny, dx)
    right = np.flatnonzero(np.isclose(x[:, 0], x[:, 0].max()))
    model = model_from_mesh(x, tri, right)
    return model, state_for(model, x, 1e-6), x, dx


def _wands_right(v=(1.0, 0.0, 0.0)) -> Control:
    return _wands(v, v, left=(0.3, -0.05, 0.0), right=(0.3, 0.15, 0.0))


def test_transfer_front_moves_one_ring_per_frame_against_the_wand_motion():
    model, state, x, dx = _strip()
    effect = air_transfer.build({"lambda_air": 0.6, "decay_time": 0.5, "gain": 0.0}, model)
    ctl = _wands_right()
    xmax = x[:, 0].max()
    for k in range(1, 6):
        assert np.all(_air(effect, model, state, ctl) == 0.0)      # gain 0: the film feels none of it
        has_air = np.linalg.norm(state.air, axis=1) > 0
        cols = np.round((xmax - x[has_air, 0]) / dx).astype(int)
        assert cols.max() == k                      # one ring further each frame
        assert np.all(state.air[has_air, 0] < 0)    # air flows left, opposite the wand
    assert np.all(state.air[np.isclose(x[:, 0], xmax)] == 0.0)   # senders' air deleted (Algorithm 2 line 9)


def test_transfer_is_bounded_by_the_wand_speed_and_decays():
    model, state, x, dx = _strip()
    effect = air_transfer.build({"decay_time": 0.2, "h_wire": 5.0, "area_wm": 20.0}, model)
    ctl = _wands_right((2.0, 0.0, 0.0))
    for _ in range(40):
        u = _air(effect, model, state, ctl)
        assert np.linalg.norm(state.air, axis=1).max() <= 2.0 * (1 + 1e-12)
        assert np.linalg.norm(u, axis=1).max() <= 2.0 * (1 + 1e-12)
    for _ in range(30):                              # the wand stops: the air leaves and decays to nothing
        _air(effect, model, state, Control())
    assert np.all(state.air == 0.0)


def test_transfer_gate_lambda_air_blocks_air_across_the_flow():
    model, state, x, dx = _strip()
    effect = air_transfer.build({"gain": 0.0}, model)
    for _ in range(3):
        _air(effect, model, state, _wands_right((0.0, 0.0, 1.0)))   # air normal to the flat film
    assert np.all(state.air == 0.0)


def test_transfer_adds_gain_times_the_air_on_attached_films_only():
    model, state, x, dx = _strip()
    effect = air_transfer.build({"gain": 0.5}, model)
    ctl = _wands_right()
    for _ in range(4):
        u = _air(effect, model, state, ctl)
    free = model.inv_mass > 0
    assert np.abs(u[free]).max() > 0
    assert np.allclose(u[free], 0.5 * state.air[free], rtol=1e-12, atol=1e-15)
    state.film_state[0] = FilmState.BUBBLE
    assert np.all(_air(effect, model, state, ctl) == 0.0)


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
    assert not effect.per_substep
    u1 = _air(effect, model, state, Control())
    v = effect.volumes[0]
    assert state.film_volume0[0] == pytest.approx(v)          # stored at the first frame
    assert np.allclose(u1, state.air, rtol=1e-12)              # uncompressed: the circulating air itself
    state.film_volume0[0] = 2.0 * v                            # the bubble is now compressed to V0/2
    u2 = _air(effect, model, state, Control())
    assert effect.pressures[0] == pytest.approx(2.0 * air_pressure.PAPER_P0)
    assert np.allclose(u2, 2.0 * u1, rtol=1e-12)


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


# ---------------------------------------------------------------- air drag: the film follows the air

def _drag_setup(thickness=1e-6):
    model, state = _disc_setup()
    n = model.n_particles
    state.normal = np.tile([0.0, 0.0, 1.0], (n, 1))
    state.area = barycentric_areas(state.x, model.triangles)
    state.air_velocity = np.zeros((n, 3))
    return model, state


def _drag_substep(effect, model, state, control, h):
    """One substep of the drag alone: its per-frame targets, then the integrator's exact relaxation."""
    effect.frame(model, state, control, np.zeros_like(state.x), h)
    r = effect.relaxation()
    x = state.x.copy()
    relaxed_euler(state.x, state.v, np.zeros_like(state.x), model.inv_mass, h, r.target, r.normal, r.quadratic,
                  r.active, float(np.exp(-r.rate * h)))
    state.x[:] = x


def test_pressure_drag_is_the_exact_quadratic_law_and_never_overshoots_the_air():
    model, state = _drag_setup()
    drag = air_drag.build({"rate": 0.0, "drag_coefficient": 1.2}, model)
    free = np.flatnonzero(model.inv_mass > 0)
    i = free[0]
    k = 0.5 * 1.2 * 1.2 * state.area[i] * model.inv_mass[i]          # 1/m: dw/dt = -k w|w|
    state.v[:, 2] = 2.0
    state.air_velocity[:, 2] = -0.5                                   # film 2.5 m/s faster than its air
    ctl = _wands((0, 0, 0.5), (0, 0, 0.5))
    w0, t = 2.5, 0.0
    for h in (1e-4, 1e-3, 0.02, 1.0):                                 # any step: exact, monotone
        _drag_substep(drag, model, state, ctl, h)
        t += h
        w = state.v[i, 2] + 0.5
        assert w == pytest.approx(w0 / (1.0 + k * w0 * t), rel=1e-9)
        assert 0.0 <= w <= 2.5
    assert np.allclose(state.v[free, :2], 0.0)                        # only the normal component


def test_attached_films_are_dragged_no_faster_than_the_fastest_wand():
    model, state = _drag_setup()
    drag = air_drag.build({"rate": 0.0, "drag_coefficient": 2.0}, model)
    state.air_velocity[:, 2] = -50.0                                  # an absurd air field
    ctl = _wands((0, 0, 0.7), (0, 0, 0.3))
    for _ in range(200):
        _drag_substep(drag, model, state, ctl, 1e-3)
    free = model.inv_mass > 0
    assert np.all(state.v[free, 2] >= -0.7 * (1 + 1e-9))
    assert np.all(state.v[free, 2] < -0.6)


@settings(max_examples=25, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**31 - 1), h=st.floats(1e-5, 0.05), cd=st.floats(0.1, 10.0))
def test_drag_alone_moves_every_particle_monotonically_toward_its_air(seed, h, cd):
    model, state = _drag_setup()
    rng = np.random.default_rng(seed)
    drag = air_drag.build({"rate": 0.0, "drag_coefficient": cd}, model)
    state.v[:] = rng.normal(0.0, 3.0, size=state.v.shape)
    state.air_velocity[:] = rng.normal(0.0, 1.0, size=state.v.shape)
    state.film_state[0] = FilmState.BUBBLE                            # uncapped air
    w_prev = np.abs(state.v[:, 2] - state.air_velocity[:, 2])
    sign = np.sign(state.v[:, 2] - state.air_velocity[:, 2])
    for _ in range(10):
        _drag_substep(drag, model, state, Control(), h)
        w = state.v[:, 2] - state.air_velocity[:, 2]
        free = model.inv_mass > 0
        assert np.all(np.abs(w[free]) <= w_prev[free] * (1 + 1e-12))
        assert np.all(np.sign(w[free]) * sign[free] >= 0)             # never crosses the air's speed
        w_prev = np.abs(w)
