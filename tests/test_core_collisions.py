"""Collisions: spatial-hash self-contacts, slip, impacts above λ_col, wand tips and ground."""
from __future__ import annotations

import numpy as np
import pytest

from _effect_meshes import brute_force_self_contacts, disc, icosphere, model_from_mesh, state_for
from bubble_ros.core.effects import bursting, collisions
from bubble_ros.core.errors import FilmError
from bubble_ros.core.model import Control, FilmState


def _two_discs(gap_fraction: float = 0.3, height: float = 1.0):
    """Two identical stacked discs (two films), `gap_fraction` × mean rest length apart in z."""
    x, tri, boundary = disc(0.05, 5)
    n = len(x)
    m0 = model_from_mesh(x, tri)
    gap = gap_fraction * m0.rest_length.mean()
    x2 = np.vstack([x, x + [0.0, 0.0, gap]])
    x2[:, 2] += height
    model = model_from_mesh(x2, np.vstack([tri, tri + n]), film_sizes=[n, n])
    return model, state_for(model, x2, 1e-6), n


def _apply(effect, model, state, control=None):
    f = np.zeros_like(state.x)
    effect.apply(model, state, control or Control(), f, 1e-3)
    assert np.all(np.isfinite(f))
    return f


def test_stacked_films_repel_along_the_normal_and_slip_tangentially():
    model, state, n = _two_discs()
    effect = collisions.build({"ground": False}, model)
    state.v[n:, 0] = 1.0                                   # upper film slides sideways
    f = _apply(effect, model, state)
    assert np.all(f[:n, 2] < 0) and np.all(f[n:, 2] > 0)   # pushed apart
    assert np.allclose(f[:, :2], 0.0, atol=1e-15)          # no friction: the films slip
    assert np.allclose(f.sum(axis=0), 0.0, atol=1e-15)     # momentum conserved
    assert state.contact_max == 1
    assert not state.burst_request.any()


def test_fast_impact_requests_a_burst_and_bursting_follows():
    model, state, n = _two_discs()
    coll = collisions.build({"ground": False, "lambda_col": 1.75}, model)
    state.v[n:, 2] = -1.0                                  # 1 m/s approach: below λ_col
    _apply(coll, model, state)
    assert coll.impact.max() == pytest.approx(1.0) and not state.burst_request.any()
    state.v[n:, 2] = -3.0
    f = _apply(coll, model, state)
    assert state.burst_request.all()
    assert np.all(f[n:, 2] > f[:n, 2])                     # damping resists the approach
    burst = bursting.build({}, model)
    burst.link({"bursting": burst, "collisions": coll})
    burst.frame(model, state, Control(), np.zeros_like(state.x), 1e-3)
    assert not state.alive.any()
    assert np.all(state.film_state == FilmState.BURSTING)


def test_spatial_hash_matches_brute_force():
    x, tri = icosphere(3, 0.05)
    rng = np.random.default_rng(3)
    x = x + rng.normal(scale=0.004, size=x.shape) - [0.05, 0.02, 0.3]    # crumpled, negative coordinates
    model = model_from_mesh(x, tri, mass=rng.uniform(0.5e-6, 2e-6, len(x)))
    state = state_for(model, x, 1e-6)
    state.v[:] = rng.normal(size=x.shape)
    effect = collisions.build({"ground": False, "contact_fraction": 0.9}, model)
    f = _apply(effect, model, state)
    pairs: list[int] = []
    ref = brute_force_self_contacts(effect, model, state, pairs)
    assert pairs[0] > 20
    assert np.allclose(f, ref, rtol=1e-10, atol=1e-18)


def test_ground_and_wand_tips_push_bubbles_but_not_the_attached_film():
    x, tri = icosphere(2, 0.05)
    x = x + [0.0, 0.0, 0.04]                               # bottom 1 cm below the ground
    model = model_from_mesh(x, tri)
    state = state_for(model, x, 1e-6, FilmState.BUBBLE)
    state.v[:, 2] = -2.0
    effect = collisions.build({"self_collision": False, "wand_radius": 0.03}, model)
    ctl = Control(left=np.array([0.05, 0.0, 0.04]), right=np.array([5.0, 5.0, 5.0]))
    f = _apply(effect, model, state, ctl)
    below = x[:, 2] < 0.0
    assert np.all(f[below, 2] > 0) and state.burst_request[below].all()
    state.v[:] = 0.0
    f = _apply(effect, model, state, ctl)
    away = x - ctl.left
    near_tip = (np.linalg.norm(away, axis=1) < 0.03) & (np.linalg.norm(away, axis=1) > 0) & ~below
    assert near_tip.sum() >= 3
    assert np.all(np.einsum("ij,ij->i", f[near_tip], away[near_tip]) > 0)   # pushed away from the tip
    state.film_state[0] = FilmState.ATTACHED
    state.x[:, 2] += 1.0                                   # lift off the ground: only the tip could act
    ctl.left = ctl.left + [0.0, 0.0, 1.0]
    assert np.all(_apply(effect, model, state, ctl) == 0.0)   # exact: no contact, forces never written


def test_stability_bound_counts_contacts_and_parameters_are_validated():
    model, state, n = _two_discs(0.3)
    effect = collisions.build({"contact_omega": 100.0}, model)
    _apply(effect, model, state)
    assert effect.omega_sq_bound(model, state) >= 100.0 ** 2 * 4
    with pytest.raises(FilmError, match="lambda_col"):
        collisions.build({"lambda_col": -1.0}, model)
    with pytest.raises(FilmError, match="unknown"):
        collisions.build({"bvh": True}, model)


def test_contacts_that_appear_later_are_found_and_the_list_is_reused():
    model, state, n = _two_discs(gap_fraction=3.0)
    effect = collisions.build({"ground": False}, model)
    d_c = effect.contact_distance
    assert np.all(_apply(effect, model, state) == 0.0)   # exact: no contact, forces never written
    gap = state.x[n, 2] - state.x[0, 2]
    steps = 60
    seen = False
    for _ in range(steps):                                  # lower the upper film through the contact distance
        state.x[n:, 2] -= (gap - 0.5 * d_c) / steps
        f = _apply(effect, model, state)
        now_close = state.x[n, 2] - state.x[0, 2] < d_c
        assert (np.abs(f).max() > 0) == now_close
        seen |= now_close
    assert seen
    assert effect.list_builds < steps // 4                  # the Verlet list was rebuilt only a few times


def test_moving_everything_together_keeps_the_candidate_list():
    model, state, n = _two_discs(0.3)
    effect = collisions.build({"ground": False}, model)
    f0 = _apply(effect, model, state)
    builds = effect.list_builds
    for _ in range(20):
        state.x += [0.01, -0.02, 0.005]                     # far more than the skin per step
        f = _apply(effect, model, state)
    assert effect.list_builds == builds
    assert np.allclose(f, f0, rtol=1e-6, atol=1e-18)
    state.x[:n, 0] += effect.skin + 1e-6                    # one film slides: skin/2 each from the mean
    _apply(effect, model, state)
    assert effect.list_builds == builds + 1
