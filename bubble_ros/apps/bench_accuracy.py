"""What accuracy costs in time: every closed-form case over the choices that trade accuracy for CPU time.

Cases (closed forms of ../shared/physics-references.md, builders in apps/accuracy_cases.py):
catenoid neck radius vs R = a cosh(h/2a) at h/R = 0.5, 1.0, 1.2; the catenoid's collapse separation vs
1.3255; membrane f01 of a struck 5 cm disc, vacuum and air-loaded (air_mass at k = j01/a); a closed
bubble's ΔP·R/(4γ); the Taylor–Culick burst front in 8 directions; Mysels drainage (profile and liquid
conservation); film speed vs wand speed for sweeps at 0.25–2 m/s on the default scene (bench_plausibility's
harness, the guard's counters included). Axes: mesh resolution; substep safety and surface_tension bound
(gershgorin|power); integrator (semi_implicit; implicit with 1 or 4 steps per frame); surface model
(paper springs, springs at rest_fraction 0.5, area gradient frozen/exact). float32 is not offered by the
core (every kernel is float64), so it is not an axis.
Per configuration: relative error against the closed form, CPU seconds (time.process_time) per simulated
second and the real-time factor (simulated s per CPU s, one thread). Unstable or implausible configurations
are points marked as such. Run: `bench_accuracy [--quick] [--cases ...] [--write-doc] [--no-plots]`.
"""
from __future__ import annotations

import argparse
import copy
import dataclasses
import datetime
import functools
import math
import os
import shlex
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

import numpy as np
from scipy.special import j0

from bubble_ros.apps import accuracy_cases as ac
from bubble_ros.apps.doc_blocks import replace_block
from bubble_ros.core import tools
from bubble_ros.core.effects import air_pressure, area_tension, bursting, drainage, surface_tension as st
from bubble_ros.core.errors import FilmError
from bubble_ros.core.geometry import voronoi_areas
from bubble_ros.core.inertia import air_loaded_inv_mass
from bubble_ros.core.integrate import DEFAULT_MAX_SUBSTEPS, Integrator, advance_frame
from bubble_ros.core.model import Control, FilmState, Model, State
from bubble_ros.core.params import Physics

FRAME_DT = 0.02
REPO = Path(__file__).resolve().parents[2]
DOC_TOOL = "bench_accuracy"
BLOWUP_M = 1.0            # m of displacement from the start: a static case that moved this far blew up
REAL_TIME = 1.0           # CPU s per simulated s at real time


class Surface(Enum):
    """Surface-tension model of a configuration."""

    SPRINGS = "springs"                  # the paper's springs, rest length = meshed length
    SPRINGS_HALF = "springs_rest0.5"     # the paper's springs at rest_fraction 0.5 (pretensioned)
    AREA = "area"                        # -2γ∇A, frozen cotangent weights (the default form)
    AREA_EXACT = "area_exact"            # -2γ∇A evaluated every substep


class Stepper(Enum):
    """Time integrator of a configuration."""

    SEMI = "semi_implicit"
    IMPLICIT = "implicit"                # one Newton step per 20 ms frame
    IMPLICIT_4 = "implicit_x4"           # four implicit steps of 5 ms per frame


class Status(Enum):
    """How a configuration fared on a case."""

    OK = "ok"
    UNSTABLE = "unstable"                # non-finite, blown up, or a FilmError from the step bound
    IMPLAUSIBLE = "implausible"          # finite but the quantity is not there (no oscillation, no collapse, guard)


@dataclass(frozen=True)
class Config:
    """One point of the sweep; `resolution` means rings / around / subdivisions / particles / rows per case."""

    resolution: int
    surface: Surface | None = Surface.AREA   # None: the case has no surface tension (bursting, drainage)
    stepper: Stepper = Stepper.SEMI
    safety: float = 0.85
    bound: st.BoundMethod = st.BoundMethod.GERSHGORIN
    max_substeps: int = 4096
    substeps: int = 1                    # fixed substeps per frame of the force-free cases (bursting, drainage)
    frame_dt: float = FRAME_DT
    air_mass: bool = False

    def label(self) -> str:
        """Short text naming what differs from the defaults."""
        parts = [f"n{self.resolution}"] + ([self.surface.value] if self.surface is not None else [])
        if self.stepper is not Stepper.SEMI:
            parts.append(self.stepper.value)
        if self.safety != 0.85:
            parts.append(f"safety {self.safety:g}")
        if self.bound is not st.BoundMethod.GERSHGORIN:
            parts.append(f"bound {self.bound.value}")
        if self.max_substeps != 4096:
            parts.append(f"max_substeps {self.max_substeps} (clamped)")
        if self.substeps != 1:
            parts.append(f"{self.substeps} substeps")
        if self.frame_dt != FRAME_DT:
            parts.append(f"step {self.frame_dt:g} s")
        if self.air_mass:
            parts.append("air_mass")
        return " ".join(parts)


