"""Film plausibility benchmark: hard wand gestures on scenes, the film's speeds and stretches they cause.

Per scene it sweeps both wands along the film normal at each --speeds value, and with --cases also runs
the other hard cases of core.hard_cases (teleport, flick, figure_eight, crossing, pull_apart, lost,
bad_values, blow_and_close_loop). The ratio is p99 film speed / (fastest wand or wire speed of the trailing
0.5 s + 9.81 m/s² × min(age of the oldest film, 0.2 s)), after the first 0.2 s.
Run: `bench_plausibility [--scene default fig10a] [--particles N] [--speeds 0.25 0.5 1 2] [--cases all] [--quick]`.
"""
from __future__ import annotations

import argparse
import os
import shlex
import sys
from collections.abc import Callable

from bubble_ros.core.errors import FilmError
from bubble_ros.core.hard_cases import (
    CaseReport,
    HardCase,
    SurfaceModel,
    case_controls,
    prepare_scene,
    run_case,
    with_surface,
)
from bubble_ros.core.scene import Scene
from bubble_ros.core.simulation import Simulation

QUICK_PARTICLES = 600
QUICK_DURATION_S = 1.0
QUICK_LONG_S = {HardCase.FIGURE_EIGHT: 4.0, HardCase.BLOW_AND_CLOSE_LOOP: 15.0}


def _loadavg() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "n/a"


def _progress(total: int, label: str) -> tuple[Callable[[int], None] | None, Callable[[], None]]:
    """A tqdm bar on stderr (if tqdm is installed): (per-frame callback, close)."""
    try:
        from tqdm import tqdm
    except ImportError:
        return None, lambda: None
    bar = tqdm(total=total, desc=label, file=sys.stderr, leave=False, unit="frame")
    return (lambda i: bar.update(1)), bar.close


def parse_cases(names: list[str]) -> list[HardCase]:
    """Case names (or 'all') → HardCases other than SWEEP (the sweeps come from --speeds)."""
    if not names:
        return []
    if "all" in names:
        return [c for c in HardCase if c is not HardCase.SWEEP]
    out = []
    for n in names:
        try:
            out.append(HardCase(n))
        except ValueError:
            raise SystemExit(f"bench_plausibility: unknown case {n!r}; allowed: all, "
                             f"{', '.join(c.value for c in HardCase)}") from None
    return [c for c in out if c is not HardCase.SWEEP]


def run_one(scene: str | Scene, case: HardCase, particles: int | None, *, speed: float = 0.5,
            duration: float | None = None, back_and_forth: bool = False, seed: int = 0,
            surface: SurfaceModel = SurfaceModel.SPRINGS) -> CaseReport:
    """Build the scene (a name or a loaded Scene) for the case, run it and return its report."""
    scene_name = scene if isinstance(scene, str) else scene.name
    prepared = with_surface(prepare_scene(scene, case, particles=particles), surface)
    sim = Simulation(prepared)
    controls = list(case_controls(case, sim.tool, frame_dt=prepared.frame_dt, speed=speed, duration=duration,
                                  seed=seed, back_and_forth=back_and_forth))
    label = f"{case.value} {speed:g} m/s" if case is HardCase.SWEEP else case.value
    tick, close = _progress(len(controls), f"{scene_name} {label}")
    try:
        return run_case(sim, controls, frame_dt=prepared.frame_dt, case=label, on_frame=tick)
    finally:
        close()


def main(argv: list[str] | None = None) -> int:
    """Print the load average, the command line and one table row per scene and case."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", nargs="+", default=["default", "fig10a"], help="scene names (default: default fig10a)")
    ap.add_argument("--particles", type=int, default=None,
                    help=f"film particles (default: each scene's own; --quick: {QUICK_PARTICLES})")
    ap.add_argument("--speeds", type=float, nargs="+", default=[0.25, 0.5, 1.0, 2.0], help="sweep speeds, m/s")
    ap.add_argument("--duration", type=float, default=None,
                    help=f"sweep seconds (default 2, --quick {QUICK_DURATION_S:g}); also the figure-eight's "
                         "and the blow_and_close loop's length when given")
    ap.add_argument("--back-and-forth", action="store_true", help="sweeps go out and back")
    ap.add_argument("--cases", nargs="*", default=[], metavar="CASE",
                    help="other hard cases to run ('all' or names: "
                         + ", ".join(c.value for c in HardCase if c is not HardCase.SWEEP) + ")")
    ap.add_argument("--seed", type=int, default=0, help="seed of the seeded cases (teleport)")
    ap.add_argument("--threads", type=int, default=None, help="numba threads (default: numba's)")
    ap.add_argument("--surface", type=SurfaceModel, default=SurfaceModel.SPRINGS,
                    choices=list(SurfaceModel), metavar="|".join(m.value for m in SurfaceModel),
                    help="surface tension model (default springs, as shipped)")
    ap.add_argument("--quick", action="store_true",
                    help="fewer particles, 1 s sweeps, shorter figure-eight (4 s) and blow loop (15 s)")
    args = ap.parse_args(argv)
    if args.threads:
        import numba
        numba.set_num_threads(args.threads)
    particles = args.particles if args.particles is not None else (QUICK_PARTICLES if args.quick else None)
    sweep_s = args.duration if args.duration is not None else (QUICK_DURATION_S if args.quick else 2.0)
    cases = parse_cases(args.cases)
    cmd = "bench_plausibility " + " ".join(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
    print(f"load average at start {_loadavg()}")
    print(f"command: {cmd}")
    print(f"particles: {particles if particles is not None else 'scene default'}; sweeps {sweep_s:g} s"
          f"{' out and back' if args.back_and_forth else ''}; ratio = p99 film speed / "
          "(trailing 0.5 s wand or wire max + 9.81 × min(oldest film age, 0.2 s)), after 0.2 s; "
          "lag = film centre behind the wire along the normal")
    print("")
    print("| " + CaseReport.header() + " |")
    print("|" + "---|" * len(CaseReport.HEADER))
    status = 0
    for scene_name in args.scene:
        runs: list[tuple[HardCase, dict]] = [(HardCase.SWEEP, {"speed": s, "duration": sweep_s,
                                                                 "back_and_forth": args.back_and_forth})
                                             for s in args.speeds]
        for case in cases:
            duration = args.duration if args.duration is not None else (QUICK_LONG_S.get(case) if args.quick
                                                                        else None)
            runs.append((case, {"duration": duration, "seed": args.seed}))
        for case, kw in runs:
            try:
                rep = run_one(scene_name, case, particles, surface=args.surface, **kw)
            except FilmError as exc:
                print(f"| {scene_name} | {case.value} | error: {str(exc).splitlines()[0][:200]} |", flush=True)
                status = 1
                continue
            print("| " + rep.row() + " |", flush=True)
            if rep.error:
                print(f"|   | ↳ frame {rep.error_frame}: {rep.error} |", flush=True)
    print("")
    print(f"load average at end {_loadavg()}")
    return status


if __name__ == "__main__":
    raise SystemExit(main())
