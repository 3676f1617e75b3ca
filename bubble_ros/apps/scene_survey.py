"""bubble_scene_survey: every shipped scene at its Table 1 particle count, all its effects, one and two threads.

Per scene, one row per configuration and numba thread count, side by side in one run:
  - `shipped` (the scene file as it is: today's configuration, the baseline row at the first thread count),
  - `air_mass` (the same with tool.air_mass on: the air-loaded inertia, fewer substeps),
  - `implicit` (integrator.method implicit, one Newton + PCG step per frame; opt-in, it is slow).
Every row is a Simulation of the same scene driven by the same deterministic blowing stroke
(`bench_film.scene_control`: both wands ±0.2 m forward at 0.5 Hz). After --warmup frames (numba compile and
load, the film leaving its meshed shape) --frames frames are timed interleaved: each frame steps every row
once, then times a batch of reference substeps, so a noisy moment on the shared machine hits a scene's rows alike.

The reference is today's shipped spring + damping + semi-implicit Euler substep (frozen copies of
`surface_tension.spring_forces` and `integrate.symplectic_euler` below, so the yardstick does not move when
the core changes; checked against the numpy oracle) on the bench_film disc at the scene's particle count,
one thread. A row's frame cost in reference substeps = wall per frame ÷ reference substep, paired per frame,
median: it compares runs on machines (and loads) whose bare speed differs.

Run: `bubble_scene_survey [--scenes fig10a,fig11b] [--frames 40] [--warmup 10] [--threads 1,2]
[--configs shipped,air_mass] [--particles N | --scale F] [--json PATH] [--baseline PATH] [--write-doc]`.
Two-thread rows need numba's pool to have two threads (NUMBA_NUM_THREADS unset or >= 2).
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import os
import platform
import shlex
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path

import numba
import numpy as np
from numba import njit, prange

from bubble_ros.apps.bench_film import KD, H, check_against_oracle, make_problem, scene_control, write_doc
from bubble_ros.apps.doc_blocks import README, replace_block
from bubble_ros.core.effects.base import EFFECT_MODULES
from bubble_ros.core.errors import FilmError
from bubble_ros.core.model import Control
from bubble_ros.core.scene import IntegratorKind, Scene, available_scenes, load_scene
from bubble_ros.core.simulation import Simulation

DEFAULT_FRAMES = 40
DEFAULT_WARMUP = 10
DEFAULT_THREADS = (1, 2)
REF_BATCH_S = 4e-3          # seconds of reference substeps timed after each frame
REF_CHECK_RTOL = 1e-10      # the frozen reference must match the numpy oracle this closely
DOC_TOOL = "bubble_scene_survey"
CONTENDED = 1.5             # a row whose median frame is this many times its best is flagged
FRAME_STAGES = ("wire", "topology", "geometry")   # Simulation.timings keys before the effects
COUNTERS = ("guard_frames_redone", "guard_films_burst", "substeps_clamped")   # Simulation.counters per row
MIN_PARTICLES, MAX_PARTICLES = 50, 400_000       # tool.particles range (core.tools.ToolParams)


class SurveyError(Exception):
    """Bad survey option (unknown scene or configuration, thread count numba cannot give, bad particle count)."""


class Config(Enum):
    """Scene configuration a row runs; SHIPPED is today's (the baseline)."""

    SHIPPED = "shipped"
    AIR_MASS = "air_mass"
    IMPLICIT = "implicit"

    def apply(self, scene: Scene) -> Scene:
        """The scene with this configuration's switches set."""
        if self is Config.AIR_MASS:
            return dataclasses.replace(scene, tool=dataclasses.replace(scene.tool, air_mass=True))
        if self is Config.IMPLICIT:
            spec = dataclasses.replace(scene.integrator, method=IntegratorKind.IMPLICIT)
            return dataclasses.replace(scene, integrator=spec)
        return scene