@dataclass
class Point:
    """One configuration's result on one case."""

    case: str
    config: Config
    error: float                         # relative error against the closed form (nan if none)
    cpu_s: float
    sim_s: float
    status: Status = Status.OK
    note: str = ""
    substeps_per_frame: float = 0.0

    @property
    def cpu_per_sim_s(self) -> float:
        """CPU seconds per simulated second."""
        return self.cpu_s / self.sim_s if self.sim_s > 0.0 else math.inf

    @property
    def rt_factor(self) -> float:
        """Simulated seconds per CPU second (> 1: faster than real time on one core)."""
        return self.sim_s / self.cpu_s if self.cpu_s > 0.0 else math.inf

    @property
    def usable(self) -> bool:
        """A point the Pareto front and the guidance may pick."""
        return self.status is Status.OK and math.isfinite(self.error) and math.isfinite(self.cpu_per_sim_s)


# ------------------------------------------------------------------------------------------ Pareto
def pareto_front(costs: Sequence[float], errors: Sequence[float]) -> list[int]:
    """Indices of the non-dominated points (no other point is at most as costly and at most as wrong, one
    strictly), ordered by cost; non-finite entries are never on the front."""
    pairs = enumerate(zip(costs, errors, strict=True))
    pts = [(c, e, i) for i, (c, e) in pairs if math.isfinite(c) and math.isfinite(e)]
    pts.sort(key=lambda p: (p[0], p[1]))
    front: list[int] = []
    best = math.inf
    for _c, e, i in pts:
        if e < best:
            front.append(i)
            best = e
    return front


def front_of(points: Sequence[Point]) -> set[int]:
    """Pareto front (indices into points) among the usable points."""
    usable = [k for k, p in enumerate(points) if p.usable]
    front = pareto_front([points[k].cpu_per_sim_s for k in usable], [points[k].error for k in usable])
    return {usable[k] for k in front}


def guidance(points: Sequence[Point], tolerance: float) -> tuple[Point | None, Point | None]:
    """(installation pick: the cheapest usable point within `tolerance`, else the most accurate at >= 1x real
    time, else the fastest; figure pick: the most accurate usable point, the cheaper of near ties within 10 %)."""
    usable = [p for p in points if p.usable]
    if not usable:
        return None, None
    # a clamped configuration reaches a static equilibrium, but its film lags any motion: never an installation's
    good = [p for p in usable if p.error <= tolerance and p.config.max_substeps == DEFAULT_MAX_SUBSTEPS]
    live = [p for p in usable if p.rt_factor >= 1.0]
    if good:
        install = min(good, key=lambda p: (p.cpu_per_sim_s, p.error))
    elif live:
        install = min(live, key=lambda p: (p.error, p.cpu_per_sim_s))
    else:
        install = min(usable, key=lambda p: p.cpu_per_sim_s)
    best = min(p.error for p in usable)
    figure = min((p for p in usable if p.error <= 1.1 * best + 1e-12), key=lambda p: p.cpu_per_sim_s)
    return install, figure


# ------------------------------------------------------------------------------------------ stepping
def surface_effect(cfg: Config, model: Model):
    """The configuration's surface-tension effect, built through the effect's own build()."""
    if cfg.surface is None:
        raise FilmError("this case's configuration has no surface-tension model")
    if cfg.surface is Surface.SPRINGS:
        return st.build({"bound": cfg.bound.value}, model)
    if cfg.surface is Surface.SPRINGS_HALF:
        return st.build({"bound": cfg.bound.value, "rest_fraction": 0.5}, model)
    form = "exact" if cfg.surface is Surface.AREA_EXACT else "frozen_cotangent"
    return area_tension.build({"form": form}, model, Physics(gamma=ac.GAMMA))


@dataclass
class Run:
    """What stepping did: CPU s, simulated s, substeps per frame and how it ended."""

    cpu_s: float = 0.0
    sim_s: float = 0.0
    substeps: int = 0
    frames: int = 0
    status: Status = Status.OK
    note: str = ""

    @property
    def substeps_per_frame(self) -> float:
        return self.substeps / self.frames if self.frames else 0.0


def _finite_and_near(state: State, x0: np.ndarray) -> bool:
    with np.errstate(all="ignore"):
        return bool(np.all(np.isfinite(state.x)) and np.all(np.isfinite(state.v))
                    and np.abs(state.x - x0).max(initial=0.0) < BLOWUP_M)


def step(model: Model, state: State, effects: list, sim_s: float, cfg: Config,
         on_frame: Callable[[int], bool] | None = None, run: Run | None = None) -> Run:
    """Advance sim_s with integrate.advance_frame as the configuration says (implicit_x4: four 5 ms calls per
    frame); stops at a blow-up (marked unstable) or when on_frame(k) returns True. Accumulates into `run`."""
    run = run or Run()
    implicit = cfg.stepper is not Stepper.SEMI
    calls = 4 if cfg.stepper is Stepper.IMPLICIT_4 else (cfg.substeps if not implicit else 1)
    dt = cfg.frame_dt / calls
    frames = int(round(sim_s / cfg.frame_dt))
    x0 = state.x.copy()
    forces = np.zeros_like(state.x)
    integrator = Integrator.IMPLICIT if implicit else Integrator.SEMI_IMPLICIT
    t0 = time.process_time()
    try:
        with np.errstate(all="ignore"):
            for k in range(frames):
                for _ in range(calls):
                    rep = advance_frame(model, state, Control(), effects, dt, integrator=integrator, safety=cfg.safety,
                                        max_substeps=cfg.max_substeps, forces=forces)
                    run.substeps += rep.substeps
                run.frames += 1
                run.sim_s += cfg.frame_dt
                if not _finite_and_near(state, x0):
                    run.status, run.note = Status.UNSTABLE, f"blew up in frame {k + 1}"
                    break
                if on_frame is not None and on_frame(k):
                    break
    except FilmError as exc:
        run.status, run.note = Status.UNSTABLE, f"FilmError: {str(exc).splitlines()[0][:80]}"
    run.cpu_s += time.process_time() - t0
    return run


