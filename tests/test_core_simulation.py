"""Simulation end to end on small films: wands drive the wire, pinch-off makes a bubble, compaction."""
from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

import bubble_ros.core.integrate  # noqa: F401
from bubble_ros.core.effects import base  # noqa: E402
from bubble_ros.core.errors import FilmError  # noqa: E402
from bubble_ros.core.model import Control, FilmState  # noqa: E402
from bubble_ros.core.scene import IntegratorKind, available_scenes, load_scene, scene_from_mapping  # noqa: E402
from bubble_ros.core.simulation import Simulation  # noqa: E402
from bubble_ros.core.tools import slerp_on_loop  # noqa: E402
from bubble_ros.core.topology import boundary_edge_count  # noqa: E402

LEFT0, RIGHT0 = np.array([-0.35, 0.0, 1.3]), np.array([0.35, 0.0, 1.3])


def _scene(effects=None, wind=(0.0, 0.0, 0.0), **tool):
    tool = {"particles": 300, "w_e": 0.03, **tool}
    if effects is None:
        import bubble_ros.core.effects.surface_tension  # noqa: F401
        effects = {"surface_tension": {"w_E": 12.3, "w_e": 0.03}, "gravity": {},
                   "air_drag": {"rate": 10.0, "wind": list(wind)}}
    return scene_from_mapping({"name": "test", "tool": tool, "effects": effects})


def _frames(sim, left_fn, right_fn, frames):
    for _ in range(frames):
        t = sim.time
        sim.step(Control(left=left_fn(t), right=right_fn(t)))


def test_small_film_steps_finitely_and_snapshot_has_the_design_dtypes():
    sim = Simulation(_scene())
    _frames(sim, lambda t: LEFT0 + [0, 0.3 * t, 0], lambda t: RIGHT0 + [0, 0.3 * t, 0], 25)
    assert sim.time == pytest.approx(0.5)
    snap = sim.snapshot()
    n = sim.model.n_particles
    assert snap.positions.dtype == np.float32 and snap.positions.shape == (n, 3)
    assert np.all(np.isfinite(snap.positions)) and np.all(np.isfinite(snap.thickness))
    assert snap.thickness.dtype == np.float32 and np.all(snap.thickness > 0)
    assert snap.triangles.dtype == np.uint32 and snap.film_offsets.dtype == np.uint32
    assert snap.film_states.tolist() == [FilmState.ATTACHED] and snap.film_offsets.tolist() == [0, n]
    assert snap.wire.dtype == np.float32 and snap.air_flow.shape == (n,) and snap.droplet_radii.shape == (0,)
    assert set(sim.timings) == {"surface_tension", "gravity", "air_drag", "wire", "topology", "geometry",
                                "integrate", "total"}
    assert sim.substeps >= 1


def test_boundary_follows_the_wands():
    sim = Simulation(_scene())
    left, right = LEFT0 + [0.05, 0.2, 0.1], RIGHT0 + [-0.05, 0.25, -0.05]
    ramp = lambda t: min(t / 0.3, 1.0)  # noqa: E731
    _frames(sim, lambda t: LEFT0 + (left - LEFT0) * ramp(t), lambda t: RIGHT0 + (right - RIGHT0) * ramp(t), 20)
    m, x = sim.model, sim.state.x
    assert np.allclose(sim.wire.points[0], left) and np.allclose(sim.wire.points[sim.wire.half], right)
    assert np.allclose(x[m.boundary], slerp_on_loop(sim.wire.points, m.boundary_wire))
    assert np.allclose(x[m.boundary[0]], left)
    assert np.all(m.inv_mass[m.boundary] == 0)


