"""The one integrator loop (integrate.advance_frame): multi-rate effects, the fused spring pass, exact drag."""
from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

pytest.importorskip("numba")

from bubble_ros.core import integrate  # noqa: E402
from bubble_ros.core.effects import air_drag, gravity, surface_tension  # noqa: E402
from bubble_ros.core.effects.base import EffectBase  # noqa: E402
from bubble_ros.core.model import Control  # noqa: E402
from bubble_ros.core.scene import scene_from_mapping  # noqa: E402
from bubble_ros.core.simulation import Simulation  # noqa: E402

LEFT0, RIGHT0 = np.array([-0.35, 0.0, 1.3]), np.array([0.35, 0.0, 1.3])
EFFECTS = {"surface_tension": {"w_E": 12.3, "w_e": 0.03}, "gravity": {}, "air_drag": {"rate": 5.0},
           "air_inflow": {}, "air_transfer": {}, "air_pressure": {"form": "paper"}, "drainage": {},
           "bursting": {}}


def _sim(**tool) -> Simulation:
    return Simulation(scene_from_mapping({"name": "loop", "tool": {"particles": 400, "w_e": 0.03, **tool},
                                          "effects": EFFECTS}))


def _blow(sim: Simulation, frames: int) -> None:
    for _ in range(frames):
        t = sim.time
        wave = np.array([0.0, 0.25 * np.sin(2 * np.pi * t), 0.0])
        sim.step(Control(left=LEFT0 + wave, right=RIGHT0 + wave,
                         left_velocity=np.array([0.0, 0.5 * np.pi * np.cos(2 * np.pi * t), 0.0]),
                         right_velocity=np.array([0.0, 0.5 * np.pi * np.cos(2 * np.pi * t), 0.0])))


class _Counting(EffectBase):
    """Counts how often the loop calls each part of the protocol."""

    name = "counting"

    def __init__(self, per_substep: bool) -> None:
        self.per_substep = per_substep
        self.frames = 0
        self.substeps = 0

    def frame(self, model, state, control, forces, dt) -> None:  # noqa: ANN001
        self.frames += 1

    def apply(self, model, state, control, forces, h) -> None:  # noqa: ANN001
        self.substeps += 1


def test_frame_effects_run_once_per_frame_and_substep_effects_every_substep():
    sim = _sim()
    _blow(sim, 3)
    per_frame, per_substep = _Counting(False), _Counting(True)
    m, s = sim.model, sim.state
    springs = dict(sim.effects)["surface_tension"]
    report = integrate.advance_frame(m, s, Control(), [springs, per_frame, per_substep], 0.02)
    assert report.substeps > 3
    assert per_frame.frames == 1 and per_frame.substeps == 0
    assert per_substep.frames == 1 and per_substep.substeps == report.substeps


def test_gravity_is_a_frame_constant_force_carried_by_every_substep():
    sim = _sim()
    m, s = sim.model, sim.state
    free = m.inv_mass > 0
    s.v[:] = 0.0
    z0 = s.x[:, 2].copy()
    g = gravity.build({}, m)
    report = integrate.advance_frame(m, s, Control(), [g], 0.02)
    # free fall under symplectic Euler: v = g t exactly, x = x0 + g h² n(n+1)/2
    n, h = report.substeps, 0.02 / report.substeps
    assert s.v[free, 2] == pytest.approx(np.full(int(free.sum()), -9.81 * 0.02), rel=1e-12)
    assert s.x[free, 2] - z0[free] == pytest.approx(np.full(int(free.sum()), -9.81 * h * h * n * (n + 1) / 2),
                                                    rel=1e-12)
    assert np.all(s.x[~free, 2] == z0[~free])