def _point(case: str, cfg: Config, error: float, run: Run, note: str = "") -> Point:
    status = run.status
    if status is Status.OK and not math.isfinite(error):
        status = Status.IMPLAUSIBLE
    return Point(case, cfg, error if status is Status.OK else math.nan, run.cpu_s, run.sim_s, status,
                 "; ".join(n for n in (run.note, note) if n), run.substeps_per_frame)


# ------------------------------------------------------------------------------------------ cases
CATENOID_R = 0.1          # m ring radius
STATIC_THICKNESS = 10e-6  # m: slower waves (fewer substeps) for the static cases; equilibria do not depend on it
STATIC_DAMPING = 60.0     # 1/s: relaxes the static cases to equilibrium
COLLAPSED = 0.50          # neck / R below this after COLLAPSE_S: collapsing (the stable branch stays >= 0.5524)
COLLAPSE_S = 2.0          # s of relaxation per bisection step
CATENOID_S = 2.0          # s of relaxation: the frozen weights (refresh_s 0.1 s) need 2 s at n96, h/R 1.2


def _catenoid_run(cfg: Config, h_over_r: float, sim_s: float, run: Run, critical_start: bool = False) -> float:
    """Relax a film between two rings from a cylinder (or from the critical catenoid stretched to h, r(z) =
    R cosh(2 x0 z/h)/cosh x0, which no inertial overshoot carries past the saddle); neck / R (mean radius of the
    middle row), nan if it blew up."""
    x, tri, rings, middle = ac.cylinder_film(CATENOID_R, h_over_r * CATENOID_R, cfg.resolution)
    if critical_start:
        x[:, :2] *= (np.cosh(2.0 * ac.CATENOID_X0 * x[:, 2] / (h_over_r * CATENOID_R))
                     / math.cosh(ac.CATENOID_X0))[:, None]
    model = ac.make_model(x, tri, rings, thickness=STATIC_THICKNESS)
    state = ac.make_state(model, x, STATIC_THICKNESS)
    effects = [surface_effect(cfg, model), ac.LinearDamping(STATIC_DAMPING)]
    row = np.arange(middle * cfg.resolution, (middle + 1) * cfg.resolution)

    def collapsed(_: int) -> bool:
        return bool(np.hypot(state.x[row, 0], state.x[row, 1]).mean() < 0.6 * COLLAPSED * CATENOID_R)

    step(model, state, effects, sim_s, cfg, collapsed, run)
    if run.status is not Status.OK:
        return math.nan
    return float(np.hypot(state.x[row, 0], state.x[row, 1]).mean() / CATENOID_R)


def case_catenoid(cfg: Config, quick: bool) -> Point:
    """Neck radius against R = a cosh(h/2a) at h/R = 0.5, 1.0, 1.2 (quick: 1.0); error = the worst of them."""
    ratios = (1.0,) if quick else (0.5, 1.0, 1.2)
    run = Run()
    errs, notes = [], []
    for r in ratios:
        neck = _catenoid_run(cfg, r, 1.0 if quick else CATENOID_S, run)
        exact = ac.catenoid_neck_ratio(r)
        errs.append(abs(neck / exact - 1.0))
        notes.append(f"h/R {r:g}: {neck:.4f} vs {exact:.4f}")
        if run.status is not Status.OK:
            break
    return _point("catenoid", cfg, max(errs), run, ", ".join(notes))


def case_collapse(cfg: Config, quick: bool) -> Point:
    """Collapse separation by bisection on h/R in [1.20, 1.45]; error = |h_c/R − 1.3255| / 1.3255."""
    lo, hi = 1.20, 1.45
    sim_s = COLLAPSE_S
    run = Run()
    if _catenoid_run(cfg, hi, sim_s, run, True) >= COLLAPSED:
        return _point("collapse", cfg, math.nan, run, f"no collapse up to h/R {hi:g}")
    for _ in range(4 if quick else 7):
        if run.status is not Status.OK:
            break
        mid = 0.5 * (lo + hi)
        neck = _catenoid_run(cfg, mid, sim_s, run, True)
        if run.status is Status.UNSTABLE:
            break
        lo, hi = (mid, hi) if neck >= COLLAPSED else (lo, mid)
    if run.status is not Status.OK:
        return _point("collapse", cfg, math.nan, run)
    hc = 0.5 * (lo + hi)
    return _point("collapse", cfg, abs(hc / ac.CATENOID_COLLAPSE - 1.0), run,
                  f"h_c/R {hc:.4f} ± {0.5 * (hi - lo):.4f} vs {ac.CATENOID_COLLAPSE:.4f}")