def test_pinch_off_makes_a_closed_bubble_and_a_smaller_film_follows():
    sim = Simulation(_scene(floor_z=0.2, wind=(0.0, 1.0, 0.0)))   # the wind bulges the film
    n_first = sim.model.n_particles
    mid = 0.5 * (LEFT0 + RIGHT0)
    close = lambda t: min(max((t - 0.6) / 0.4, 0.0), 1.0)  # noqa: E731
    _frames(sim, lambda t: LEFT0 + (mid - LEFT0) * close(t) + [-0.02, 0, 0],
            lambda t: RIGHT0 + (mid - RIGHT0) * close(t) + [0.02, 0, 0], 55)
    assert sim.counters["bubbles"] == 1 and sim.attached_film() is None
    assert sim.solution.level == pytest.approx(0.75)
    (k,) = np.flatnonzero(sim.state.film_state == FilmState.BUBBLE)
    m = sim.model
    a, b = m.film_offsets[k], m.film_offsets[k + 1]
    tri = m.triangles[m.film_of_vertex[m.triangles[:, 0]] == k]
    assert boundary_edge_count(tri) == 0
    assert np.all(m.inv_mass[a:b] > 0) and m.boundary.shape[0] == 0
    assert sim.state.film_volume0[k] > 0 and sim.snapshot().film_volumes[k] > 0
    z0 = sim.state.x[a:b, 2].mean()
    gen = m.generation
    # reopen: after the respawn delay a new, smaller film appears on the wire; the bubble keeps falling
    _frames(sim, lambda t: mid + [-0.35, 0, 0], lambda t: mid + [0.35, 0, 0], 20)
    k_new = sim.attached_film()
    assert k_new is not None and sim.model.generation > gen
    n_new = sim.model.film_offsets[k_new + 1] - sim.model.film_offsets[k_new]
    assert n_new < 0.85 * n_first
    kb = int(np.flatnonzero(sim.state.film_state == FilmState.BUBBLE)[0])
    assert sim.state.x[sim.model.film_offsets[kb]:sim.model.film_offsets[kb + 1], 2].mean() < z0 - 0.05
    # the bubble sinks at a giant bubble's slow pace (air drag), reaches floor_z and is removed
    _frames(sim, lambda t: mid + [-0.35, 0, 0], lambda t: mid + [0.35, 0, 0], 10)
    span = slice(sim.model.film_offsets[kb], sim.model.film_offsets[kb + 1])
    sink = float(sim.state.v[span, 2].mean())
    assert -1.0 < sink < -0.02
    frames = int((sim.state.x[span, 2].min() - 0.2) / -sink / 0.02 * 1.5) + 20
    _frames(sim, lambda t: mid + [-0.35, 0, 0], lambda t: mid + [0.35, 0, 0], frames)
    assert sim.counters["bubbles_removed"] == 1 and list(sim.state.film_state) == [FilmState.ATTACHED]


def test_single_ring_flicked_through_its_plane_pinches_off():
    sim = Simulation(_scene(kind="single_ring", ring_normal0=(0.0, 1.0, 0.0), flick_speed=2.0, right0=(0.0, 0.0, 1.2)))
    pos = np.array([0.0, 0.0, 1.2])
    for i in range(40):
        speed = 0.3 if i < 30 else 3.0
        pos = pos + [0.0, speed * 0.02, 0.0]
        sim.step(Control(left=np.zeros(3), right=pos, right_velocity=np.array([0.0, speed, 0.0])))
        if sim.counters["bubbles"]:
            break
    assert i >= 30 and sim.counters["bubbles"] == 1
    (k,) = np.flatnonzero(sim.state.film_state == FilmState.BUBBLE)
    m = sim.model
    assert boundary_edge_count(m.triangles[m.film_of_vertex[m.triangles[:, 0]] == k]) == 0
    assert sim.state.film_volume0[k] > 0


def test_compaction_bumps_generation_and_rebuilds_effects():
    sim = Simulation(_scene())
    sim.step(Control(left=LEFT0, right=RIGHT0))
    interior = np.setdiff1d(np.arange(sim.model.n_particles), sim.model.boundary)[:10]
    n, gen = sim.model.n_particles, sim.model.generation
    sim.state.alive[interior] = False
    sim.step(Control(left=LEFT0, right=RIGHT0))
    assert sim.model.generation == gen + 1 and sim.model.n_particles == n - 10
    assert sim.counters["compactions"] == 1 and np.all(sim.state.alive)
    spring = dict(sim.effects)["surface_tension"]
    assert spring.ring_rest.shape == sim.model.ring_nbr.shape
    assert np.all(np.isfinite(sim.state.x))


