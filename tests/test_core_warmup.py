"""Kernel warm-up: after core.warmup.warm_up no film event loads another numba kernel, and it changes no result.

The kernel census runs in fresh interpreters (an earlier test in this one would have loaded the kernels
already): once without the warm-up, where bursting and re-forming load kernels late (the defect), once with
it, where they load none. No timing is measured.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from bubble_ros.core import warmup
from bubble_ros.core.hard_cases import HardCase, blow_and_close_loop, prepare_scene
from bubble_ros.core.simulation import Simulation

# A film driven through blow-and-close (pinch-offs) and thinned every 3 s (bursts, droplets, new films), at a
# particle count other than the warm-up's own. Prints the kernels loaded before and after, and the counters.
CENSUS = textwrap.dedent("""
    import json, sys
    from bubble_ros.core import warmup
    from bubble_ros.core.hard_cases import HardCase, blow_and_close_loop, prepare_scene
    from bubble_ros.core.scene import load_scene
    from bubble_ros.core.simulation import Simulation

    name, warm = sys.argv[1], sys.argv[2] == "warm"
    report = warmup.warm_up(load_scene(name)) if warm else None
    scene = prepare_scene(name, HardCase.BLOW_AND_CLOSE_LOOP, particles=400)
    sim = Simulation(scene)
    controls = blow_and_close_loop(scene.tool, duration=9.0, frame_dt=scene.frame_dt)
    if not warm:                      # as a node without the warm-up: the first frames are stepped
        for _ in range(3):
            sim.step(next(controls))
    before = warmup.loaded_kernels()
    for k, control in enumerate(controls):
        if k % 150 == 100 and sim.model.n_particles:
            sim.state.water *= 1e-6   # the film thins below the burst threshold
        sim.step(control)
    print(json.dumps({"before": before, "after": warmup.loaded_kernels(), "counters": sim.counters,
                      "reached": [p.value for p in report.reached] if report else []}))
""")


def _census(scene: str, warm: bool) -> dict:
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", CENSUS, scene, "warm" if warm else "cold"], env=env,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def _grown(census: dict) -> dict[str, tuple[int, int]]:
    before, after = census["before"], census["after"]
    return {k: (before.get(k, 0), n) for k, n in after.items() if n > before.get(k, 0)}


@pytest.mark.parametrize("scene", ["default", "fig11b"])   # the two-wand rope and the single ring
def test_no_kernel_loads_after_the_warm_up_when_films_burst_and_form(scene):
    warm = _census(scene, warm=True)
    counters = warm["counters"]
    assert counters["bursts"] >= 2 and counters["films"] >= 3, counters
    assert counters["bubbles"] >= 1 or scene == "fig11b", counters    # blow-and-close pinches the rope, not a ring
    assert warm["reached"] == [p.value for p in warmup.Phase], warm["reached"]
    assert _grown(warm) == {}, "kernels loaded after the warm-up"


def test_without_the_warm_up_bursting_loads_kernels_late():
    """The census can fail: with only the first frames stepped, the film's later events load kernels."""
    cold = _census("default", warm=False)
    assert cold["counters"]["bursts"] >= 2, cold["counters"]
    late = _grown(cold)
    assert any(".bursting." in k or ".droplets." in k for k in late), late


def _run(scene, frames: int) -> np.ndarray:
    sim = Simulation(scene)
    for k, control in enumerate(blow_and_close_loop(scene.tool, duration=frames * scene.frame_dt,
                                                    frame_dt=scene.frame_dt)):
        if k == frames // 2:
            sim.state.water *= 1e-6
        sim.step(control)
    snap = sim.snapshot()
    return np.concatenate([snap.positions.ravel(), snap.thickness, snap.droplet_positions.ravel()])


def test_the_warm_up_changes_no_result():
    scene = prepare_scene("default", HardCase.BLOW_AND_CLOSE_LOOP, particles=200)
    first = _run(scene, 180)
    report = warmup.warm_up(scene, again=True)
    assert not report.error and report.frames > 0
    assert np.array_equal(_run(scene, 180), first)                       # bit for bit
    assert warmup.warm_up(scene).repeated                               # once per process and scene


def test_small_copy_keeps_the_scene_but_the_particles():
    scene = prepare_scene("default", particles=3000)
    small = warmup.small_copy(scene, 150)
    assert small.tool.particles == 150 and small.effects == scene.effects and small.frame_dt == scene.frame_dt
    assert warmup.small_copy(prepare_scene("default", particles=100), 150).tool.particles == 100