MEMBRANE_RADIUS = 0.05
MEMBRANE_THICKNESS = 1e-6
MEMBRANE_AMPLITUDE = 1e-5


def case_membrane(cfg: Config, quick: bool) -> Point:
    """f01 of a struck 5 cm disc (e = 1 µm) from the centre's zero crossings; vacuum, or air-loaded with
    air_mass at k = j01/a (core.inertia) against σ = ρe + 2ρ_air/k."""
    x, tri, rim = ac.disc_film(MEMBRANE_RADIUS, cfg.resolution)
    model = ac.make_model(x, tri, rim, thickness=MEMBRANE_THICKNESS)
    k = ac.J01 / MEMBRANE_RADIUS
    if cfg.air_mass:
        area = voronoi_areas(x, model.triangles, model.vt_ptr, model.vt_tri)
        air_loaded_inv_mass(model.mass, model.inv_mass, area, k, out=model.inv_mass)
    exact = ac.membrane_f01(MEMBRANE_RADIUS, MEMBRANE_THICKNESS, air_wavenumber=k if cfg.air_mass else None)
    state = ac.make_state(model, x, MEMBRANE_THICKNESS)
    state.x[:, 2] = MEMBRANE_AMPLITUDE * j0(ac.J01 * np.hypot(x[:, 0], x[:, 1]) / MEMBRANE_RADIUS)
    centre = int(np.argmin(np.hypot(x[:, 0], x[:, 1])))
    probe = ac.Probe(centre)
    run = step(model, state, [surface_effect(cfg, model), probe], 10.0 / exact, cfg)
    z = np.asarray(probe.values)
    if run.status is Status.OK and np.abs(z).max(initial=0.0) > 100.0 * MEMBRANE_AMPLITUDE:
        run.status, run.note = Status.UNSTABLE, "amplitude grew 100×"
    hz = ac.measured_hz(z, np.asarray(probe.t)) if run.status is Status.OK else math.nan
    note = f"{hz:.2f} Hz vs {exact:.2f} Hz" if math.isfinite(hz) else "no oscillation (< 3 crossings)"
    return _point("membrane_air" if cfg.air_mass else "membrane_vacuum", cfg, abs(hz / exact - 1.0), run, note)


BUBBLE_RADIUS = 0.05
ATMOSPHERE_PA = 1000.0    # as hard_cases.with_surface: a softer gas (the bound grows with P/V)


def case_young_laplace(cfg: Config, quick: bool) -> Point:
    """A closed icosphere bubble with the physical Boyle pressure relaxes; error = |ΔP·R/(4γ) − 1|, R from the
    volume, averaged over the last 5 frames."""
    x, tri = ac.icosphere(cfg.resolution, BUBBLE_RADIUS)
    model = ac.make_model(x, tri, np.zeros(0, np.int32), thickness=STATIC_THICKNESS)
    state = ac.make_state(model, x, STATIC_THICKNESS)
    state.film_state[:] = FilmState.BUBBLE
    state.film_volume0[:] = 4.0 / 3.0 * math.pi * BUBBLE_RADIUS ** 3
    state.x *= 1.0 + 0.01 * np.random.default_rng(0).standard_normal((len(x), 1))   # a 1 % radial dent
    pressure = air_pressure.build({"form": "physical", "atmospheric_pressure": ATMOSPHERE_PA}, model,
                                  Physics(gamma=ac.GAMMA))
    effects = [surface_effect(cfg, model), pressure, ac.LinearDamping(STATIC_DAMPING)]
    sim_s = 0.4 if quick else 0.6
    frames = int(round(sim_s / FRAME_DT))
    samples: list[float] = []

    def sample(k: int) -> bool:
        if k >= frames - 5:
            radius = np.cbrt(3.0 * pressure.volumes[0] / (4.0 * np.pi))
            samples.append((pressure.pressures[0] - ATMOSPHERE_PA) * radius / (4.0 * ac.GAMMA))
        return False

    run = step(model, state, effects, sim_s, cfg, sample)
    value = float(np.mean(samples)) if samples else math.nan
    return _point("young_laplace", cfg, abs(value - 1.0), run, f"ΔP·R/(4γ) = {value:.4f}")


TC_THICKNESS = 1e-6
TC_RADIUS = 0.5


@functools.lru_cache(maxsize=4)
def _tc_film(particles: int) -> tuple[Model, State, np.ndarray, np.ndarray]:
    """The simulator's film on a flat 0.5 m ring (meshing 10k particles takes seconds: built once per size)."""
    wire = ac.circular_wire(radius=TC_RADIUS)
    model, state = tools.build_film_model(wire, tools.ToolParams(particles=particles, thickness0=TC_THICKNESS))
    centre, axes, _ = tools.loop_plane(wire)
    return model, state, centre, axes