def test_drag_relaxes_before_the_kick_so_the_slip_is_the_drag_force_balance():
    """A constant force F against the quadratic drag alone settles at the discrete balance k w² = (F/m)(1 + k w h),
    i.e. the physical k w² = F/m as h → 0 (relaxing after the kick would settle near w = 1/(k h) instead)."""
    sim = _sim()
    m, s = sim.model, sim.state
    drag = air_drag.build({"rate": 0.0, "drag_coefficient": 1.2}, m)
    s.normal = np.tile([0.0, 0.0, 1.0], (m.n_particles, 1))
    s.v[:] = 0.0
    push = _Push(m.mass * 0.5)                          # 0.5 m/s² along the normal
    for _ in range(200):
        report = integrate.advance_frame(m, s, Control(), [drag, push], 0.02)
        s.normal = np.tile([0.0, 0.0, 1.0], (m.n_particles, 1))
    r = drag.relaxation()
    i = int(np.flatnonzero(r.active & (r.quadratic > 0))[0])
    w, k, h = s.v[i, 2], r.quadratic[i], 0.02 / report.substeps
    assert report.substeps >= 15
    assert w > 0.0 and k * w * w == pytest.approx(0.5 * (1.0 + k * w * h), rel=1e-6)
    assert k * w * w == pytest.approx(0.5, rel=0.05)


class _Push(EffectBase):
    """A constant normal force as a per-substep effect (a stand-in for the springs' pull)."""

    name = "push"

    def __init__(self, force_z: np.ndarray) -> None:
        self.force_z = force_z

    def apply(self, model, state, control, forces, h) -> None:  # noqa: ANN001
        forces[:, 2] += self.force_z

    def omega_sq_bound(self, model, state) -> float:  # noqa: ANN001
        return 2.6e6                                    # ~21 substeps per frame: h ≈ 1 ms


def test_one_loop_guard_redo_uses_refine_times_the_substeps():
    sim = _sim()
    _blow(sim, 3)
    m, s = sim.model, sim.state
    effects = [e for _, e in sim.effects]
    base = integrate.advance_frame(m, copy.deepcopy(s), Control(), effects, 0.02)
    redo = integrate.advance_frame(m, copy.deepcopy(s), Control(), effects, 0.02, refine=4)
    assert redo.substeps == 4 * base.substeps


def test_the_loop_needs_a_spring_jacobian_for_the_implicit_method():
    sim = _sim()
    m, s = sim.model, sim.state
    with pytest.raises(Exception, match="Jacobian"):
        integrate.advance_frame(m, s, Control(), [gravity.build({}, m)], 0.02,
                                integrator=integrate.Integrator.IMPLICIT)
    springs = surface_tension.build({"w_E": 12.3, "w_e": 0.03}, m)
    report = integrate.advance_frame(m, s, Control(), [springs], 0.02, integrator=integrate.Integrator.IMPLICIT,
                                     implicit_substeps=2)
    assert report.substeps == 2 and np.all(np.isfinite(s.x))


def test_the_simulator_runs_what_advance_frame_runs():
    """Simulation.step and a bare advance_frame on the same state give the same film (one loop)."""
    sim = _sim()
    _blow(sim, 5)
    twin = copy.deepcopy(sim)
    ctl = Control(left=LEFT0, right=RIGHT0)
    sim.step(ctl)
    twin.wire.update(ctl, 0.02)
    moved = twin._as_moved(ctl)
    twin.solution.update(moved, 0.02)
    twin._topology()
    twin._drive_boundary(0.02)
    twin._update_geometry()
    integrate.advance_frame(twin.model, twin.state, moved, [e for _, e in twin.effects], 0.02,
                            safety=twin.scene.integrator.safety, forces=np.zeros_like(twin.state.x),
                            kinematic_target=twin._boundary_target)
    twin.state.x[twin.model.boundary] = twin._boundary_target
    assert np.array_equal(sim.state.x, twin.state.x)
    assert dataclasses.asdict(sim.last_report)["substeps"] == sim.substeps


class _LoopedSprings(surface_tension.SurfaceTension):
    """The springs without their one-call substep kernel: advance_frame's Python loop over `apply`."""

    def run_substeps(self, model, state, run) -> bool:  # noqa: ANN001
        return False