# ---------------------------------------------------------------- the fixed reference (frozen copies)
@njit(cache=True, inline="always")
def _ref_ring_force(i, x, v, ring_ptr, ring_nbr, ring_rest, Ei, kd):  # pragma: no cover - numba
    """Frozen copy of surface_tension._ring_force: Σ_j (E_i (l − l0) + kd (v_j − v_i)·u) u over i's one-ring."""
    fx = 0.0
    fy = 0.0
    fz = 0.0
    xi0 = x[i, 0]
    xi1 = x[i, 1]
    xi2 = x[i, 2]
    vi0 = v[i, 0]
    vi1 = v[i, 1]
    vi2 = v[i, 2]
    for p in range(ring_ptr[i], ring_ptr[i + 1]):
        j = ring_nbr[p]
        dx = x[j, 0] - xi0
        dy = x[j, 1] - xi1
        dz = x[j, 2] - xi2
        l2 = dx * dx + dy * dy + dz * dz
        if l2 <= 0.0:
            continue
        length = np.sqrt(l2)
        inv = 1.0 / length
        dvu = ((v[j, 0] - vi0) * dx + (v[j, 1] - vi1) * dy + (v[j, 2] - vi2) * dz) * inv
        c = (Ei * (length - ring_rest[p]) + kd * dvu) * inv
        fx += c * dx
        fy += c * dy
        fz += c * dz
    return fx, fy, fz


@njit(cache=True, parallel=True)
def ref_spring_forces(x, v, ring_ptr, ring_nbr, ring_rest, E, kd, f):  # pragma: no cover - numba
    """Frozen copy of surface_tension.spring_forces (as shipped before issue 10)."""
    for i in prange(x.shape[0]):
        fx, fy, fz = _ref_ring_force(i, x, v, ring_ptr, ring_nbr, ring_rest, E[i], kd)
        f[i, 0] += fx
        f[i, 1] += fy
        f[i, 2] += fz


@njit(cache=True, parallel=True)
def ref_symplectic_euler(x, v, f, inv_mass, h):  # pragma: no cover - numba
    """Frozen copy of integrate.symplectic_euler (as shipped before issue 10)."""
    for i in prange(x.shape[0]):
        w = inv_mass[i]
        if w == 0.0:
            continue
        for c in range(3):
            v[i, c] += h * w * f[i, c]
            x[i, c] += h * v[i, c]