def case_taylor_culick(cfg: Config, quick: bool) -> Point:
    """Burst front on the simulator's own film mesh (tools.build_film_model) ignited at the centre; speed per
    direction (0–105° by 15°) against √(2γ/(ρe)); error = the worst direction. `substeps` per 20 ms frame."""
    model, state, centre, axes = copy.deepcopy(_tc_film(cfg.resolution))
    effect = bursting.build({"spawn_droplets": False}, model, Physics(gamma=ac.GAMMA))
    x = state.x.copy()
    start = int(np.argmin(np.linalg.norm(x - centre, axis=1)))
    bursting.ignite(state, np.array([start]), 0.0)
    v = ac.taylor_culick(ac.GAMMA, TC_THICKNESS)
    arrival = np.full(model.n_particles, np.inf)
    alive = state.alive.copy()

    def record(_: int) -> bool:
        died = alive & ~state.alive
        arrival[died] = state.burst_ignite[died]
        alive[:] = state.alive
        return not state.alive.any()

    run = step(model, state, [effect], 2.0 * TC_RADIUS / v + FRAME_DT, cfg, record)
    if run.status is not Status.OK:
        return _point("taylor_culick", cfg, math.nan, run)
    ratios = ac.front_speeds(x, arrival, centre, axes, x[start]) / v
    worst = float(np.max(np.abs(ratios - 1.0))) if np.all(np.isfinite(ratios)) else math.nan
    note = "V/V_TC " + " ".join(f"{r:.3f}" for r in ratios) + f"; pass-cap hits {effect.pass_cap_hits}"
    return _point("taylor_culick", cfg, worst, run, note)


DRAIN_HEIGHT = 0.3        # m
DRAIN_T = 100.0           # s
DRAIN_E0 = 20e-6          # m


def case_drainage(cfg: Config, quick: bool) -> Point:
    """Vertical 30 cm film (lubrication law, μ = 1 mPa·s) drained 100 s; error = the worst |h/h_Mysels − 1| at
    z = 15–28 cm; implausible if the liquid is not conserved to 1e-9."""
    rows = cfg.resolution
    dx = DRAIN_HEIGHT / (rows - 1)
    x, tri = ac.grid(5, rows, dx, plane="xz")
    model = ac.model_from_mesh(x, tri)
    state = ac.state_for(model, x, DRAIN_E0)
    effect = drainage.build({"law": "lubrication", "viscosity": 1e-3}, model)
    w0 = float(state.water.sum())
    run = step(model, state, [effect], DRAIN_T, cfg)
    z = np.arange(rows) * dx
    e = state.thickness.reshape(rows, 5)[:, 2]
    sel = (z >= 0.15 - 1e-9) & (z <= 0.28 + 1e-9)
    err = float(np.max(np.abs(e[sel] / ac.mysels_thickness(z[sel], state.time) - 1.0)))
    lost = abs(float(state.water.sum()) - w0) / w0
    if lost > 1e-9:
        run.status, run.note = Status.IMPLAUSIBLE, f"liquid not conserved ({lost:.1e})"
    return _point("drainage", cfg, err, run, f"liquid conserved to {lost:.0e}; dx {100 * dx:.2g} cm")


PLAUS_SPEEDS = (0.25, 0.5, 1.0, 2.0)


def case_plausibility(cfg: Config, quick: bool) -> Point:
    """Default scene, both wands swept along the film normal (bench_plausibility.run_one, 1 s each); error =
    the worst |p99 film speed / wand speed − 1|; implausible when the p99 exceeds the allowance or a guard fired."""
    from bubble_ros.apps.bench_plausibility import run_one
    from bubble_ros.core.hard_cases import HardCase, SurfaceModel, prepare_scene, with_surface
    from bubble_ros.core.params import from_mapping
    from bubble_ros.core.scene import IntegratorSpec

    surface = cfg.surface
    models = {Surface.SPRINGS: SurfaceModel.SPRINGS, Surface.AREA: SurfaceModel.AREA}
    model = None if surface is None else models.get(surface)
    if model is None:
        name = "none" if surface is None else surface.value
        raise FilmError(f"plausibility: surface {name} is not a scene option here")
    if model is SurfaceModel.AREA and cfg.air_mass:
        model = SurfaceModel.AREA_AIR_MASS
    scene = with_surface(prepare_scene("default", HardCase.SWEEP, particles=cfg.resolution), model)
    effects = {k: (dataclasses.replace(v, bound=cfg.bound) if k == "surface_tension" else v)
               for k, v in scene.effects.items()}
    method = "semi_implicit" if cfg.stepper is Stepper.SEMI else "implicit"
    spec = from_mapping(IntegratorSpec, {"method": method, "safety": cfg.safety, "max_substeps": cfg.max_substeps,
                                         "implicit_substeps": 4 if cfg.stepper is Stepper.IMPLICIT_4 else 1},
                        "integrator")
    scene = dataclasses.replace(scene, effects=effects, integrator=spec, path=None)
    speeds = (0.5,) if quick else PLAUS_SPEEDS
    duration = 0.6 if quick else 1.0
    run = Run()
    errs, notes = [], []
    for speed in speeds:
        t0 = time.process_time()
        rep = run_one(scene, HardCase.SWEEP, None, speed=speed, duration=duration)
        run.cpu_s += time.process_time() - t0
        run.sim_s += rep.frames * FRAME_DT
        guards = sum(rep.guards.values())
        errs.append(abs(rep.p99_speed_max / max(rep.wand_speed_max, 1e-9) - 1.0))
        notes.append(f"{speed:g} m/s: p99 {rep.p99_speed_max:.2f}, ratio {rep.ratio_max:.2f}, guards {guards}")
        if not rep.all_finite or rep.error:
            run.status, run.note = Status.UNSTABLE, rep.error or "non-finite"
        elif run.status is Status.OK and (rep.ratio_max > 1.0 or guards):
            run.status, run.note = Status.IMPLAUSIBLE, f"{speed:g} m/s beyond the allowance or guarded"
    return _point("plausibility", cfg, max(errs) if errs else math.nan, run, "; ".join(notes))


