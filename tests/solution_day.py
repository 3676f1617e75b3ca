"""A looping museum day for the soap solution (a command, not a test; tests/test_core_solution.py reuses it).

    .venv/bin/python tests/solution_day.py [--scene default] [--minutes 10] [--particles 300]
        [--gesture blow_and_close] [--no-refill] [--per-bubble X]

A scene is driven frame by frame by the synthetic gesture's noise-free wrists (mapped camera -> world as
the stabilizer does), looped without a break, so the visitor never leaves and never dips. Prints the
bubbles and films made, refills, when the solution first ran dry (below tool.min_solution), the longest
dry stretch, whether it is dry at the end, and the longest stretch with no film on the tool.
`--no-refill` turns every refill key off (the shipped scenes before issue 9).
"""
from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from bubble_ros.core.model import Control
from bubble_ros.core.scene import Scene
from bubble_ros.core.simulation import Simulation
from bubble_ros.input.stabilizer import StabilizerConfig, WandStabilizer
from bubble_ros.input.synthetic import Gesture, SyntheticSource


def day_controls(scene: Scene, duration_s: float, gesture: Gesture = Gesture.BLOW_AND_CLOSE,
                 seed: int = 0) -> Iterator[Control]:
    """One Control per frame: the gesture's true wrists in the world frame, looped; velocities by difference."""
    src = SyntheticSource(gesture, seed=seed)
    stab = WandStabilizer(StabilizerConfig())
    period, dt = src.duration_s, scene.frame_dt

    def wands(t: float) -> tuple[np.ndarray, np.ndarray]:
        left, right = src.truth_wrists(t % period)
        return stab.camera_to_world(left), stab.camera_to_world(right)

    for k in range(int(round(duration_s / dt))):
        (l0, r0), (l1, r1) = wands(k * dt), wands((k + 1) * dt)
        yield Control(left=l0, right=r0, left_velocity=(l1 - l0) / dt, right_velocity=(r1 - r0) / dt)


def without_refill(scene: Scene) -> Scene:
    """The scene with every refill off: no dip height, no absence refill, no trickle."""
    tool = dataclasses.replace(scene.tool, refill_z=None, refill_after_absent_s=None, refill_rate=0.0)
    return dataclasses.replace(scene, tool=tool)


@dataclass
class DayReport:
    """What a day did to the solution and the films (times in simulated seconds)."""

    frames: int = 0
    simulated_s: float = 0.0
    bubbles: int = 0
    films: int = 0
    refills: int = 0
    first_dry_s: float | None = None     # the level first fell below tool.min_solution
    dry_s: float = 0.0                   # total time below it
    longest_dry_s: float = 0.0
    dry_at_end: bool = False
    longest_without_film_s: float = 0.0  # no attached film on the tool
    film_frames: int = 0                 # frames with a film on the tool
    last_film_s: float | None = None     # a film was last seen on the tool
    films_after_first_dry: int = 0
    min_level: float = 1.0

    def line(self) -> str:
        """One printable summary."""
        dry = "never" if self.first_dry_s is None else f"{self.first_dry_s:.1f} s"
        return (f"{self.simulated_s:.0f} simulated s: {self.bubbles} bubbles, {self.films} films "
                f"({self.films_after_first_dry} after first dry), {self.refills} refills; first dry {dry}, "
                f"dry {self.dry_s:.1f} s in all, longest dry {self.longest_dry_s:.1f} s, dry at end "
                f"{'YES' if self.dry_at_end else 'no'}; "
                f"a film on the tool {100.0 * self.film_frames / max(self.frames, 1):.0f} % of the time, "
                f"longest without one {self.longest_without_film_s:.1f} s; lowest level {self.min_level:.2f}")


def run_day(sim: Simulation, controls: Iterable[Control]) -> DayReport:
    """Step sim through controls, tracking the solution level and the film on the tool."""
    rep = DayReport()
    dt = sim.scene.frame_dt
    dry_run = no_film_run = 0.0
    films_at_dry = None
    for ctl in controls:
        sim.step(ctl)
        rep.frames += 1
        dry = not sim.solution.can_make_film()
        if dry and rep.first_dry_s is None:
            rep.first_dry_s, films_at_dry = sim.time, sim.counters["films"]
        dry_run = dry_run + dt if dry else 0.0
        rep.dry_s += dt if dry else 0.0
        rep.longest_dry_s = max(rep.longest_dry_s, dry_run)
        if sim.attached_film() is None:
            no_film_run += dt
        else:
            no_film_run, rep.last_film_s = 0.0, sim.time
            rep.film_frames += 1
        rep.longest_without_film_s = max(rep.longest_without_film_s, no_film_run)
        rep.min_level = min(rep.min_level, sim.solution.level)
    rep.simulated_s = sim.time
    rep.dry_at_end = not sim.solution.can_make_film()
    rep.bubbles, rep.films = sim.counters["bubbles"], sim.counters["films"]
    rep.refills = sim.counters["solution_refills"]
    if films_at_dry is not None:
        rep.films_after_first_dry = sim.counters["films"] - films_at_dry
    return rep


def main() -> None:
    from bubble_ros.core.hard_cases import scene_variant

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="default")
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--particles", type=int, default=300, help="film particles at level 1 (the scene's: 0)")
    ap.add_argument("--gesture", default=Gesture.BLOW_AND_CLOSE.value, choices=[g.value for g in Gesture])
    ap.add_argument("--no-refill", action="store_true", help="turn every refill key off")
    ap.add_argument("--per-bubble", type=float, default=None, help="override tool.solution_per_bubble")
    args = ap.parse_args()
    tool = {} if args.per_bubble is None else {"solution_per_bubble": args.per_bubble}
    scene = scene_variant(args.scene, particles=args.particles or None, tool=tool)
    if args.no_refill:
        scene = without_refill(scene)
    t = scene.tool
    print(f"scene {args.scene!r}, {t.particles} particles, gesture {args.gesture} looped {args.minutes:g} min; "
          f"per bubble {t.solution_per_bubble}, min {t.min_solution}, refill_z {t.refill_z}, hold "
          f"{t.refill_hold_s} s, after absent {t.refill_after_absent_s} s, rate {t.refill_rate}/s")
    wall = time.perf_counter()
    rep = run_day(Simulation(scene), day_controls(scene, 60.0 * args.minutes, Gesture(args.gesture)))
    print(rep.line() + f"; wall {time.perf_counter() - wall:.0f} s")


if __name__ == "__main__":
    main()