def test_a_burst_film_is_replaced_after_the_respawn_delay():
    sim = Simulation(_scene(respawn_delay=0.2))
    sim.step(Control(left=LEFT0, right=RIGHT0))
    sim.state.alive[:] = False                               # as bursting would mark them
    sim.step(Control(left=LEFT0, right=RIGHT0))
    assert sim.attached_film() is None and sim.model.n_particles == 0
    _frames(sim, lambda t: LEFT0, lambda t: RIGHT0, 8)
    assert sim.attached_film() is None
    _frames(sim, lambda t: LEFT0, lambda t: RIGHT0, 4)
    assert sim.attached_film() is not None and sim.counters["films"] == 2 and sim.counters["bubbles"] == 0


def test_first_control_far_from_the_scene_tips_reseats_the_tool():
    sim = Simulation(_scene())
    gen = sim.model.generation
    left, right = np.array([-0.3, 1.3, -0.35]), np.array([0.3, 1.3, -0.33])
    sim.step(Control(left=left, right=right))
    m, x = sim.model, sim.state.x
    assert m.generation > gen and sim.counters["films"] == 2 and m.n_films == 1
    assert np.allclose(x[m.boundary[0]], left) and np.allclose(sim.wire.points[sim.wire.half], right)
    assert np.abs(sim.state.v).max() < 1.0                           # no yank across the room
    late = Simulation(_scene())
    late.step(Control(left=np.zeros(3), right=np.zeros(3), left_tracked=False, right_tracked=False))
    assert late.counters["films"] == 1                               # untracked tips never seat the tool
    late.step(Control(left=left, right=right))
    assert late.counters["films"] == 2 and np.allclose(late.state.x[late.model.boundary[0]], left)
    stay = Simulation(_scene(seat_on_first_control=False))
    stay.step(Control(left=left, right=right))
    assert stay.counters["films"] == 1


def test_bad_control_and_missing_effect_module_raise_film_error(monkeypatch):
    sim = Simulation(_scene(effects={"gravity": {}}))
    with pytest.raises(FilmError, match="control.left"):
        sim.step(Control(left=np.array([np.nan, 0, 0]), right=RIGHT0))
    monkeypatch.setitem(base.EFFECT_MODULES, "air_drag", "module_not_written_yet")
    with pytest.raises(FilmError, match="air_drag"):
        Simulation(_scene(effects={"gravity": {}, "air_drag": {}}))


