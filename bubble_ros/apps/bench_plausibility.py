"""Film plausibility benchmark: hard wand gestures on scenes, the film's speeds and stretches they cause.

Per scene it sweeps both wands along the film normal at each --speeds value, and with --cases also runs
the other hard cases of core.hard_cases (teleport, flick, figure_eight, crossing, pull_apart, lost,
bad_values, blow_and_close_loop). The ratio is p99 film speed / (fastest wand or wire speed of the trailing
0.5 s + 9.81 m/s² × min(age of the oldest film, 0.2 s)), after the first 0.2 s.
With --gestures it runs each scene's own synthetic visitor instead (noisy skeleton → hand pipeline → wands,
frames due by stamp as the simulator node steps them) and compares the film with the visitor's true hands:
ratio = p99 film speed / (fastest true wrist of the trailing 0.5 s + the same gravity allowance). A wire that
whips because the tracking jumped shows here, where the wand-speed ratio would count the whip as a push.
Run: `bench_plausibility [--scene default fig10a] [--particles N] [--speeds 0.25 0.5 1 2] [--cases all] [--quick]`
or `bench_plausibility --gestures [--scene all] [--particles N] [--seconds S]`.
"""
from __future__ import annotations

import argparse
import os
import shlex
import sys
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from bubble_ros.core.errors import FilmError
from bubble_ros.core.hard_cases import (
    GRAVITY_CAP_S,
    GRAVITY_MS2,
    SETTLE_S,
    SPEED_FLOOR,
    TRAILING_S,
    CaseReport,
    HardCase,
    SurfaceModel,
    case_controls,
    prepare_scene,
    run_case,
    with_surface,
)
from bubble_ros.core.model import Control
from bubble_ros.core.scene import Scene, available_scenes, load_scene
from bubble_ros.core.simulation import Simulation
from bubble_ros.input.skeleton import JOINT_INDEX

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