# ------------------------------------------------------------------------------------------ the sweep
@dataclass(frozen=True)
class CaseSpec:
    """A case: runner, resolutions (coarse, mid, fine), what the resolution counts, and which axes apply."""

    name: str
    title: str
    run: Callable[[Config, bool], Point]
    resolutions: tuple[int, int, int]
    quick_resolution: int
    unit: str
    tolerance: float                     # error an installation accepts (the goals where it sets one)
    surfaces: bool = True                # surface, integrator, safety and bound axes apply
    air_mass: bool = False


CASES: dict[str, CaseSpec] = {c.name: c for c in (
    CaseSpec("catenoid", "Catenoid neck radius vs R = a·cosh(h/2a), h/R = 0.5, 1.0, 1.2", case_catenoid,
             (24, 48, 96), 24, "vertices around", 0.01),
    CaseSpec("collapse", "Catenoid collapse separation vs h/R = 1.3255", case_collapse, (24, 48, 72), 24,
             "vertices around", 0.02 / ac.CATENOID_COLLAPSE),
    CaseSpec("membrane_vacuum", "Membrane f01, vacuum (5 cm disc, 1 µm)", case_membrane, (4, 8, 16), 6,
             "rings", 0.02),
    CaseSpec("membrane_air", "Membrane f01, air-loaded (air_mass, k = j01/a)", case_membrane, (4, 8, 16), 6,
             "rings", 0.02, air_mass=True),
    CaseSpec("young_laplace", "Young–Laplace ΔP·R/(4γ) of a closed bubble", case_young_laplace, (2, 3, 4), 2,
             "icosphere subdivisions", 0.02),
    CaseSpec("taylor_culick", "Taylor–Culick rim speed vs √(2γ/(ρe)), 8 directions", case_taylor_culick,
             (1000, 3000, 10000), 1000, "particles", 0.05, surfaces=False),
    CaseSpec("drainage", "Mysels drainage profile at 100 s (and liquid conservation)", case_drainage,
             (16, 31, 61), 31, "rows over 30 cm", 0.05, surfaces=False),
    CaseSpec("plausibility", "Film speed vs wand speed, sweeps 0.25–2 m/s (default scene)", case_plausibility,
             (300, 600, 1500), 300, "particles", 0.25),
)}


def configs(spec: CaseSpec, quick: bool) -> list[Config]:
    """The configurations a case is run at (quick: the smallest useful set, one unstable point included)."""
    air = spec.air_mass
    if spec.name == "taylor_culick":
        if quick:
            return [Config(spec.quick_resolution, None, substeps=20)]
        return [Config(n, None, substeps=s) for n in spec.resolutions for s in (1, 4, 20)]
    if spec.name == "drainage":
        if quick:
            return [Config(spec.quick_resolution, None, frame_dt=0.1)]
        return [Config(n, None, frame_dt=dt) for n in spec.resolutions for dt in (0.02, 0.1, 0.5)]
    if spec.name == "plausibility":
        if quick:
            return [Config(spec.quick_resolution, Surface.SPRINGS)]
        lo, mid, hi = spec.resolutions
        return [Config(lo, Surface.SPRINGS), Config(mid, Surface.SPRINGS), Config(hi, Surface.SPRINGS),
                Config(mid, Surface.SPRINGS, bound=st.BoundMethod.POWER),
                Config(mid, Surface.SPRINGS, safety=0.5),
                Config(mid, Surface.SPRINGS, Stepper.IMPLICIT),
                Config(mid, Surface.AREA), Config(mid, Surface.AREA, air_mass=True)]
    q = spec.quick_resolution
    if quick:
        out = [Config(q, Surface.AREA, air_mass=air)]
        if spec.name == "catenoid":
            out += [Config(q, Surface.SPRINGS, air_mass=air), Config(q, Surface.AREA, max_substeps=1, air_mass=air)]
        if spec.name == "membrane_vacuum":
            out.append(Config(q, Surface.AREA, Stepper.IMPLICIT, air_mass=air))
        return out
    lo, mid, hi = spec.resolutions
    out = [Config(n, Surface.AREA, air_mass=air) for n in spec.resolutions]
    out += [Config(mid, s, air_mass=air) for s in (Surface.AREA_EXACT, Surface.SPRINGS, Surface.SPRINGS_HALF)]
    out.append(Config(hi, Surface.AREA_EXACT, air_mass=air))
    if spec.name != "collapse":          # the collapse bisection runs 6 relaxations per point: fewer points
        out += [Config(mid, Surface.SPRINGS_HALF, bound=st.BoundMethod.POWER, air_mass=air),
                Config(mid, Surface.AREA, Stepper.IMPLICIT, air_mass=air),
                Config(mid, Surface.AREA, Stepper.IMPLICIT_4, air_mass=air),
                Config(mid, Surface.AREA, safety=0.5, air_mass=air),
                Config(mid, Surface.AREA, safety=1.0, air_mass=air)]
    # clamped to one substep: the loop keeps the stable step, so the film lags (dynamics) or relaxes slowly (statics)
    out.append(Config(mid, Surface.AREA, max_substeps=1, air_mass=air))
    return out


