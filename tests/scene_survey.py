"""Scene survey (a command, not a test): every shipped scene for a few seconds of a moving-wand control.

    .venv/bin/python tests/scene_survey.py [seconds=3] [scene ...]

On a shared, loaded machine set NUMBA_NUM_THREADS=1: oversubscribed numba thread pools made frames
10-100x slower in the integration pass (3.3 s instead of ~0.13 s per 9k-particle frame).

Prints one row per scene: particles, substeps per frame (mean / max), ms per frame, clamped frames,
bubbles, the largest particle speed seen (m/s: a blow-up shows here before it turns non-finite),
whether the state stayed finite. The wands sway sideways and forward at 0.3 m/s (the ring
scene moves its one wand), so the films stretch and the air effects act.
"""
from __future__ import annotations

import sys
import time

import numpy as np

from bubble_ros.core.errors import FilmError
from bubble_ros.core.model import Control
from bubble_ros.core.scene import available_scenes, load_scene
from bubble_ros.core.simulation import Simulation


def control_at(t: float, left0: np.ndarray, right0: np.ndarray) -> Control:
    """Both tips sway along x and y (0.3 m/s peak), bobbing in z; velocities are the exact derivatives."""
    w = 2.0 * np.pi / 2.0
    off = np.array([0.1 * np.sin(w * t), 0.05 * np.sin(2 * w * t), 0.03 * np.sin(w * t)])
    vel = np.array([0.1 * w * np.cos(w * t), 0.1 * w * np.cos(2 * w * t), 0.03 * w * np.cos(w * t)])
    return Control(left=left0 + off, right=right0 + off, left_velocity=vel, right_velocity=vel)


def survey(name: str, seconds: float) -> dict[str, object]:
    scene = load_scene(name)
    sim = Simulation(scene)
    left0, right0 = np.array(scene.tool.left0), np.array(scene.tool.right0)
    frames = int(round(seconds / scene.frame_dt))
    subs, ms = [], []
    finite, error = True, ""
    vmax = 0.0
    for _ in range(frames):
        t0 = time.perf_counter()
        try:
            sim.step(control_at(sim.time, left0, right0))
        except FilmError as exc:
            finite, error = False, str(exc)[:60]
            break
        ms.append(1e3 * (time.perf_counter() - t0))
        subs.append(sim.substeps)
        finite = finite and bool(np.all(np.isfinite(sim.state.x)))
        if sim.state.v.shape[0]:
            vmax = max(vmax, float(np.abs(sim.state.v).max()))
    return {"scene": name, "particles": scene.tool.particles, "n_now": sim.model.n_particles,
            "sub_mean": float(np.mean(subs)) if subs else 0.0, "sub_max": max(subs, default=0),
            "ms": float(np.median(ms[1:])) if len(ms) > 1 else float("nan"),
            "clamped": sim.counters["substeps_clamped"], "bubbles": sim.counters["bubbles"],
            "finite": finite, "vmax": vmax, "error": error}


def main(argv: list[str]) -> int:
    seconds = float(argv[0]) if argv and argv[0].replace(".", "", 1).isdigit() else 3.0
    names = [a for a in argv if not a.replace(".", "", 1).isdigit()] or available_scenes()
    print(f"{'scene':8s} {'particles':>9s} {'now':>6s} {'substeps/frame':>15s} {'ms/frame':>9s} "
          f"{'clamped':>7s} {'bubbles':>7s} {'max|v|':>7s} finite", flush=True)
    ok = True
    for name in names:
        r = survey(name, seconds)
        ok = ok and bool(r["finite"])
        print(f"{r['scene']:8s} {r['particles']:9d} {r['n_now']:6d} {r['sub_mean']:8.0f} (max {r['sub_max']:4d})"
              f" {r['ms']:9.0f} {r['clamped']:7d} {r['bubbles']:7d} {r['vmax']:7.2f} {r['finite']} {r['error']}", flush=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