@dataclass
class GestureReport:
    """A scene's own gesture: the case report plus the film against the visitor's true hands."""

    report: CaseReport
    hand_speed: np.ndarray          # (frames,) m/s, fastest true wrist over the frame
    hand_ratio: np.ndarray          # (frames,) p99 film speed / (trailing true-hand max + gravity allowance)

    @property
    def hand_speed_max(self) -> float:
        return float(self.hand_speed.max(initial=0.0))

    def hand_ratio_max(self, settle_s: float = SETTLE_S) -> tuple[float, float]:
        """(max ratio after settle_s, its time)."""
        t = self.report.records.arrays()["time"]
        late = t > settle_s + 1e-9
        if not late.any():
            return 0.0, 0.0
        k = int(np.argmax(np.where(late, self.hand_ratio, -np.inf)))
        return float(self.hand_ratio[k]), float(t[k])

    frame_dt: float = 0.02

    HEADER = ("scene", "gesture", "N", "frames", "true hand m/s", "wand m/s", "p99 m/s", "max m/s",
              "ratio to hand", "at s", "stretch", "bubbles", "bursts", "guards", "finite", "substeps/frame",
              "real time ×")

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second over the whole gesture (pinch-offs and bursts included)."""
        return self.report.frames * self.frame_dt / max(self.report.wall_s, 1e-9)

    def wand_speed_max(self, settle_s: float = SETTLE_S) -> float:
        """Fastest wand or wire after settle_s (the first frame seats the wire from the tool's start pose)."""
        r = self.report.records.arrays()
        return float(np.max(r["wand_speed"][r["time"] > settle_s + 1e-9], initial=0.0))

    def row(self) -> str:
        r = self.report
        ratio, when = self.hand_ratio_max()
        guards = ",".join(f"{k}={v}" for k, v in sorted(r.guards.items()) if v) or "0"
        return " | ".join((r.scene, r.case, str(r.particles), str(r.frames), f"{self.hand_speed_max:.2f}",
                           f"{self.wand_speed_max():.2f}", f"{r.p99_speed_max:.3g}", f"{r.max_speed_max:.3g}",
                           f"{ratio:.3g}", f"{when:.2f}", f"{r.stretch_max:.3g}", str(r.bubbles), str(r.bursts),
                           guards, "yes" if r.all_finite else "NO",
                           f"{np.mean(r.records.substeps) if r.records.substeps else 0.0:.1f}",
                           f"{self.real_time_factor:.2f}"))


def gesture_frames(scene: Scene) -> tuple[list[Control], np.ndarray]:
    """The scene's gesture through the hand pipeline as per-frame Controls (each estimate steps the frames due
    by its stamp, as SimulationDriver does) and the fastest true wrist speed (m/s) of each frame."""
    from bubble_ros.apps.render_scenes import wand_controls

    frame_ns = int(round(scene.frame_dt * 1e9))
    wrists = [JOINT_INDEX["wrist_left"], JOINT_INDEX["wrist_right"]]
    controls: list[Control] = []
    speeds: list[float] = []
    origin: int | None = None
    last: tuple[int, np.ndarray] | None = None
    for stamp, ctl, body in wand_controls(scene):
        hand = 0.0
        if last is not None and stamp > last[0]:
            hand = float(np.linalg.norm(body[wrists] - last[1], axis=1).max()) / ((stamp - last[0]) * 1e-9)
        last = (stamp, body[wrists].copy())
        if origin is None:
            origin = stamp
            continue
        due = (stamp - origin) // frame_ns - len(controls)
        controls += [ctl] * int(max(due, 0))
        speeds += [hand] * int(max(due, 0))
    return controls, np.asarray(speeds)


def run_gesture(scene_name: str, particles: int | None = None, seconds: float | None = None) -> GestureReport:
    """Run the scene's own gesture (optionally shortened, at another particle count) and measure it."""
    scene = load_scene(scene_name)
    if particles:
        scene = replace(scene, tool=replace(scene.tool, particles=int(particles)))
    if seconds:
        scene = replace(scene, input=replace(scene.input, duration_s=float(seconds)))
    controls, hand = gesture_frames(scene)
    gesture = scene.input.source.value
    tick, close = _progress(len(controls), f"{scene_name} {gesture}")
    try:
        rep = run_case(Simulation(scene), controls, frame_dt=scene.frame_dt, case=gesture,
                       on_frame=tick)
    finally:
        close()
    r = rep.records.arrays()
    n = r["time"].shape[0]
    window = max(int(round(TRAILING_S / scene.frame_dt)), 1)
    trailing = np.array([hand[max(0, k - window + 1):k + 1].max() for k in range(n)])
    age = np.minimum(r["time"], GRAVITY_CAP_S)           # the first film is as old as the run
    allowance = np.maximum(trailing + GRAVITY_MS2 * age, SPEED_FLOOR)
    return GestureReport(rep, hand[:n], r["p99_speed"] / allowance, scene.frame_dt)


def main_gestures(scenes: list[str], particles: int | None, seconds: float | None) -> int:
    """One row per scene's own gesture."""
    names = available_scenes() if scenes == ["all"] else scenes
    print("| " + " | ".join(GestureReport.HEADER) + " |")
    print("|" + "---|" * len(GestureReport.HEADER))
    for name in names:
        try:
            print("| " + run_gesture(name, particles, seconds).row() + " |", flush=True)
        except FilmError as exc:
            print(f"| {name} | error: {str(exc).splitlines()[0][:200]} |", flush=True)
            return 1
    return 0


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
    ap.add_argument("--gestures", action="store_true",
                    help="run each scene's own visitor gesture through the hand pipeline instead ('--scene all')")
    ap.add_argument("--seconds", type=float, default=None, help="with --gestures: gesture seconds (default the "
                                                                "scene's)")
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
    if args.gestures:
        print(f"particles: {particles if particles is not None else 'scene default'}; each scene's own gesture "
              "through the hand pipeline; ratio to hand = p99 film speed / (trailing 0.5 s true-wrist max + "
              "9.81 × min(t, 0.2 s)), after 0.2 s")
        print("")
        status = main_gestures(args.scene, particles, args.seconds)
        print("")
        print(f"load average at end {_loadavg()}")
        return status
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