def run_case(spec: CaseSpec, quick: bool, configs_: Iterable[Config] | None = None) -> list[Point]:
    """Every configuration of a case; an untimed run at the coarsest setting per kind of configuration first."""
    todo = list(configs_ if configs_ is not None else configs(spec, quick))
    coarse = min(spec.resolutions[0], spec.quick_resolution)
    warmed: set[tuple] = set()
    points = []
    for c in todo:
        kind = (c.surface, c.stepper, c.bound, c.air_mass)
        if kind not in warmed:       # numba compiles (or loads) each kernel on first use: not part of the cost
            warmed.add(kind)
            spec.run(dataclasses.replace(c, resolution=coarse), True)
        points.append(spec.run(c, quick))
    return points


# ------------------------------------------------------------------------------------------ output
def loadavg() -> str:
    """The 1/5/15-minute load averages, or n/a."""
    try:
        return " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "n/a"


def _fmt(v: float, spec: str = ".3g") -> str:
    return format(v, spec) if math.isfinite(v) else "–"


def case_table(spec: CaseSpec, points: Sequence[Point]) -> list[str]:
    """Markdown table of a case, Pareto points starred."""
    front = front_of(points)
    lines = [f"**{spec.title}** (resolution = {spec.unit})", "",
             "| configuration | error | CPU s / sim s | real-time × | substeps/frame | status | Pareto | detail |",
             "|---|---|---|---|---|---|---|---|"]
    for k, p in enumerate(points):
        err = f"{100 * p.error:.3g} %" if math.isfinite(p.error) else "–"
        sub = f"{p.substeps_per_frame:.3g}" if p.substeps_per_frame > 0 else "–"
        lines.append(f"| {p.config.label()} | {err} | {_fmt(p.cpu_per_sim_s)} | {_fmt(p.rt_factor)} | "
                     f"{sub} | {p.status.value} | {'★' if k in front else ''} | {p.note} |")
    return lines


def guidance_table(results: dict[str, list[Point]]) -> list[str]:
    """'For an installation pick X (error e, rt factor r); for a figure pick Y' per case, from the data."""
    lines = ["| case | accepted error | for an installation pick | error | real-time × | for a figure pick | error | "
             "real-time × |", "|---|---|---|---|---|---|---|---|"]
    for name, points in results.items():
        install, figure = guidance(points, CASES[name].tolerance)
        if install is None or figure is None:
            lines.append(f"| {name} | {100 * CASES[name].tolerance:.3g} % | no usable configuration | | | | | |")
            continue
        lines.append(f"| {name} | {100 * CASES[name].tolerance:.3g} % | {install.config.label()} | "
                     f"{100 * install.error:.3g} % | {install.rt_factor:.3g} | "
                     f"{figure.config.label()} | {100 * figure.error:.3g} % | {figure.rt_factor:.3g} |")
    return lines


def _area_live(points: Sequence[Point], tolerance: float) -> Point | None:
    """The cheapest usable area-gradient point within tolerance at >= 1x real time, or None."""
    fit = [p for p in points if p.usable and p.config.surface in (Surface.AREA, Surface.AREA_EXACT)
           and p.error <= tolerance and p.rt_factor >= 1.0 and p.config.max_substeps == DEFAULT_MAX_SUBSTEPS]
    return min(fit, key=lambda p: p.cpu_per_sim_s) if fit else None


GOALS: tuple[tuple[str, str, float], ...] = (
    ("catenoid", "area gradient within 1 % faster than real time", 0.01),
    ("membrane_vacuum", "area gradient within 2 % faster than real time", 0.02),
    ("membrane_air", "area gradient within 2 % faster than real time", 0.02),
    ("young_laplace", "area gradient within 2 % faster than real time", 0.02),
    ("collapse", "area gradient within ±0.02 of 1.3255 faster than real time", 0.02 / ac.CATENOID_COLLAPSE),
)


def goal_lines(results: dict[str, list[Point]]) -> list[str]:
    """The issue's goals, met or not, from the data."""
    out = []
    for case, text, tol in GOALS:
        if case in results:
            hit = _area_live(results[case], tol)
            out.append(f"- {case}: {text}: " + (f"met by {hit.config.label()} ({100 * hit.error:.3g} %, "
                                                  f"{hit.rt_factor:.3g}× real time)" if hit else "NOT met"))
    if "taylor_culick" in results:
        pts = results["taylor_culick"]
        worst = max((p.error for p in pts if p.usable), default=math.nan)
        ok = all(p.usable for p in pts) and worst <= 0.05
        out.append(f"- taylor_culick: within 5 % in every direction at every setting: {'met' if ok else 'NOT met'} "
                   f"(worst direction {100 * worst:.3g} %)")
    return out


