"""Collisions' parallel kernels: the candidate search and the per-substep scan give bitwise the same results
however the particles are split among threads, and a particle with more partners than a row holds loses none."""
from __future__ import annotations

import numpy as np
import pytest

from _effect_meshes import brute_force_self_contacts, disc, model_from_mesh, state_for
from bubble_ros.core.effects import collisions
from bubble_ros.core.model import Control

FRAME = 0.02


def _stacked_sheets(sheets: int, gap_fraction: float, rings: int = 6, seed: int = 0):
    """`sheets` discs (films) stacked `gap_fraction` × mean rest length apart, jittered in-plane (seeded),
    with random velocities: a crowded, non-degenerate contact zone."""
    x, tri, _ = disc(0.05, rings)
    n = len(x)
    gap = gap_fraction * model_from_mesh(x, tri).rest_length.mean()
    rng = np.random.default_rng(seed)
    layers = []
    for k in range(sheets):
        layer = x + [0.0, 0.0, k * gap]
        layer[:, :2] += rng.normal(scale=0.05 * gap, size=(n, 2))
        layers.append(layer)
    xs = np.vstack(layers)
    xs[:, 2] += 1.0
    model = model_from_mesh(xs, np.vstack([tri + k * n for k in range(sheets)]), film_sizes=[n] * sheets)
    state = state_for(model, xs, 1e-6)
    state.v[:] = rng.normal(scale=0.3, size=state.v.shape)
    return model, state


def _lists(effect):
    """The built candidate list: active particles, their segments and candidates."""
    k = effect._n_active
    return effect._active[:k].copy(), effect._seg[:k + 1].copy(), effect._cand[:effect._seg[k]].copy()


def _rows(effect, model, chunks=None):
    """The candidate rows of the effect's last build, searched again serially or in `chunks` parallel ranges."""
    m = int(effect._bucket_start[-1])
    found = np.full_like(effect._found, -7)
    n_found = np.full_like(effect._n_found, -7)
    args = (effect._s_idx, effect._s_pos, effect._x_build, effect._v_build, effect._s_mid, effect._s_cell,
            effect._bucket_start, effect._bucket_cell, effect._bucket_mixed, effect._bucket_box, effect._table,
            effect._window, effect.contact_distance + effect.skin, model.ring_ptr, model.ring_nbr, found, n_found)
    if chunks is None:
        collisions.candidate_rows(0, m, *args)
    else:
        collisions.candidate_rows_parallel(m, chunks, *args)
    return found[:m], n_found[:m]


@pytest.mark.parametrize("chunks", [1, 3, 17])
def test_the_candidate_list_does_not_depend_on_how_the_search_is_split(monkeypatch, chunks):
    model, state = _stacked_sheets(3, 0.4)
    reference = collisions.build({"ground": False}, model)
    reference.frame(model, state, Control(), np.zeros_like(state.x), FRAME)
    assert reference.candidates > 100
    serial, serial_n = _rows(reference, model)
    split, split_n = _rows(reference, model, chunks)           # chunk edges fall inside cells' runs
    assert np.array_equal(serial_n, split_n) and serial_n.sum() == reference.candidates
    for a in range(len(serial_n)):
        assert np.array_equal(serial[a, :serial_n[a]], split[a, :split_n[a]])
    monkeypatch.setattr(collisions, "PARALLEL_MIN", 0)          # the effect's own parallel path (> 1 thread)
    monkeypatch.setattr(collisions, "CHUNKS_PER_THREAD", chunks)
    parallel = collisions.build({"ground": False}, model)
    parallel.frame(model, state, Control(), np.zeros_like(state.x), FRAME)
    for a, b in zip(_lists(reference), _lists(parallel), strict=True):
        assert np.array_equal(a, b)


def test_a_crowded_particle_keeps_every_partner_beyond_the_row_width():
    model, state = _stacked_sheets(4, 0.3)
    effect = collisions.build({"ground": False, "contact_fraction": 1.0}, model)
    effect.frame(model, state, Control(), np.zeros_like(state.x), FRAME)
    partners = np.diff(effect._seg[:effect._n_active + 1])
    assert partners.max() > 2 * collisions.ROW_WIDTH           # the rows had to grow
    f = np.zeros_like(state.x)
    effect.apply(model, state, Control(), f, 1e-4)
    ref = brute_force_self_contacts(effect, model, state)
    assert np.abs(ref).max() > 0
    assert np.allclose(f, ref, rtol=1e-10, atol=1e-18)


def test_the_substep_scan_is_the_same_for_any_split():
    model, state = _stacked_sheets(2, 0.3)
    effect = collisions.build({"ground": True, "ground_z": 1.0 + 1e-4}, model)   # the lower sheet touches it
    effect.frame(model, state, Control(), np.zeros_like(state.x), FRAME)
    state.x += 1e-3 * state.v                                  # off the prediction
    state.x[5] = np.nan                                        # a NaN deviation is ignored
    listed = effect._listed.copy()
    listed[7] = False                                          # a live particle missing from the list
    results = []
    for scan in (collisions.substep_scan, collisions.substep_scan_parallel):
        for chunks in (1, 2, 5, len(state.x) + 3):
            for miss in (False, True):
                f = np.zeros_like(state.x)
                impact = np.zeros(len(state.x))
                burst = np.zeros(len(state.x), dtype=bool)
                box = np.zeros(6)
                z = np.zeros(3)
                spread = scan(chunks, state.x, state.v, model.mass, model.inv_mass, state.alive, effect._x_build,
                              effect._v_build, listed if miss else effect._listed, 1e-3, True, model.film_of_vertex,
                              state.film_state, collisions.BUBBLE, z, z, 0.0, z, z, 0.0, True, effect.ground_z, 9e4,
                              300.0, 1.75, f, impact, burst, box)
                results.append((miss, spread, f, impact, burst, box))
    for miss, spread, f, impact, burst, box in results:
        first = next(r for r in results if r[0] == miss)
        assert spread == first[1] or (np.isnan(spread) and np.isnan(first[1]))
        for a, b in zip((f, impact, burst, box), first[2:], strict=True):
            assert np.array_equal(a, b)
        if miss:
            assert spread == np.inf
        else:
            assert 0.0 < spread < np.inf and np.all(np.isfinite(box))
            assert np.abs(f[:, 2]).max() > 0 and impact.max() > 0    # the ground pushed, impacts recorded
