"""Load every film kernel a scene can use before the first real frame (numba loads a kernel at its first call).

A throwaway small copy of the scene is stepped through the whole life of a film: attached, pinched off into
a bubble, burst (crack front, droplets, compaction), droplets alone with no film, and a new film on the tool.
Kernels are typed by dtype and layout, not by size, so a few hundred particles load what 3,000 use, and the
node's own Simulation is never touched (results stay bit-identical with bubble_replay). ROS-free.
"""
from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from enum import Enum

from bubble_ros.core.errors import FilmError
from bubble_ros.core.hard_cases import blow_and_close_loop, flick, tool_frame
from bubble_ros.core.model import Control
from bubble_ros.core.scene import Scene
from bubble_ros.core.simulation import Simulation
from bubble_ros.core.tools import ToolKind

WARM_PARTICLES = 150       # particles of the throwaway copy (fewer: cheaper frames; the same kernels load)
MAX_PHASE_FRAMES = 250     # frames a phase may take before the warm-up gives it up (a scene that cannot pinch)
DROPLET_FRAMES = 3         # frames of droplets alone (no film particle left) before the tool is reopened
BLOW_SPEED = 0.3           # m/s along the normal in the FILM phase: slower than any flick or pinch
BLOW_FRAMES = 3

THIN_FACTOR = 1e-6         # water kept by the particles a burst phase thins (far below any burst threshold)


class Phase(Enum):
    """What the warm-up drives the throwaway film through, in order."""

    FILM = "film"              # an attached film on the tool
    PINCH_OFF = "pinch_off"    # the tool closes (two wands) or flicks (ring): a free bubble
    BURST = "burst"            # every film thinned below the burst threshold: crack fronts, droplets, compaction
    DROPLETS = "droplets"      # no film particle left: only the droplet pools step
    RESPAWN = "respawn"        # the tool reopens: a new film forms on it


@dataclass
class WarmUpReport:
    """Which phases were reached (or missed), the frames stepped, and the wall seconds it took."""

    reached: list[Phase] = field(default_factory=list)
    missed: list[Phase] = field(default_factory=list)   # not reached within MAX_PHASE_FRAMES (the next ones ran)
    frames: int = 0
    seconds: float = 0.0
    error: str = ""            # a FilmError that ended the warm-up early ("" if none)
    repeated: bool = False     # this process had already warmed up this scene: nothing was stepped

    def describe(self) -> str:
        """One line for a node's log."""
        if self.repeated:
            return "kernels already warm (this process warmed up the scene before)"
        text = (f"kernels warmed up in {self.seconds:.1f} s ({self.frames} frames: "
                f"{', '.join(p.value for p in self.reached) or 'none'})")
        if self.missed:
            text += f"; not reached: {', '.join(p.value for p in self.missed)}"
        return f"{text}; stopped early: {self.error}" if self.error else text


_warmed: set[str] = set()      # YAML of the scenes this process has warmed up (a standby, then its node)


def loaded_kernels(prefix: str = "bubble_ros") -> dict[str, int]:
    """Signatures numba has compiled or loaded from its cache, per dispatcher of the modules under `prefix`."""
    from numba.core.registry import CPUDispatcher

    kernels: dict[str, int] = {}
    for name, module in list(sys.modules.items()):
        if module is None or not (name == prefix or name.startswith(prefix + ".")):
            continue
        for obj in list(vars(module).values()):
            if isinstance(obj, CPUDispatcher):
                kernels[f"{obj.py_func.__module__}.{obj.py_func.__qualname__}"] = len(obj.signatures)
    return kernels


def small_copy(scene: Scene, particles: int = WARM_PARTICLES) -> Scene:
    """The scene with at most `particles` particles (the same effects, tool and integrator)."""
    tool = dataclasses.replace(scene.tool, particles=min(int(particles), int(scene.tool.particles)))
    return dataclasses.replace(scene, tool=tool, path=None)