class Reference:
    """The reference substep (zero f, springs + damping, integration) on the bench_film disc of ~n particles."""

    def __init__(self, n_target: int) -> None:
        self.problem = make_problem(n_target)
        p = self.problem
        self.x, self.v, self.f = p.x0.copy(), p.v0.copy(), np.zeros_like(p.x0)
        self.oracle_error = check_against_oracle(p, self._run)
        self.batch = 1

    @property
    def particles(self) -> int:
        return self.problem.n

    def _run(self, x: np.ndarray, v: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        m, p = self.problem.mesh, self.problem
        f = np.zeros_like(x)
        for _ in range(k):
            f[:] = 0.0
            ref_spring_forces(x, v, m.ring_ptr, m.ring_nbr, m.ring_rest, p.E, KD, f)
            ref_symplectic_euler(x, v, f, p.inv_mass, H)
        return x, v

    def time_substep(self) -> float:
        """Seconds per reference substep over one batch, on one numba thread (the caller's count restored)."""
        before = numba.get_num_threads()
        numba.set_num_threads(1)
        try:
            m, p = self.problem.mesh, self.problem
            t0 = time.perf_counter()
            for _ in range(self.batch):
                self.f[:] = 0.0
                ref_spring_forces(self.x, self.v, m.ring_ptr, m.ring_nbr, m.ring_rest, p.E, KD, self.f)
                ref_symplectic_euler(self.x, self.v, self.f, p.inv_mass, H)
            return (time.perf_counter() - t0) / self.batch
        finally:
            numba.set_num_threads(before)

    def calibrate(self, seconds: float = REF_BATCH_S) -> None:
        """Size the batch to about `seconds` (a first call also compiles or loads the kernels)."""
        self.batch = 1
        self.time_substep()
        self.batch = max(1, int(seconds / max(self.time_substep(), 1e-7)))


# ---------------------------------------------------------------- one scene
@dataclass
class Row:
    """One configuration at one thread count of one scene: per-frame figures of the timed frames."""

    scene: str
    config: Config
    threads: int
    particles: int = 0
    particles_end: int = 0                                  # after the last frame (a burst film leaves fewer)
    springs: int = 0
    effects: list[str] = field(default_factory=list)
    build_s: float = 0.0
    walls: list[float] = field(default_factory=list)        # s per timed frame
    refs: list[float] = field(default_factory=list)         # s per reference substep after the same frame
    substeps: list[int] = field(default_factory=list)
    stages: dict[str, float] = field(default_factory=dict)  # s per frame, mean over timed frames
    counters: dict[str, int] = field(default_factory=dict)  # guard / clamp counters during the timed frames
    vmax: float = 0.0
    finite: bool = True
    error: str = ""
    same_as_first_thread: bool | None = None                # final positions bit-identical to the first count's
    speedup: float = math.nan                                # paired median baseline wall ÷ this wall

    @property
    def ms(self) -> float:
        return 1e3 * float(np.median(self.walls)) if self.walls else math.nan

    @property
    def best_ms(self) -> float:
        return 1e3 * float(np.min(self.walls)) if self.walls else math.nan

    @property
    def ref_substeps(self) -> float:
        """Frame cost in reference substeps (paired per frame, median)."""
        if not self.walls:
            return math.nan
        return float(np.median(np.asarray(self.walls) / np.asarray(self.refs[:len(self.walls)])))

    def to_json(self, frame_dt: float) -> dict[str, object]:
        return {"scene": self.scene, "config": self.config.value, "threads": self.threads,
                "particles": self.particles, "particles_end": self.particles_end, "springs": self.springs,
                "effects": self.effects, "build_s": self.build_s, "frames": len(self.walls), "ms_per_frame": self.ms,
                "best_ms_per_frame": self.best_ms, "real_time_factor": rtf(frame_dt, self.ms),
                "ref_substeps_per_frame": self.ref_substeps,
                "substeps_median": float(np.median(self.substeps)) if self.substeps else math.nan,
                "substeps_max": max(self.substeps, default=0), "speedup_vs_baseline": self.speedup,
                "stages_ms_per_frame": {k: 1e3 * v for k, v in self.stages.items()},
                "counters": self.counters, "max_speed": self.vmax, "finite": self.finite, "error": self.error,
                "same_as_first_thread": self.same_as_first_thread, "walls_s": self.walls}


@dataclass
class SceneResult:
    """All rows of one scene and its reference."""

    scene: str
    frame_dt: float
    ref_particles: int
    ref_us: float                 # median µs per reference substep (1 thread) over the scene's timed frames
    ref_oracle_error: float
    rows: list[Row]

    def to_json(self) -> dict[str, object]:
        return {"scene": self.scene, "frame_dt": self.frame_dt, "ref_particles": self.ref_particles,
                "ref_us_per_substep": self.ref_us, "ref_oracle_error": self.ref_oracle_error,
                "rows": [r.to_json(self.frame_dt) for r in self.rows]}


def rtf(frame_dt: float, ms: float) -> float:
    """Real-time factor: simulated frame ÷ wall per frame."""
    return frame_dt * 1e3 / ms if ms > 0.0 else math.nan


@dataclass(frozen=True)
class Settings:
    """What to survey and for how long."""

    scenes: tuple[str, ...]
    configs: tuple[Config, ...] = (Config.SHIPPED, Config.AIR_MASS)
    threads: tuple[int, ...] = (1, 2)
    frames: int = DEFAULT_FRAMES
    warmup: int = DEFAULT_WARMUP
    particles: int | None = None
    scale: float | None = None


def prepare_scene(name: str, settings: Settings) -> Scene:
    """The shipped scene with the particle override of the settings (SurveyError for a bad count)."""
    try:
        scene = load_scene(name)
    except FilmError as exc:
        raise SurveyError(str(exc)) from None
    n = scene.tool.particles
    if settings.particles is not None:
        n = settings.particles
    elif settings.scale is not None:
        n = int(round(n * settings.scale))
    if not MIN_PARTICLES <= n <= MAX_PARTICLES:
        raise SurveyError(f"scene {name}: {n} particles outside [{MIN_PARTICLES}, {MAX_PARTICLES}] "
                          "(--particles / --scale)")
    return dataclasses.replace(scene, tool=dataclasses.replace(scene.tool, particles=n))


def _stage_names(sim: Simulation) -> list[str]:
    return [*FRAME_STAGES, *(name for name, _ in sim.effects), "integrate"]


def _step_row(row: Row, sim: Simulation, ctl: Control, timed: bool) -> None:
    """One frame of one row at its thread count; a FilmError ends the row (recorded, never raised)."""
    numba.set_num_threads(row.threads)
    before = dict(sim.counters)
    t0 = time.perf_counter()
    try:
        sim.step(ctl)
    except FilmError as exc:
        row.finite, row.error = False, str(exc).splitlines()[0][:120]
        return
    wall = time.perf_counter() - t0
    if not timed:
        return
    row.walls.append(wall)
    row.substeps.append(int(sim.substeps))
    timings = sim.timings
    named = 0.0
    for key in _stage_names(sim):
        val = float(timings.get(key, 0.0))
        row.stages[key] = row.stages.get(key, 0.0) + val
        named += val
    row.stages["other"] = row.stages.get("other", 0.0) + max(float(timings.get("total", wall)) - named, 0.0)
    for key in COUNTERS:
        row.counters[key] = row.counters.get(key, 0) + sim.counters[key] - before[key]
    row.particles_end = sim.model.n_particles
    v = sim.state.v
    if v.shape[0]:
        row.vmax = max(row.vmax, float(np.sqrt(np.einsum("ij,ij->i", v, v).max())))
    row.finite = row.finite and bool(np.all(np.isfinite(sim.state.x)))


def survey_scene(name: str, settings: Settings, progress: Callable[[str], None] = lambda s: None) -> SceneResult:
    """Build every row of one scene, warm them up, then time the frames interleaved with the reference."""
    base = prepare_scene(name, settings)
    sims: list[tuple[Row, Simulation | None]] = []
    for config in settings.configs:
        scene = config.apply(base)
        for threads in settings.threads:
            numba.set_num_threads(threads)
            row = Row(scene=name, config=config, threads=threads)
            t0 = time.perf_counter()
            try:
                sim = Simulation(scene)
            except FilmError as exc:
                row.finite, row.error = False, str(exc).splitlines()[0][:120]
                progress(f"{name} {config.value} {threads}T: build failed: {row.error}")
                sims.append((row, None))
                continue
            row.build_s = time.perf_counter() - t0
            row.particles, row.springs = sim.model.n_particles, sim.model.n_springs
            row.effects = [n for n, _ in sim.effects]
            sims.append((row, sim))
    particles = next((r.particles for r, s in sims if s is not None), base.tool.particles)
    ref = Reference(particles)
    ref.calibrate()
    frame_dt = base.frame_dt
    for k in range(settings.warmup + settings.frames):
        timed = k >= settings.warmup
        ctl = scene_control(base, (k + 1) * frame_dt)
        for row, stepped in sims:
            if stepped is not None and not row.error:
                _step_row(row, stepped, ctl, timed)
        if timed:
            t_ref = ref.time_substep()
            for row, _ in sims:
                row.refs.append(t_ref)
    for row, _ in sims:
        if row.walls:
            row.stages = {key: val / len(row.walls) for key, val in row.stages.items()}
    _compare_rows(sims)
    ref_times = sims[0][0].refs if sims else []
    ref_us = 1e6 * float(np.median(ref_times)) if ref_times else math.nan
    progress(f"{name}: " + ", ".join(f"{r.config.value} {r.threads}T {r.ms:.1f} ms" for r, _ in sims))
    return SceneResult(name, frame_dt, ref.particles, ref_us, ref.oracle_error, [r for r, _ in sims])


def _compare_rows(sims: Sequence[tuple[Row, Simulation | None]]) -> None:
    """Speed-up against the baseline row (first row) and bit-identity of positions across thread counts."""
    if not sims:
        return
    baseline = sims[0][0]
    first: dict[Config, np.ndarray] = {}
    for row, sim in sims:
        k = min(len(row.walls), len(baseline.walls))
        if k:
            row.speedup = float(np.median(np.asarray(baseline.walls[:k]) / np.asarray(row.walls[:k])))
        if sim is None or row.error:
            continue
        if row.config not in first:
            first[row.config] = sim.state.x.copy()
        else:
            ref_x = first[row.config]
            row.same_as_first_thread = ref_x.shape == sim.state.x.shape and bool(np.array_equal(ref_x, sim.state.x))


def survey(settings: Settings, progress: Callable[[str], None] = lambda s: None) -> list[SceneResult]:
    """Every scene of the settings, one after the other."""
    return [survey_scene(name, settings, progress) for name in settings.scenes]


# ---------------------------------------------------------------- report
def _f(x: float, digits: int = 1) -> str:
    return "—" if not math.isfinite(x) else f"{x:.{digits}f}"


def _stage_columns(results: Sequence[SceneResult]) -> list[str]:
    """Stage columns in a fixed order: frame stages, effects in registry order, integrate, other."""
    seen = {k for res in results for r in res.rows for k in r.stages}
    effects = [e for e in EFFECT_MODULES if e in seen]
    return [*FRAME_STAGES, *effects, "integrate", "other"]


def format_tables(results: Sequence[SceneResult], baseline: dict[tuple[str, str, int], float] | None = None
                  ) -> list[str]:
    """The main table (one row per scene, configuration and thread count) and the per-stage split table."""
    before = "| ref substeps/frame in --baseline " if baseline is not None else ""
    out = ["| scene | config | threads | particles | substeps/frame (max) | ms/frame | best ms | real-time factor "
           "| ref µs/substep (1 thread) | ref substeps/frame " + before + "| × baseline | guard redo/burst/clamped "
           "| same as 1 thread | max \\|v\\| m/s |",
           "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|" + ("---:|" if before else "") + "---:|---:|---|---:|"]
    for res in results:
        for r in res.rows:
            if not r.walls:
                out.append(f"| {res.scene} | {r.config.value} | {r.threads} | {r.particles} | failed: {r.error} |")
                continue
            sub = f"{np.median(r.substeps):.0f} ({max(r.substeps)})"
            n = f"{r.particles}" if r.particles_end == r.particles else f"{r.particles} → {r.particles_end}"
            same = "—" if r.same_as_first_thread is None else ("yes" if r.same_as_first_thread else "NO")
            guard = "/".join(str(r.counters.get(k, 0)) for k in COUNTERS)
            if r.error:
                guard += f", stopped: {r.error}"
            cell = ""
            if baseline is not None:
                cell = f"| {_f(baseline.get((res.scene, r.config.value, r.threads), math.nan))} "
            out.append(f"| {res.scene} | {r.config.value} | {r.threads} | {n} | {sub} | {_f(r.ms)} | "
                       f"{_f(r.best_ms)} | {_f(rtf(res.frame_dt, r.ms), 2)}× | {_f(res.ref_us, 0)} | "
                       f"{_f(r.ref_substeps, 0)} {cell}| {_f(r.speedup, 2)}× | {guard} | {same} | {_f(r.vmax, 2)} |")
    slow = [f"{res.scene} {r.config.value} {r.threads}T" for res in results for r in res.rows
            if r.walls and r.ms > CONTENDED * r.best_ms]
    if slow:
        out += ["", f"note: median > {CONTENDED} × best frame (other processes holding a core?): {', '.join(slow)}"]
    cols = _stage_columns(results)
    out += ["", "Per-stage split, mean ms per frame (`Simulation.timings`; an effect's column holds its per-frame "
            "`frame` and its per-substep `apply` calls; when it is the only per-substep effect, surface_tension runs "
            "the whole substep loop in one call (`run_substeps`), so its column holds the integration too and "
            "integrate is 0; other = stability bound, guard checkpoint and check, boundary):",
            "", "| scene | config | threads | total (mean) | " + " | ".join(cols) + " |",
            "|---|---|---:|---:|" + "---:|" * len(cols)]
    for res in results:
        for r in res.rows:
            if not r.walls:
                continue
            total = 1e3 * sum(r.stages.values())
            cells = [_f(1e3 * r.stages[c], 2) if c in r.stages else "—" for c in cols]
            out.append(f"| {res.scene} | {r.config.value} | {r.threads} | {_f(total)} | " + " | ".join(cells) + " |")
    return out


def summary_table(results: Sequence[SceneResult], baseline: dict[tuple[str, str, int], float] | None = None
                  ) -> list[str]:
    """README's short table: per scene and thread count of the first configuration, ms per frame, real-time
    factor, reference substeps per frame and, with a baseline file, how many times fewer than there."""
    head = "| scene | particles | threads | substeps/frame | ms/frame | real-time factor | ref substeps/frame |"
    rule = "|---|---:|---:|---:|---:|---:|---:|"
    if baseline is not None:      # against the baseline's one-thread row (its 2-thread rows may be contended)
        head += " ref substeps/frame before (baseline file, 1 thread) | × fewer |"
        rule += "---:|---:|"
    out = [head, rule]
    for res in results:
        for r in res.rows:
            if not r.walls or r.config is not res.rows[0].config:
                continue
            line = (f"| {res.scene} | {r.particles} | {r.threads} | {np.median(r.substeps):.0f} | {_f(r.ms)} | "
                    f"{_f(rtf(res.frame_dt, r.ms), 2)}× | {_f(r.ref_substeps, 0)} |")
            if baseline is not None:
                before = baseline.get((res.scene, "shipped", 1), math.nan)
                line += f" {_f(before, 0)} | {_f(before / r.ref_substeps, 2)}× |"
            out.append(line)
    return out


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo, else platform)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def loadavg() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "n/a"


