"""Collisions' per-frame broad phase: never misses a contact a brute-force all-pairs search finds, rebuilds
when a particle leaves its predicted path, and is reused when nothing does."""
from __future__ import annotations

import copy

import numpy as np
import pytest

from _effect_meshes import brute_force_self_contacts, disc, model_from_mesh, state_for
from bubble_ros.core.effects import collisions
from bubble_ros.core.model import Control

FRAME = 0.02


def _two_sheets(gap: float, tilt: float = 0.0, rings: int = 6):
    """Two stacked discs (two films) `gap` m apart in z at z = 1, the upper one tilted by `tilt` (rad) about x."""
    x, tri, _ = disc(0.05, rings)
    n = len(x)
    upper = x.copy()
    upper[:, 1], upper[:, 2] = x[:, 1] * np.cos(tilt), x[:, 1] * np.sin(tilt) + gap
    x2 = np.vstack([x, upper])
    x2[:, 2] += 1.0
    model = model_from_mesh(x2, np.vstack([tri, tri + n]), film_sizes=[n, n])
    return model, state_for(model, x2, 1e-6), n


def _forces(effect, model, state, h=1e-4, control=None):
    f = np.zeros_like(state.x)
    effect.apply(model, state, control or Control(), f, h)
    return f


@pytest.mark.parametrize("speed", [0.5, 1.5, 3.0])
def test_sheets_approaching_at_wand_speeds_match_brute_force_every_substep(speed):
    # the sheets close at `speed` and the upper one slides sideways: each frame they move many times the
    # reach, so a list built at the frame start without the predicted motion would miss the contacts
    model, state, n = _two_sheets(gap=0.03, tilt=0.15)
    effect = collisions.build({"ground": False, "contact_omega": 2000.0}, model)
    state.v[:n, 2] = 0.5 * speed
    state.v[n:, 2] = -0.5 * speed
    state.v[n:, 0] = 0.3 * speed
    substeps = 100
    h = FRAME / substeps
    seen = 0
    worst = 0.0
    for _ in range(int(round(0.08 / FRAME))):
        effect.frame(model, state, Control(), np.zeros_like(state.x), FRAME)
        for _ in range(substeps):
            f = _forces(effect, model, state, h)
            ref = brute_force_self_contacts(effect, model, state)
            scale = max(float(np.abs(ref).max()), 1e-30)
            worst = max(worst, float(np.abs(f - ref).max()) / scale)
            seen += int(np.count_nonzero(np.abs(ref).max(axis=1) > 0))
            state.v += h * f / model.mass[:, None]
            state.x += h * state.v
    assert seen > 50                                        # the sheets did meet
    assert worst < 1e-9                                     # and every contact was in the list, every substep


def test_sheets_never_interpenetrate_with_the_frame_broad_phase():
    model, state, n = _two_sheets(gap=0.02)
    effect = collisions.build({"ground": False, "contact_omega": 3000.0}, model)
    state.v[:n, 2] = 1.0
    state.v[n:, 2] = -1.0                                   # 2 m/s closing
    substeps = 200
    h = FRAME / substeps
    for _ in range(3):
        effect.frame(model, state, Control(), np.zeros_like(state.x), FRAME)
        for _ in range(substeps):
            f = _forces(effect, model, state, h)
            state.v += h * f / model.mass[:, None]
            state.x += h * state.v
            assert np.all(state.x[n:, 2] > state.x[:n, 2])   # each upper particle stays above its twin
    assert np.all(state.v[n:, 2] > 0) and np.all(state.v[:n, 2] < 0)   # they bounced


