"""Drainage (paper Eq. 14–15 and the lubrication law) conserves water and matches the Mysels profile."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from _effect_meshes import barycentric_areas, grid, icosphere, model_from_mesh, state_for
from bubble_ros.core.effects import drainage
from bubble_ros.core.errors import FilmError
from bubble_ros.core.model import Control

MU, RHO, G = 1e-3, 1000.0, 9.81


def _run(effect, model, state, steps: int, h: float) -> None:
    f = np.zeros_like(state.x)
    for _ in range(steps):
        effect.frame(model, state, Control(), f, h)
        state.time += h
    assert np.all(f == 0.0)                  # exact: drainage never writes forces


@pytest.mark.parametrize("law", ["paper", "lubrication"])
def test_bubble_drainage_conserves_water_and_thins_the_top(law):
    x, tri = icosphere(3, 0.1)
    model = model_from_mesh(x, tri)
    rng = np.random.default_rng(1)
    e0 = (150e-9, 250e-9) if law == "paper" else (10e-6, 20e-6)   # the paper drains ~2.5 nm/s
    state = state_for(model, x, rng.uniform(*e0, len(x)))
    effect = drainage.build({"law": law, "sticky": 20.0}, model)
    w0 = state.water.sum()
    steps, h = (500, 0.1) if law == "paper" else (200, 0.5)
    _run(effect, model, state, steps, h)
    assert state.water.sum() == pytest.approx(w0, rel=1e-12)
    assert np.all(state.water >= 0.0) and np.all(np.isfinite(state.thickness))
    band = np.digitize(x[:, 2], np.linspace(-0.1, 0.1, 5)[1:-1])
    medians = np.array([np.median(state.thickness[band == k]) for k in range(4)])
    assert np.all(np.diff(medians) < 0.0)                    # thinner at every band higher up
    assert medians[-1] < 0.9 * medians[0]


def test_paper_law_gives_a_profile_that_thickens_downward():
    nx, nz, dx = 4, 20, 0.01
    x, tri = grid(nx, nz, dx, plane="xz")
    model = model_from_mesh(x, tri)
    state = state_for(model, x, 200e-9)
    effect = drainage.build({"sticky": 25.0}, model)
    _run(effect, model, state, 500, 0.02)       # 10 s: the paper drains 1/Sticky nm per frame
    e = state.thickness.reshape(nz, nx)
    assert np.all(np.diff(e, axis=0) >= -1e-18)   # monotone, thinnest at the top
    assert e[0].max() < 200e-9 - 10e-9
    assert e[-1].min() > 200e-9


def test_horizontal_film_does_not_drain():
    x, tri = grid(6, 6, 0.01)
    model = model_from_mesh(x, tri)
    state = state_for(model, x, 1e-6)
    w0 = state.water.copy()
    _run(drainage.build({}, model), model, state, 50, 0.02)
    assert np.array_equal(state.water, w0)   # exact: in z = 0 no neighbour is downhill, nothing is moved


def test_lubrication_law_matches_mysels_profile():
    nx, nz, dx, e0 = 5, 31, 0.01, 20e-6
    x, tri = grid(nx, nz, dx, plane="xz")
    model = model_from_mesh(x, tri)
    state = state_for(model, x, e0)
    effect = drainage.build({"law": "lubrication", "viscosity": MU}, model)
    _run(effect, model, state, 1000, 0.1)        # t = 100 s
    z = np.arange(nz) * dx
    e = state.thickness.reshape(nz, nx)[:, nx // 2]
    mysels = np.sqrt(MU * np.maximum(z, 1e-12) / (RHO * G * state.time))
    sel = (z >= 0.05) & (z <= 0.28)
    # first-order upwind transport on a 1 cm lattice: ≤ 11 % high at 5 cm, ≤ 2 % below 15 cm
    assert np.all(np.abs(e[sel] / mysels[sel] - 1.0) < 0.12)
    assert np.all(np.abs(e[z >= 0.15][:-1] / mysels[z >= 0.15][:-1] - 1.0) < 0.03)


def test_dead_particles_keep_their_water():
    x, tri = grid(3, 10, 0.01, plane="xz")
    model = model_from_mesh(x, tri)
    state = state_for(model, x, 1e-6)
    state.alive[12:18] = False
    w0 = state.water.copy()
    _run(drainage.build({"law": "lubrication"}, model), model, state, 100, 1.0)
    assert np.array_equal(state.water[12:18], w0[12:18])   # exact: dead particles are skipped
    assert state.water.sum() == pytest.approx(w0.sum(), rel=1e-12)


def test_parameters_are_validated():
    x, tri = grid(3, 3, 0.01)
    model = model_from_mesh(x, tri)
    with pytest.raises(FilmError, match="sticky"):
        drainage.build({"sticky": 0.0}, model)
    with pytest.raises(FilmError, match="law"):
        drainage.build({"law": "magic"}, model)


def test_drainage_runs_on_accumulated_time_independent_of_substeps():
    x, tri = grid(4, 8, 0.01, plane="xz")
    results = []
    for h, steps in ((0.02, 50), (0.005, 200)):
        model = model_from_mesh(x, tri)
        state = state_for(model, x, 300e-9)
        _run(drainage.build({}, model), model, state, steps, h)
        results.append(state.water.copy())
    assert np.allclose(results[0], results[1], rtol=1e-9, atol=0.0)   # water > 0 everywhere: relative
    e = results[0] / barycentric_areas(x, tri)
    assert np.ptp(e) > 1e-10                                # it did drain (≈ 2.5 nm/s)


@settings(max_examples=25, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**31 - 1), law=st.sampled_from(["paper", "lubrication"]),
       h=st.floats(0.01, 5.0))
def test_drainage_conserves_and_stays_nonnegative_for_any_orientation(seed, law, h):
    x, tri = icosphere(2, 0.1)
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    x = x @ q.T                                                  # arbitrary rotation against gravity
    model = model_from_mesh(x, tri)
    state = state_for(model, x, rng.uniform(1e-9, 30e-6, len(x)))
    state.alive[rng.random(len(x)) < 0.1] = False
    w0 = state.water.copy()
    _run(drainage.build({"law": law}, model), model, state, 5, h)
    assert state.water.sum() == pytest.approx(w0.sum(), rel=1e-12)
    assert np.all(state.water >= 0.0) and np.all(np.isfinite(state.thickness)) and np.all(state.thickness >= 0)
    assert np.array_equal(state.water[~state.alive], w0[~state.alive])   # exact: dead particles are skipped