def warm_up(scene: Scene, particles: int = WARM_PARTICLES, again: bool = False) -> WarmUpReport:
    """Step a throwaway small copy of `scene` through every phase of a film's life, once per process and scene
    unless `again`; never raises FilmError (a phase the scene cannot reach is noted and skipped, a frame the
    film rejects ends the warm-up with what was loaded)."""
    key = scene.to_yaml()
    if key in _warmed and not again:
        return WarmUpReport(repeated=True)
    _warmed.add(key)
    started = time.perf_counter()
    report = WarmUpReport()
    copy = small_copy(scene, particles)
    try:
        sim = Simulation(copy)
        _drive(sim, copy, report)
    except FilmError as exc:
        report.error = str(exc)
    report.seconds = time.perf_counter() - started
    return report


def _drive(sim: Simulation, scene: Scene, report: WarmUpReport) -> None:
    """The phases in order; a phase not reached in time is noted and the next one tried."""
    tool = scene.tool
    gestures = _Gestures(scene)
    _run(sim, report, Phase.FILM, gestures.blow(), lambda: sim.attached_film() is not None, min_frames=2)
    _run(sim, report, Phase.PINCH_OFF, gestures.pinch(), lambda: sim.counters["bubbles"] > 0)
    _thin(sim)
    closed = gestures.hold_closed() if tool.kind is ToolKind.TWO_WAND else gestures.rest()
    _run(sim, report, Phase.BURST, closed, lambda: _thin(sim) and sim.model.n_particles == 0)
    _run(sim, report, Phase.DROPLETS, closed, lambda: True, min_frames=DROPLET_FRAMES)
    _run(sim, report, Phase.RESPAWN, gestures.rest(), lambda: sim.attached_film() is not None, min_frames=2)


def _run(sim: Simulation, report: WarmUpReport, phase: Phase, controls: Iterator[Control],
         done: Callable[[], bool], min_frames: int = 1) -> None:
    """Step until `done()` after at least min_frames, at most MAX_PHASE_FRAMES frames."""
    for k in range(MAX_PHASE_FRAMES):
        sim.step(next(controls))
        report.frames += 1
        if k + 1 >= min_frames and done():
            report.reached.append(phase)
            return
    report.missed.append(phase)


def _thin(sim: Simulation) -> bool:
    """Thin every particle's water so the bursting effect ignites it; True (for use in a predicate)."""
    water = sim.state.water
    if water.size:
        water *= THIN_FACTOR
    return True


class _Gestures:
    """Endless Control streams for the warm-up, in the scene's tool frame (hard_cases' gestures)."""

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self.frame = tool_frame(scene.tool)

    def rest(self) -> Iterator[Control]:
        f = self.frame
        while True:
            yield Control(left=f.left0.copy(), right=f.right0.copy())

    def blow(self) -> Iterator[Control]:
        """Both wands drift slowly along the film's normal (the air effects' kernels run on an attached film),
        then rest."""
        f, dt = self.frame, self.scene.frame_dt
        v = BLOW_SPEED * f.normal
        for k in range(1, BLOW_FRAMES + 1):
            yield Control(left=f.left0 + k * dt * v, right=f.right0 + k * dt * v, left_velocity=v.copy(),
                          right_velocity=v.copy())
        d = BLOW_FRAMES * dt * v
        while True:
            yield Control(left=f.left0 + d, right=f.right0 + d)

    def pinch(self) -> Iterator[Control]:
        """Two wands: blow forward and close (hard_cases.blow_and_close_loop); ring: a flick along its normal."""
        tool, dt = self.scene.tool, self.scene.frame_dt
        if tool.kind is ToolKind.TWO_WAND:
            script: Iterable[Control] = blow_and_close_loop(tool, duration=MAX_PHASE_FRAMES * dt, frame_dt=dt,
                                                            dip_every=0)
        else:
            script = flick(tool, frame_dt=dt, before_s=max(tool.min_film_age, 0.1))
        yield from script
        yield from self.rest()

    def hold_closed(self) -> Iterator[Control]:
        """Two wands held together at the middle (no new film until they reopen)."""
        f = self.frame
        middle = 0.5 * (f.left0 + f.right0)
        half = 0.25 * self.scene.tool.closing_distance * f.across
        while True:
            yield Control(left=middle - half, right=middle + half)