def _skipped_threads(settings: Settings) -> str:
    missing = [str(t) for t in DEFAULT_THREADS if t not in settings.threads and t > numba.config.NUMBA_NUM_THREADS]
    if not missing:
        return ""
    return f" ({','.join(missing)}-thread rows skipped: NUMBA_NUM_THREADS={numba.config.NUMBA_NUM_THREADS})"


def header(settings: Settings) -> str:
    """Date, machine, numba and the load average at start (the first line of the report)."""
    numba.get_num_threads()     # starts numba's thread pool, so its threading layer is known
    return (f"{datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC; CPU {cpu_model()}, "
            f"{os.cpu_count()} cores; numba {numba.__version__} ({numba.threading_layer()} threading layer, "
            f"pool of {numba.config.NUMBA_NUM_THREADS} threads), numpy {np.__version__}; threads per row "
            f"{','.join(map(str, settings.threads))}{_skipped_threads(settings)}; {settings.warmup} warm-up + "
            f"{settings.frames} timed frames of 0.02 s per row, blowing stroke (both wands ±0.2 m in y at 0.5 Hz); "
            f"load average at start {loadavg()}")


def load_baseline(path: Path) -> dict[tuple[str, str, int], float]:
    """(scene, config, threads) → reference substeps per frame from an earlier --json file."""
    try:
        data = json.loads(path.read_text())
        return {(res["scene"], row["config"], int(row["threads"])): float(row["ref_substeps_per_frame"])
                for res in data["scenes"] for row in res["rows"]}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise SurveyError(f"--baseline {path}: not a scene survey JSON ({type(exc).__name__}: {exc})") from None


