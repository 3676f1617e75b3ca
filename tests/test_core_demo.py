"""The default scene driven by the blow-and-close gesture: a film inflates, pinches off, a smaller film follows."""
from __future__ import annotations

import numpy as np

import bubble_ros.core.integrate  # noqa: F401
from bubble_ros.core.model import Control, FilmState  # noqa: E402
from bubble_ros.core.scene import InputSource, load_scene  # noqa: E402
from bubble_ros.core.simulation import Simulation  # noqa: E402
from bubble_ros.core.topology import boundary_edge_count  # noqa: E402
from bubble_ros.input.stabilizer import StabilizerConfig, WandStabilizer  # noqa: E402
from bubble_ros.input.synthetic import Gesture, SyntheticSource  # noqa: E402


def _film_range(sim: Simulation, k: int) -> tuple[int, int]:
    return int(sim.model.film_offsets[k]), int(sim.model.film_offsets[k + 1])


def test_default_scene_blows_a_bubble_and_a_smaller_film_follows():
    scene = load_scene("default")
    assert scene.input.source is InputSource.BLOW_AND_CLOSE
    sim = Simulation(scene)
    src = SyntheticSource(Gesture(scene.input.source.value), seed=0)
    stab = WandStabilizer(StabilizerConfig())

    def wands(t: float) -> tuple[np.ndarray, np.ndarray]:
        left, right = src.truth_wrists(t)
        return stab.camera_to_world(left), stab.camera_to_world(right)

    first_size = None
    bubble_at = None           # (time, bubble centroid, wand midpoint) right after the pinch-off
    away = 0.0
    new_film_size = None
    levels = []
    dt = scene.frame_dt
    while sim.time < 4.6 and new_film_size is None:
        t = sim.time
        (l0, r0), (l1, r1) = wands(t), wands(t + dt)
        bubbles_before = sim.counters["bubbles"]
        sim.step(Control(left=l0, right=r0, left_velocity=(l1 - l0) / dt, right_velocity=(r1 - r0) / dt))
        assert np.all(np.isfinite(sim.state.x)) and np.all(np.isfinite(sim.state.thickness))
        levels.append(sim.solution.level)
        k = sim.attached_film()
        if first_size is None and k is not None:
            first_size = np.subtract(*_film_range(sim, k)[::-1])
        if sim.counters["bubbles"] > bubbles_before and bubble_at is None:
            (kb,) = np.flatnonzero(sim.state.film_state == FilmState.BUBBLE)
            a, b = _film_range(sim, kb)
            tri = sim.model.triangles[sim.model.film_of_vertex[sim.model.triangles[:, 0]] == kb]
            assert boundary_edge_count(tri) == 0                      # a closed surface
            assert sim.snapshot().film_volumes[kb] > 0.0
            assert sim.state.thickness[a:b].min() > 30e-9              # no spurious burst at the seam
            bubble_at = (sim.time, sim.state.x[a:b].mean(axis=0), 0.5 * (l0 + r0))
        elif bubble_at is not None:
            kbs = np.flatnonzero(sim.state.film_state == FilmState.BUBBLE)
            if kbs.shape[0] and sim.time < bubble_at[0] + 0.3:
                a, b = _film_range(sim, int(kbs[0]))
                away = max(away, float(np.linalg.norm(sim.state.x[a:b].mean(axis=0) - bubble_at[1])))
                assert sim.snapshot().film_volumes[int(kbs[0])] > 0.0
        if bubble_at is not None and k is not None:
            new_film_size = np.subtract(*_film_range(sim, k)[::-1])
    assert sim.counters["bubbles"] >= 1 and bubble_at is not None
    assert away > 0.05                                                  # the bubble floats off the wands
    assert new_film_size is not None and new_film_size < 0.85 * first_size
    assert levels[-1] < levels[0] == 1.0              # exact: the level starts at the literal 1.0