def plot_case(spec: CaseSpec, points: Sequence[Point], path: Path) -> None:
    """Log-log error vs CPU s per simulated s: a point per configuration, Pareto front, real-time line; unstable
    and implausible points drawn as red crosses on a band above the finite errors."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.6), dpi=110)
    finite = [p.error for p in points if p.usable]
    top = max(finite, default=1.0) * 4.0 if finite else 1.0
    floor = 1e-6
    colours = {None: "tab:purple", Surface.SPRINGS: "tab:orange", Surface.SPRINGS_HALF: "tab:brown",
               Surface.AREA: "tab:blue",
               Surface.AREA_EXACT: "tab:green"}
    markers = {Stepper.SEMI: "o", Stepper.IMPLICIT: "s", Stepper.IMPLICIT_4: "D"}
    seen: set[str] = set()
    for p in points:
        cost = p.cpu_per_sim_s if math.isfinite(p.cpu_per_sim_s) else np.nan
        if p.usable:
            lab = f"{p.config.surface.value if p.config.surface else 'no tension'}, {p.config.stepper.value}"
            ax.scatter(cost, max(p.error, floor), c=colours[p.config.surface], marker=markers[p.config.stepper],
                       s=36, label=None if lab in seen else lab, zorder=3)
            seen.add(lab)
        else:
            lab = f"{p.status.value} (marked)"
            ax.scatter(cost, top, c="red", marker="x" if p.status is Status.UNSTABLE else "v", s=50,
                       label=None if lab in seen else lab, zorder=3)
            seen.add(lab)
            ax.annotate(p.config.label(), (cost, top), fontsize=5, rotation=20, xytext=(3, -10),
                        textcoords="offset points")
    front = sorted(front_of(points), key=lambda k: points[k].cpu_per_sim_s)
    if front:
        ax.plot([points[k].cpu_per_sim_s for k in front], [max(points[k].error, floor) for k in front], "k--",
                lw=1, label="Pareto front", zorder=2)
        for k in front:
            ax.annotate(points[k].config.label(), (points[k].cpu_per_sim_s, max(points[k].error, floor)),
                        fontsize=6, xytext=(4, -8), textcoords="offset points")
    ax.axvline(REAL_TIME, color="grey", lw=1, ls=":", label="real time (1 CPU s per sim s)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("CPU s per simulated s (one thread)")
    ax.set_ylabel("relative error vs closed form")
    ax.set_title(spec.title, fontsize=9)
    ax.grid(True, which="both", lw=0.3, alpha=0.5)
    ax.legend(fontsize=6, loc="best")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


# ------------------------------------------------------------------------------------------ main
def main(argv: list[str] | None = None) -> int:
    """Run the cases, print a table per case and the guidance, plot, and optionally write the doc blocks."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES), metavar="CASE",
                    help="cases to run (default all: " + ", ".join(CASES) + ")")
    ap.add_argument("--quick", action="store_true", help="CI smoke test: one coarse setting per case, short runs")
    ap.add_argument("--no-plots", action="store_true", help="do not write docs/img/accuracy_<case>.png")
    ap.add_argument("--img-dir", type=Path, default=REPO / "docs" / "img", help="where the plots go")
    ap.add_argument("--write-doc", action="store_true",
                    help="replace the generated blocks of docs/accuracy.md and README.md")
    args = ap.parse_args(argv)
    raw = argv if argv is not None else sys.argv[1:]
    env = os.environ.get("NUMBA_NUM_THREADS")
    cmd = (f"NUMBA_NUM_THREADS={env} " if env else "") + shlex.join(["bench_accuracy", *raw])
    lines: list[str] = []

    def say(text: str = "") -> None:
        print(text, flush=True)
        lines.append(text)

    started = time.perf_counter()
    start_load = loadavg()
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    say(f"`{cmd}` — {stamp}; load average at start {start_load}; CPU time = time.process_time of this process; "
        f"real-time × = simulated s per CPU s. float32: not offered (every film kernel is float64).")
    say("")
    results: dict[str, list[Point]] = {}
    for name in args.cases:
        spec = CASES[name]
        results[name] = run_case(spec, args.quick)
        for line in case_table(spec, results[name]):
            say(line)
        say("")
        if not args.no_plots:
            plot_case(spec, results[name], args.img_dir / f"accuracy_{name}.png")
    say("**Guidance** (generated: installation = the cheapest usable configuration within the accepted error, else "
        "the most accurate at ≥ 1× real time; figure = the most accurate, the cheaper of near ties within 10 %)")
    say("")
    guide = guidance_table(results)
    for line in guide:
        say(line)
    say("")
    goals = goal_lines(results)
    if goals:
        say("**Goals of issue 11** (generated)")
        say("")
        for line in goals:
            say(line)
        say("")
    say(f"load average at end {loadavg()}; wall {time.perf_counter() - started:.0f} s")
    if args.write_doc:
        replace_block(REPO / "docs" / "accuracy.md", lines, DOC_TOOL)
        images = " ".join(f"[{n}](docs/img/accuracy_{n}.png)" for n in results)
        replace_block(REPO / "README.md", [f"`{cmd}` — {stamp}; load average at start {start_load}, at end "
                                           f"{loadavg()}", "", *guide, "", *goals, "",
                                           f"Plots: {images}; every table: [docs/accuracy.md](docs/accuracy.md)."],
                      DOC_TOOL)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