def test_an_effect_not_listed_is_never_imported():
    code = (
        "import sys, numpy as np\n"
        "from bubble_ros.core.scene import scene_from_mapping\n"
        "from bubble_ros.core.simulation import Simulation\n"
        "from bubble_ros.core.model import Control\n"
        "s = Simulation(scene_from_mapping({'tool': {'particles': 200}, 'effects': {'gravity': {}}}))\n"
        "s.step(Control(left=np.array([-0.35, 0, 1.3]), right=np.array([0.35, 0, 1.3])))\n"
        "print(sorted(m.rsplit('.', 1)[1] for m in sys.modules if m.startswith('bubble_ros.core.effects.')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split("\n")[-2] == "['base', 'gravity']"


@pytest.mark.parametrize("name", available_scenes())
def test_every_shipped_scene_builds_and_steps(name):
    scene = load_scene(name)
    scene = dataclasses.replace(scene, tool=dataclasses.replace(scene.tool, particles=300))
    sim = Simulation(scene)
    left, right = np.array(scene.tool.left0), np.array(scene.tool.right0)
    for _ in range(3):
        v = np.array([0.0, 0.5, 0.0])
        sim.step(Control(left=left + v * sim.time, right=right + v * sim.time, left_velocity=v, right_velocity=v))
    assert np.all(np.isfinite(sim.state.x)) and set(scene.effects) <= set(sim.timings)


def test_implicit_integrator_takes_one_step_per_frame_and_stays_finite():
    base_scene = _scene(wind=(0.0, 1.0, 0.0))
    implicit = dataclasses.replace(base_scene.integrator, method=IntegratorKind.IMPLICIT)
    scene = dataclasses.replace(base_scene, integrator=implicit)
    sim = Simulation(scene)
    _frames(sim, lambda t: LEFT0, lambda t: RIGHT0, 20)
    assert sim.substeps == 1 and np.all(np.isfinite(sim.state.x))
    assert sim.state.x[:, 1].max() > 0.01                                 # the wind bulges the film


def test_boundary_moves_within_the_frame_not_in_one_jump():
    sim = Simulation(_scene())
    sim.step(Control(left=LEFT0, right=RIGHT0))
    b = sim.model.boundary
    seen = []
    effect = dict(sim.effects)["surface_tension"]          # a per-substep effect sees every substep
    effect.run_substeps = lambda m, s, run: False          # of the Python loop (the one-call kernel: same bits)
    original = effect.apply
    effect.apply = lambda m, s, c, f, h: (seen.append(s.x[b[0]].copy()), original(m, s, c, f, h))
    sim.step(Control(left=LEFT0 + [0.0, 0.1, 0.0], right=RIGHT0 + [0.0, 0.1, 0.0]))
    y = np.array(seen)[:, 1]
    assert sim.substeps > 2 and np.all(np.diff(y) > 0) and y[-1] < 0.1 and y[0] >= 0.0


def test_solution_control_sequence_of_figure_9():
    sim = Simulation(_scene(particles=240, solution_per_bubble=0.25, min_solution=0.5, max_bubbles=1,
                            wind=(0.0, 1.0, 0.0)))
    mid = 0.5 * (LEFT0 + RIGHT0)
    sizes = []
    for _ in range(4):
        k = sim.attached_film()
        if k is None:
            break
        sizes.append(int(sim.model.film_offsets[k + 1] - sim.model.film_offsets[k]))
        t0 = sim.time
        def half(t: float, t0: float = t0) -> np.ndarray:
            return 0.5 * (RIGHT0 - LEFT0) * (1.0 - 0.95 * min(max((t - t0 - 0.55) / 0.2, 0.0), 1.0))
        _frames(sim, lambda t, half=half: mid - half(t), lambda t, half=half: mid + half(t), 40)
        _frames(sim, lambda t: LEFT0, lambda t: RIGHT0, 16)
    assert sim.counters["bubbles"] == 3 and sim.attached_film() is None     # level 0.25 < min_solution
    assert sim.solution.level == pytest.approx(0.25)
    ratios = np.array(sizes) / sizes[0]
    assert np.allclose(ratios, [1.0, 0.75, 0.5], atol=0.06)


def test_initial_thickness_is_physical_and_independent_of_the_resolution():
    from bubble_ros.core.tools import initial_thickness
    medians = []
    for particles in (300, 2400):
        sim = Simulation(_scene(particles=particles))
        medians.append(float(np.median(sim.state.thickness)))
        assert np.all(sim.state.thickness > 0)
    e0 = initial_thickness(_scene().tool)
    assert e0 == pytest.approx(0.9375e-6)                 # w_e = 0.03 at the paper's resolution
    assert medians == pytest.approx([e0, e0], rel=0.02)


def test_clamped_substeps_are_counted_and_the_film_stays_finite():
    base_scene = _scene(wind=(0.0, 1.0, 0.0))
    scene = dataclasses.replace(base_scene, integrator=dataclasses.replace(base_scene.integrator, max_substeps=2))
    sim = Simulation(scene)
    _frames(sim, lambda t: LEFT0 + [0, 0.3 * t, 0], lambda t: RIGHT0 + [0, 0.3 * t, 0], 10)
    assert sim.substeps == 2 and sim.counters["substeps_clamped"] == 10
    assert np.all(np.isfinite(sim.state.x)) and np.abs(sim.state.v).max() < 5.0
    assert sim.time == pytest.approx(0.2)


def test_bursting_is_linked_to_collisions_and_droplets_fall_without_film_particles():
    import bubble_ros.core.effects.bursting  # noqa: F401
    effects = {"surface_tension": {"w_E": 12.3, "w_e": 0.03}, "gravity": {}, "collisions": {},
               "bursting": {"lambda_thi": 30.0}}
    sim = Simulation(_scene(effects=effects, respawn_delay=5.0))
    sim.step(Control(left=LEFT0, right=RIGHT0))
    interior = np.setdiff1d(np.arange(sim.model.n_particles), sim.model.boundary)
    bubble_ros.core.effects.bursting.ignite(sim.state, interior[:1], sim.time)   # a poke: the crack runs over the film
    for _ in range(40):
        sim.step(Control(left=LEFT0, right=RIGHT0))
        if sim.model.n_particles == 0:
            break
    assert sim.model.n_particles == 0 and sim.counters["compactions"] >= 1
    z0 = sim.snapshot().droplet_positions[:, 2].copy()
    assert z0.shape[0] > 0
    sim.step(Control(left=LEFT0, right=RIGHT0))
    z1 = sim.snapshot().droplet_positions[:, 2]
    assert z1.shape[0] > 0 and np.all(z1[: min(len(z1), 50)] < z0[: min(len(z1), 50)])   # still falling


def test_compaction_passes_the_old_to_new_index_to_remap():
    sim = Simulation(_scene())
    sim.step(Control(left=LEFT0, right=RIGHT0))
    seen = []
    effect = dict(sim.effects)["gravity"]
    effect.remap = lambda index: seen.append(np.asarray(index).copy())
    interior = np.setdiff1d(np.arange(sim.model.n_particles), sim.model.boundary)[:5]
    n = sim.model.n_particles
    sim.state.alive[interior] = False
    sim.step(Control(left=LEFT0, right=RIGHT0))
    assert len(seen) == 1 and seen[0].shape == (n,)
    assert np.all(seen[0][interior] == -1) and np.sum(seen[0] >= 0) == n - 5


def test_a_bubble_that_reaches_the_floor_pops_there_when_the_scene_has_bursting():
    """With the bursting effect a sinking bubble bursts from its floor contact into droplets (not removed)."""
    effects = {"surface_tension": {"w_E": 12.3}, "gravity": {}, "air_drag": {"rate": 10.0, "wind": [0.0, 1.0, 0.0]},
               "bursting": {"lambda_thi": 30.0}}
    sim = Simulation(_scene(effects=effects, floor_z=0.2))
    mid = 0.5 * (LEFT0 + RIGHT0)
    close = lambda t: min(max((t - 0.6) / 0.4, 0.0), 1.0)  # noqa: E731
    _frames(sim, lambda t: LEFT0 + (mid - LEFT0) * close(t) + [-0.02, 0, 0],
            lambda t: RIGHT0 + (mid - RIGHT0) * close(t) + [0.02, 0, 0], 55)
    assert sim.counters["bubbles"] == 1
    for _ in range(1500):
        if sim.counters["bubbles_popped_on_floor"]:
            break
        _frames(sim, lambda t: mid + [-0.35, 0, 0], lambda t: mid + [0.35, 0, 0], 1)
    assert sim.counters["bubbles_popped_on_floor"] == 1 and sim.counters["bubbles_removed"] == 0
    droplets = 0
    for _ in range(30):
        _frames(sim, lambda t: mid + [-0.35, 0, 0], lambda t: mid + [0.35, 0, 0], 1)
        droplets = max(droplets, sim.snapshot().droplet_radii.shape[0])
    assert FilmState.BUBBLE not in sim.state.film_state            # the crack crossed it
    assert droplets > 0                                             # ... into droplets