@pytest.mark.parametrize("drag", [True, False])
def test_the_one_call_substep_kernel_gives_the_bits_of_the_python_loop(drag):
    """surface_tension.run_substeps (springs, frame forces, relaxation, kick, drift and the wire glide in one numba
    call) gives the same film, bit for bit, as advance_frame looping over `apply` and the integration pass."""
    air = ("air_drag", "air_inflow", "air_transfer")
    effects = dict(EFFECTS) if drag else {k: v for k, v in EFFECTS.items() if k not in air}
    scene = scene_from_mapping({"name": "loop", "tool": {"particles": 400, "w_e": 0.03}, "effects": effects})
    fused, looped = Simulation(scene), Simulation(scene)
    springs = next(i for i, (name, _) in enumerate(looped.effects) if name == "surface_tension")
    params = looped.effects[springs][1].params
    looped.effects[springs] = ("surface_tension", _LoopedSprings(params, looped.model))
    for sim in (fused, looped):
        _blow(sim, 25)
    assert fused.substeps > 1 and fused.counters["bubbles"] == looped.counters["bubbles"]
    assert np.array_equal(fused.state.x, looped.state.x)
    assert np.array_equal(fused.state.v, looped.state.v)
    assert fused.timings["integrate"] == 0.0 < looped.timings["integrate"]      # the kernel did integrate


def _disc_pair(light: float):
    """Two 5 cm disc films in one model (rims kinematic), the second `light` × the first's mass per particle."""
    from bubble_ros.apps.accuracy_cases import disc_film, model_from_mesh, state_for

    x, tri, rim = disc_film(0.05, 8)
    n = x.shape[0]
    x2 = np.concatenate([x, x + [0.2, 0.0, 0.0]])
    tri2 = np.concatenate([tri, tri + n])
    mass = np.concatenate([np.full(n, 1e-6), np.full(n, light * 1e-6)])
    pair = model_from_mesh(x2, tri2, np.concatenate([rim, rim + n]), mass, film_sizes=[n, n])
    singles = [model_from_mesh(x2[k * n:(k + 1) * n], tri, rim, m, film_sizes=[n])
               for k, m in enumerate((1e-6, light * 1e-6))]
    rng = np.random.default_rng(4)
    v = rng.normal(0.0, 0.05, (2 * n, 3))
    v[np.concatenate([rim, rim + n])] = 0.0
    stretched = x2 + 0.05 * (x2 - np.repeat([[0.0, 0.0, 0.0], [0.2, 0.0, 0.0]], n, axis=0)) * [1.0, 1.0, 0.0]
    pair_state = state_for(pair, stretched, 1e-6)
    pair_state.v[:] = v
    single_states = []
    for k, model in enumerate(singles):
        state = state_for(model, stretched[k * n:(k + 1) * n].copy(), 1e-6)
        state.v[:] = v[k * n:(k + 1) * n]
        single_states.append(state)
    return n, pair, pair_state, singles, single_states


def test_each_film_takes_its_own_substeps_and_moves_as_if_alone():
    """With two films and springs as the only per-substep force, each film gets the substeps of its own bound
    (film_parts_plan): the light film's 3× higher ω no longer sets the step of the other, and each film ends the
    frame with the same bits as the same film stepped alone."""
    n, pair, pair_state, singles, single_states = _disc_pair(light=1.0 / 9.0)
    effect = surface_tension.build({"kd": 1e-7}, pair)
    options = integrate.FrameOptions()
    parts = integrate.film_parts_plan(pair, pair_state, effect, 0.02, options, False)
    assert parts is not None and parts.n[1] >= 2.5 * parts.n[0] and parts.report.substeps == parts.n[1]
    report = integrate.advance_frame(pair, pair_state, Control(), [effect], 0.02, safety=options.safety)
    assert report.substeps == parts.n[1]
    for k, (model, state) in enumerate(zip(singles, single_states, strict=True)):
        alone = integrate.advance_frame(model, state, Control(), [surface_tension.build({"kd": 1e-7}, model)], 0.02,
                                        safety=options.safety)
        assert alone.substeps == parts.n[k]
        assert np.array_equal(pair_state.x[k * n:(k + 1) * n], state.x)
        assert np.array_equal(pair_state.v[k * n:(k + 1) * n], state.v)