# ---------------------------------------------------------------- command line
def _parse_list(text: str, what: str, cast: Callable[[str], object]) -> list:
    try:
        return [cast(q.strip()) for q in text.split(",") if q.strip()]
    except ValueError:
        raise SurveyError(f"--{what} {text!r}: expected a comma-separated list") from None


def settings_from_args(args: argparse.Namespace) -> Settings:
    """Validated settings (SurveyError naming the bad option)."""
    shipped = available_scenes()
    scenes = _parse_list(args.scenes, "scenes", str) or shipped
    unknown = [s for s in scenes if s not in shipped]
    if unknown:
        raise SurveyError(f"--scenes: unknown scene {unknown[0]!r}; shipped: {', '.join(shipped)}")
    try:
        configs = [Config(c) for c in _parse_list(args.configs, "configs", str)]
    except ValueError:
        raise SurveyError(f"--configs {args.configs!r}: allowed {', '.join(c.value for c in Config)}") from None
    pool = int(numba.config.NUMBA_NUM_THREADS)
    if args.threads is None:     # the default 1,2 shrinks to what numba's pool has (the header says so)
        threads = [t for t in DEFAULT_THREADS if t <= pool]
    else:
        threads = _parse_list(args.threads, "threads", int)
    bad = [t for t in threads if not 1 <= t <= pool]
    if not threads or bad:
        raise SurveyError(f"--threads {args.threads!r}: each count must be in [1, {pool}] (numba's pool; "
                          "unset NUMBA_NUM_THREADS or set it to the largest count wanted)")
    if not configs:
        raise SurveyError("--configs: at least one configuration")
    if args.frames < 1 or args.warmup < 1:
        raise SurveyError("--frames and --warmup must be >= 1 (the first frames compile and load numba)")
    if args.particles is not None and args.scale is not None:
        raise SurveyError("--particles and --scale exclude each other")
    if args.particles is not None and not MIN_PARTICLES <= args.particles <= MAX_PARTICLES:
        raise SurveyError(f"--particles {args.particles} outside [{MIN_PARTICLES}, {MAX_PARTICLES}]")
    if args.scale is not None and not (math.isfinite(args.scale) and args.scale > 0.0):
        raise SurveyError(f"--scale {args.scale!r} must be a finite number > 0")
    return Settings(scenes=tuple(dict.fromkeys(scenes)), configs=tuple(dict.fromkeys(configs)),
                    threads=tuple(dict.fromkeys(threads)), frames=args.frames, warmup=args.warmup,
                    particles=args.particles, scale=args.scale)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="bubble_scene_survey", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", default="", help="comma-separated scene names (default: every shipped scene)")
    ap.add_argument("--configs", default="shipped",
                    help=f"configurations, the first is the baseline ({', '.join(c.value for c in Config)})")
    ap.add_argument("--threads", default=None,
                    help="numba thread counts, side by side (default 1,2, or 1 when numba's pool has one thread)")
    ap.add_argument("--frames", type=int, default=DEFAULT_FRAMES, help=f"timed frames per row ({DEFAULT_FRAMES})")
    ap.add_argument("--warmup", type=int, default=DEFAULT_WARMUP, help=f"untimed frames first ({DEFAULT_WARMUP})")
    ap.add_argument("--particles", type=int, default=None, help="particle count for every scene (default: Table 1)")
    ap.add_argument("--scale", type=float, default=None, help="multiply each scene's particle count")
    ap.add_argument("--json", type=Path, default=None, help="also write every figure (and per-frame walls) here")
    ap.add_argument("--baseline", type=Path, default=None,
                    help="an earlier --json file: its reference substeps per frame get a column")
    ap.add_argument("--write-doc", action="store_true", help="replace the generated block of docs/speed.md")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    """Print the survey tables; optionally write JSON and the docs/speed.md block."""
    raw = list(sys.argv[1:] if argv is None else argv)
    args = parse_args(raw)
    try:
        settings = settings_from_args(args)
        baseline = load_baseline(args.baseline) if args.baseline is not None else None
    except SurveyError as exc:
        print(f"bubble_scene_survey: {exc}", file=sys.stderr)
        return 2
    lines: list[str] = []

    def say(text: str = "") -> None:
        print(text, flush=True)
        lines.append(text)

    started = time.perf_counter()
    say(header(settings))
    try:
        results = survey(settings, progress=lambda s: print(s, file=sys.stderr, flush=True))
    except SurveyError as exc:
        print(f"bubble_scene_survey: {exc}", file=sys.stderr)
        return 2
    errs = [f"{r.scene} {r.ref_oracle_error:.0e}" for r in results if not r.ref_oracle_error <= REF_CHECK_RTOL]
    say("")
    for line in format_tables(results, baseline):
        say(line)
    say("")
    if errs:
        say(f"WARNING: the reference substep disagrees with the numpy oracle: {', '.join(errs)}")
    say(f"load average at end {loadavg()}; survey wall {time.perf_counter() - started:.0f} s")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"header": lines[0], "settings": {
            "scenes": list(settings.scenes), "configs": [c.value for c in settings.configs],
            "threads": list(settings.threads), "frames": settings.frames, "warmup": settings.warmup,
            "particles": settings.particles, "scale": settings.scale},
            "scenes": [r.to_json() for r in results], "load_average_end": loadavg()}, indent=1))
    if args.write_doc:
        env = os.environ.get("NUMBA_NUM_THREADS")
        cmd = (f"NUMBA_NUM_THREADS={env} " if env else "") + shlex.join(["bubble_scene_survey", *raw])
        write_doc([f"`{cmd}`", "", *lines], tool=DOC_TOOL)
        replace_block(README, [f"`{cmd}` — {lines[0]}", "", *summary_table(results, baseline), "",
                                f"load average at end {loadavg()}; every column and the per-stage split: "
                                "docs/speed.md, *Shipped scenes*."], DOC_TOOL)
    failed = [r for res in results for r in res.rows if not r.finite]
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