def test_a_particle_jumping_farther_than_the_skin_mid_frame_triggers_a_rebuild():
    model, state, n = _two_sheets(gap=0.03)
    effect = collisions.build({"ground": False}, model)
    effect.frame(model, state, Control(), np.zeros_like(state.x), FRAME)
    builds = effect.list_builds
    for _ in range(5):
        assert np.all(_forces(effect, model, state) == 0.0)
    assert effect.list_builds == builds
    k = n + n // 2                                          # an upper particle jumps onto the lower sheet
    state.x[k] = state.x[n // 2] + [0.0, 0.0, 0.3 * effect.contact_distance]
    f = _forces(effect, model, state)
    assert effect.list_builds == builds + 1
    ref = brute_force_self_contacts(effect, model, state)
    assert np.abs(ref[k]).max() > 0
    assert np.allclose(f, ref, rtol=1e-10, atol=1e-18)


def test_the_list_is_reused_within_a_frame_when_particles_follow_their_prediction():
    model, state, n = _two_sheets(gap=0.3 * 0.05 / 6)       # in contact: a non-empty list
    effect = collisions.build({"ground": False}, model)
    rng = np.random.default_rng(1)
    state.v[:] = rng.normal(scale=0.5, size=state.v.shape)
    effect.frame(model, state, Control(), np.zeros_like(state.x), FRAME)
    builds = effect.list_builds
    assert effect.candidates > 0
    substeps = 80
    h = FRAME / substeps
    for _ in range(substeps):                               # fast, but exactly along the predicted paths
        f = _forces(effect, model, state, h)
        assert np.allclose(f, brute_force_self_contacts(effect, model, state), rtol=1e-10, atol=1e-18)
        state.x += h * state.v
    assert effect.list_builds == builds
    effect.frame(model, state, Control(), np.zeros_like(state.x), FRAME)
    assert effect.list_builds == builds + 1                 # one build per frame


def test_forces_do_not_depend_on_which_valid_list_is_used():
    # a lazily built static list, a per-frame swept list and a deep copy give bitwise the same forces:
    # the sum order is canonical (candidates sorted by j), whatever broad phase found them
    model, state, n = _two_sheets(gap=0.3 * 0.05 / 6, tilt=0.05)
    rng = np.random.default_rng(2)
    state.v[:] = rng.normal(scale=0.3, size=state.v.shape)
    params = {"ground": False, "contact_fraction": 1.0}     # several contacts per particle: the order matters
    lazy = collisions.build(params, model)
    framed = collisions.build(params, model)
    framed.frame(model, state, Control(), np.zeros_like(state.x), FRAME)
    twin = copy.deepcopy(framed)
    most = []
    f_lazy, f_framed, f_twin = [], [], []
    for e, out in ((lazy, f_lazy), (framed, f_framed), (twin, f_twin)):
        state.contact_max = 1
        out.append(_forces(e, model, state))
        most.append(state.contact_max)
    f_lazy, f_framed, f_twin = f_lazy[0], f_framed[0], f_twin[0]
    assert np.abs(f_lazy).max() > 0
    assert np.array_equal(f_lazy, f_framed) and np.array_equal(f_lazy, f_twin)
    assert most[0] == most[1] == most[2] > 1


def test_a_teleporting_particle_keeps_the_list_short_and_correct():
    model, state, n = _two_sheets(gap=0.03)
    effect = collisions.build({"ground": False}, model)
    state.v[0] = [1e300, 0.0, 0.0]                          # absurd speeds and places: not extrapolated
    state.v[1] = [0.0, 40.0, 0.0]                           # fast: its sweep is capped
    state.x[2] = [1e150, -1e150, 0.0]
    effect.frame(model, state, Control(), np.zeros_like(state.x), FRAME)
    assert effect.candidates < 4 * len(state.x)
    state.x[0] = state.x[n] - [0.0, 0.0, 0.2 * effect.contact_distance]   # it lands under the upper sheet
    f = _forces(effect, model, state)
    assert np.allclose(f, brute_force_self_contacts(effect, model, state), rtol=1e-10, atol=1e-18)
    assert np.abs(f[0]).max() > 0


def test_a_non_finite_particle_pushes_nobody():
    model, state, n = _two_sheets(gap=0.3 * 0.05 / 6)
    effect = collisions.build({"ground": False}, model)
    effect.frame(model, state, Control(), np.zeros_like(state.x), FRAME)
    state.x[n] = np.nan
    f = _forces(effect, model, state)
    assert np.all(np.isfinite(np.delete(f, n, axis=0)))
    assert np.abs(f).max() > 0                              # the other contacts still push


def test_impacts_and_burst_requests_are_cleared_when_the_contact_ends():
    model, state, n = _two_sheets(gap=0.3 * 0.05 / 6)
    effect = collisions.build({"ground": True, "ground_z": 1.0 + 1e-3}, model)   # the lower sheet is below it
    state.v[n:, 2] = -3.0                                  # fast approach: burst requests
    _forces(effect, model, state)
    assert state.burst_request[n:].all() and (effect.impact[:n] > 0).all()
    state.x[n:, 2] += 0.05                                  # apart, and off the ground
    state.x[:n, 2] += 0.01
    assert np.all(_forces(effect, model, state) == 0.0)
    assert not state.burst_request.any() and not effect.impact.any()
