"""The film simulator: wire update, when topology changes (core.topology does it), geometry, the frame loop.

The step is built from exactly the scene's effects (via build_effect); nothing else here knows which
effects exist. Each frame goes through core.integrate.advance_frame, the one integrator loop: the effects'
per-frame work, then the substeps of the stiff ones (effects.base describes the protocol).
"""
from __future__ import annotations

import dataclasses
import time as _time
from dataclasses import dataclass

import numpy as np
from scipy.spatial import QhullError

from bubble_ros.core import integrate
from bubble_ros.core.effects.base import Effect, EffectBase, build_effect
from bubble_ros.core.errors import FilmError
from bubble_ros.core.geometry import MeshGeometry, update_thickness
from bubble_ros.core.inertia import air_loaded_inv_mass, reload_air_inertia
from bubble_ros.core.model import Control, FilmState, Model, State
from bubble_ros.core.plausibility import FrameCheck, WandSpeedHistory, check_frame
from bubble_ros.core.scene import IntegratorKind, Scene
from bubble_ros.core.tools import (
    WATER_DENSITY,
    Ring,
    Rope,
    SolutionControl,
    checked_control,
    film_arrays,
    make_wire,
    slerp_on_loop,
)
from bubble_ros.core.topology import append_film, compact, empty_model_state, pinch_off


@dataclass
class FilmSnapshot:
    """Publishable copy of the film (dtypes fixed by docs/design.md)."""

    positions: np.ndarray           # float32 (N,3)
    thickness: np.ndarray           # float32 (N,) m
    air_flow: np.ndarray            # float32 (N,) |air_i|
    triangles: np.ndarray           # uint32 (T,3)
    topology_generation: int
    film_offsets: np.ndarray        # uint32 (F+1,)
    film_states: np.ndarray         # uint8 (F,) FilmState values
    film_volumes: np.ndarray        # float32 (F,) m^3 (0 for attached films)
    wire: np.ndarray                # float32 (W,3)
    solution_level: float
    droplet_positions: np.ndarray   # float32 (D,3)
    droplet_velocities: np.ndarray  # float32 (D,3)
    droplet_radii: np.ndarray       # float32 (D,)


SEAT_TOLERANCE = 0.05   # m: first wand tips farther than this from the scene's left0/right0 re-mesh the tool
BURST_BOUND_S = 2.0     # s: deadline of a film that started to burst without one from an effect (e.g. the guard)


class Simulation:
    """Advances all films of one scene by fixed frames of scene.frame_dt with stability-bounded substeps."""

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self.tool = scene.tool
        self.wire: Rope | Ring = make_wire(scene.tool)
        self.solution = SolutionControl.for_tool(scene.tool)
        self.model, self.state = empty_model_state()
        self.timings: dict[str, float] = {}
        self.counters: dict[str, int] = {"bubbles": 0, "films": 0, "compactions": 0, "spawn_failures": 0,
                                         "bubbles_removed": 0, "bubbles_popped_on_floor": 0, "substeps_clamped": 0,
                                         "bursts": 0,
                                         "guard_frames_redone": 0, "guard_films_burst": 0,
                                         "solution_refills": 0, "solution_dry_frames": 0,
                                         "bursts_finished_by_timeout": 0}
        self.guard = scene.guard
        self.last_check = FrameCheck(0.0, 0.0, True)
        self._wand_speeds = WandSpeedHistory(self.guard.window_s, scene.frame_dt)
        self.substeps = 0
        self._last_film_end = -np.inf
        self._boundary_target = np.zeros((0, 3))
        self.effects: list[tuple[str, Effect]] = []
        self._geometry: MeshGeometry | None = None
        self._geometry_of: Model | None = None
        self._seated = not scene.tool.seat_on_first_control
        self._spawn_film()
        for name, params in scene.effects.items():
            try:
                self.effects.append((name, build_effect(name, params, self.model, scene.physics)))
            except ModuleNotFoundError as exc:
                raise FilmError(f"effect {name!r} is listed by scene {scene.name!r} but its module is "
                                f"missing: {exc}") from None
        self._link_effects()
        self._forces = np.zeros((self.model.n_particles, 3))
        self._frame_forces = np.zeros((self.model.n_particles, 3))
        self._integrator = integrate.Integrator.IMPLICIT if scene.integrator.method is IntegratorKind.IMPLICIT \
            else integrate.Integrator.SEMI_IMPLICIT
        if self._integrator is integrate.Integrator.IMPLICIT and \
                all(type(e).jacobian is EffectBase.jacobian for _, e in self.effects):
            raise FilmError("integrator.method 'implicit' needs an effect with a spring Jacobian (surface_tension)")
        self.last_report = integrate.FrameReport(0, False, 0.0, 0.0, 0)
        self._update_geometry()

    # ------------------------------------------------------------------ public API
    @property
    def time(self) -> float:
        """Simulated seconds."""
        return self.state.time

    def attached_film(self) -> int | None:
        """Index of the film on the tool, or None."""
        k = np.flatnonzero(self.state.film_state == FilmState.ATTACHED)
        return int(k[0]) if k.shape[0] else None

    def step(self, control: Control) -> None:
        """Advance one frame of scene.frame_dt driven by the wand control (FilmError, state untouched, for a
        non-finite or absurd control)."""
        ctl = checked_control(control, self.tool)
        dt = self.scene.frame_dt
        timings: dict[str, float] = {}
        t0 = _time.perf_counter()
        if not self._seated:
            self._seat(ctl)
        self.wire.update(ctl, dt)
        ctl = self._as_moved(ctl)
        if self.solution.update(ctl, dt) is not None:
            self.counters["solution_refills"] += 1
        t1 = _time.perf_counter()
        timings["wire"] = t1 - t0
        self._topology()
        t2 = _time.perf_counter()
        timings["topology"] = t2 - t1
        self._drive_boundary(dt)
        self._update_geometry()
        t3 = _time.perf_counter()
        timings["geometry"] = t3 - t2
        for name, _ in self.effects:
            timings[name] = 0.0
        timings["integrate"] = 0.0
        bursting_before = self.state.film_state == FilmState.BURSTING
        self._guarded_substeps(ctl, dt, timings)
        self.counters["bursts"] += int(np.count_nonzero((self.state.film_state == FilmState.BURSTING)
                                                        & ~bursting_before))
        self._bound_bursts()
        b = self.model.boundary
        if b.shape[0]:
            self.state.x[b] = self._boundary_target
        self.state.film_age += dt
        timings["total"] = _time.perf_counter() - t0
        self.timings = timings

    def _as_moved(self, ctl: Control) -> Control:
        """The control with the wand velocities the wire really moved at this frame (the air follows the wire:
        a tracking jump the tips catch up on at tool.max_tip_speed blows no faster than that)."""
        if isinstance(self.wire, Rope):
            return dataclasses.replace(ctl, left_velocity=self.wire.left_velocity.copy(),
                                       right_velocity=self.wire.right_velocity.copy())
        return dataclasses.replace(ctl, right_velocity=self.wire.velocity.copy())

    def snapshot(self) -> FilmSnapshot:
        """Float32/uint32 copies of the current film, wire and droplets."""
        s, m = self.state, self.model
        vol = np.where(s.film_state == FilmState.ATTACHED, 0.0, np.abs(s.film_volume)) if s.film_volume.shape[0] \
            else np.zeros(m.n_films)
        return FilmSnapshot(
            positions=s.x.astype(np.float32), thickness=s.thickness.astype(np.float32),
            air_flow=np.linalg.norm(s.air, axis=1).astype(np.float32), triangles=m.triangles.astype(np.uint32),
            topology_generation=int(m.generation), film_offsets=m.film_offsets.astype(np.uint32),
            film_states=s.film_state.astype(np.uint8), film_volumes=vol.astype(np.float32),
            wire=self.wire.points.astype(np.float32), solution_level=float(self.solution.level),
            **self._droplets(),
        )

    def _droplets(self) -> dict[str, np.ndarray]:
        """The state's droplets (bursting makes them) as float32."""
        s = self.state
        return {"droplet_positions": s.droplet_x.reshape(-1, 3).astype(np.float32),
                "droplet_velocities": s.droplet_v.reshape(-1, 3).astype(np.float32),
                "droplet_radii": s.droplet_r.reshape(-1).astype(np.float32)}

    def _link_effects(self) -> None:
        """Each effect's `link` once all are built (the shipped effects need none: they share data through State,
        e.g. collisions' state.burst_request that bursting reads)."""
        by_name = dict(self.effects)
        for _, effect in self.effects:
            effect.link(by_name)

    # ------------------------------------------------------------------ frame stages
    def _speed_limit(self, ctl: Control) -> float:
        """Fastest plausible film particle this frame: speed_factor × recent wand/wire speed + speed_margin."""
        b = self.model.boundary
        wire_speed = float(np.linalg.norm(self.state.v[b], axis=1).max()) if b.shape[0] else 0.0
        wands = [float(np.linalg.norm(vel)) for vel, on in ((ctl.left_velocity, ctl.left_tracked),
                                                             (ctl.right_velocity, ctl.right_tracked)) if on]
        recent = self._wand_speeds.push(max([wire_speed, *wands]))
        return self.guard.speed_factor * recent + self.guard.speed_margin

    def _check(self) -> FrameCheck:
        m, s = self.model, self.state
        return check_frame(s.x, s.v, m.inv_mass, s.alive, m.ring_ptr, m.ring_nbr, m.ring_rest)

    def _guarded_substeps(self, ctl: Control, dt: float, timings: dict[str, float]) -> None:
        """Substeps, then the plausibility guard: an implausible frame is redone with smaller steps from a
        checkpoint, and a film still implausible then bursts; neither is ever published."""
        t_start = self.state.time
        limit = self._speed_limit(ctl)
        guard = self.guard.enabled and self.model.n_particles > 0
        saved = self._checkpoint() if guard else None
        self._advance(ctl, dt, timings)
        if saved is None:
            if not (np.all(np.isfinite(self.state.x)) and np.all(np.isfinite(self.state.v))):
                raise FilmError("film positions became non-finite; lower integrator.safety or enable the guard")
            return
        self.last_check = self._check()
        if self.last_check.plausible(self.guard, limit):
            return
        self.counters["guard_frames_redone"] += 1
        self._restore(saved)
        saved = self._checkpoint()
        self._advance(ctl, dt, timings, refine=self.guard.redo_factor)
        self.last_check = self._check()
        if self.last_check.plausible(self.guard, limit):
            return
        films = self._implausible_films(limit)
        self._restore(saved)
        self.state.time = t_start + dt
        self._burst_films(films)
        self.last_check = self._check()

    def _checkpoint(self) -> tuple[State, dict[str, float]]:
        """A copy of the evolving state (all film, front, contact and droplet data live there) and of the tool's
        solution level; effects hold only caches and workspace, which every `frame` rebuilds from the state."""
        return self.state.copy(), dict(self.solution.__dict__)

    def _restore(self, saved: tuple[State, dict[str, float]]) -> None:
        state, solution = saved
        self.state = state
        self.solution.__dict__.update(solution)

    def _implausible_films(self, limit: float) -> np.ndarray:
        """Films holding a non-finite, too fast or over-stretched particle."""
        m, s = self.model, self.state
        with np.errstate(all="ignore"):
            speed = np.linalg.norm(s.v, axis=1)
            rows = np.repeat(np.arange(m.n_particles), np.diff(m.ring_ptr))
            stretch = np.linalg.norm(s.x[m.ring_nbr] - s.x[rows], axis=1) / np.maximum(m.ring_rest, 1e-300)
            bad = ~np.isfinite(s.x).all(axis=1) | ~np.isfinite(s.v).all(axis=1)
            bad |= (m.inv_mass > 0.0) & s.alive & ~(speed <= limit)
            over = ~(stretch <= self.guard.max_stretch) & s.alive[rows] & s.alive[m.ring_nbr]
        bad[rows[over]] = True
        return np.unique(m.film_of_vertex[bad & s.alive]) if bad.any() else np.zeros(0, np.int64)

    def _burst_films(self, films: np.ndarray) -> None:
        """The guard's last resort: the implausible films burst as a real film would (all their particles go)."""
        s, m = self.state, self.model
        for k in films:
            s.alive[m.film_offsets[k]:m.film_offsets[k + 1]] = False
            s.film_state[k] = FilmState.BURSTING
            self.counters["guard_films_burst"] += 1

    def _advance(self, ctl: Control, dt: float, timings: dict[str, float], refine: int = 1) -> None:
        """One frame through integrate.advance_frame (refine × the bound's substeps when the guard redoes it)."""
        spec = self.scene.integrator
        report = integrate.advance_frame(
            self.model, self.state, ctl, [e for _, e in self.effects], dt, self._integrator, spec.safety,
            spec.max_substeps, self._forces, implicit_substeps=spec.implicit_substeps, refine=refine,
            kinematic_target=self._boundary_target, frame_forces=self._frame_forces, timings=timings)
        self.last_report = report
        self.substeps = report.substeps
        if report.clamped:
            self.counters["substeps_clamped"] += 1

    def _drive_boundary(self, dt: float) -> None:
        """Boundary particles are kinematic: velocity set so the substeps carry them onto the wire."""
        b = self.model.boundary
        if b.shape[0] == 0:
            self._boundary_target = np.zeros((0, 3))
            return
        self._boundary_target = slerp_on_loop(self.wire.points, self.model.boundary_wire)
        self.state.v[b] = (self._boundary_target - self.state.x[b]) / dt

    def _update_geometry(self) -> None:
        """This frame's Voronoi areas, normals and film volumes (one pass, core.geometry.MeshGeometry), thickness
        and, with tool.air_mass, the air-loaded inertia."""
        m, s = self.model, self.state
        geometry = self._geometry
        if geometry is None or self._geometry_of is not m:          # per-topology corner index and workspace
            geometry = self._geometry = MeshGeometry(m.triangles, m.vt_ptr, m.vt_tri, m.film_of_vertex, m.n_films)
            self._geometry_of = m
        s.area, s.normal, s.film_volume = geometry.compute(s.x)
        update_thickness(s.water, s.area, s.thickness)
        if self.tool.air_mass:      # inertia of water + entrained air for this frame's areas (weight unchanged);
            # air taken on comes in at its film's velocity (inertia.py): no kinetic energy relative to the film
            reload_air_inertia(m.mass, m.inv_mass, s.area, s.v, self.tool.air_wavenumber,
                               x=s.x, triangles=m.triangles, vt_ptr=m.vt_ptr, vt_tri=m.vt_tri)

    # ------------------------------------------------------------------ topology (the one place)
    def _next_generation(self) -> int:
        return int(self.model.generation) + 1

    def _set(self, model: Model, state: State, old_to_new: np.ndarray | None = None) -> None:
        """Install a new Model/State; `old_to_new` (from compact, -1 dropped) goes to each effect's remap first."""
        self.model, self.state = model, state
        self._forces = np.zeros((model.n_particles, 3))
        self._frame_forces = np.zeros((model.n_particles, 3))
        for _, effect in self.effects:
            if old_to_new is not None:
                effect.remap(old_to_new)
            effect.rebuild(model)

    def _bound_bursts(self) -> None:
        """A film bursting without a deadline from an effect (the guard's, a scene without bursting) gets one."""
        s = self.state
        unset = (s.film_state == FilmState.BURSTING) & (s.film_burst_deadline <= 0.0)
        s.film_burst_deadline[unset] = s.time + BURST_BOUND_S

    def _finish_overdue_bursts(self) -> None:
        """Films still bursting past their deadline are finished (each effect's `finish_films`, e.g. bursting's
        droplets, then every particle left dies), so no remnant holds the wire or the scene for good."""
        s, m = self.state, self.model
        late = np.flatnonzero((s.film_state == FilmState.BURSTING) & (s.film_burst_deadline > 0.0)
                              & (s.time >= s.film_burst_deadline))
        overdue = np.array([k for k in late if s.alive[m.film_offsets[k]:m.film_offsets[k + 1]].any()], np.int64)
        if overdue.shape[0] == 0:
            return
        for _, effect in self.effects:
            effect.finish_films(m, s, overdue)
        for k in overdue:
            s.alive[m.film_offsets[k]:m.film_offsets[k + 1]] = False
        self.counters["bursts_finished_by_timeout"] += int(overdue.shape[0])

    def _topology(self) -> None:
        self._finish_overdue_bursts()
        k = self.attached_film()
        if k is not None and self._should_pinch(k):
            self._pinch_off(k)
        self._mark_lost_bubbles()
        b = self.model.boundary
        if b.shape[0] and not self._film_on_tool():          # a burst film left only its wire particles
            self.state.alive[b] = False
        if not np.all(self.state.alive):
            had_film = b.shape[0] > 0
            model, state, index = compact(self.model, self.state, self._next_generation())
            self.counters["compactions"] += 1
            self._set(model, state, index)
            if had_film and not self._film_on_tool():          # the film on the tool burst
                self._last_film_end = self.state.time
        if not self._film_on_tool():
            if not self.solution.can_make_film():
                self.counters["solution_dry_frames"] += 1     # the tool is dry: no film until a refill
            elif self._can_spawn():
                self._spawn_film()

    def _film_on_tool(self) -> bool:
        """Whether a film (attached, or still bursting) holds the wire: its wire particles have triangles."""
        b = self.model.boundary
        return bool(b.shape[0]) and bool(np.any(np.diff(self.model.vt_ptr)[b] > 0))

    def _should_pinch(self, k: int) -> bool:
        if self.state.film_age[k] < self.tool.min_film_age:
            return False
        if isinstance(self.wire, Rope):
            return self.wire.tip_distance() < self.tool.closing_distance
        ring = self.wire
        if ring.through_plane_speed() >= self.tool.flick_speed:
            return True
        a, b = self.model.film_offsets[k], self.model.film_offsets[k + 1]
        depth = np.abs((self.state.x[a:b] - ring.center) @ ring.normal).max(initial=0.0)
        return bool(depth >= self.tool.ring_pinch_depth * self.tool.ring_radius)

    def _can_spawn(self) -> bool:
        if not self.solution.can_make_film():
            return False
        if self.state.time - self._last_film_end < self.tool.respawn_delay:
            return False
        if isinstance(self.wire, Rope):
            return self.wire.tip_distance() >= self.tool.reopen_distance
        return True

    def _spawn_film(self) -> None:
        try:
            f = film_arrays(self.wire.points, self.tool, self.solution.level)
        except (FilmError, ValueError, QhullError):   # a loop too flat or degenerate to mesh: retried next frame
            self.counters["spawn_failures"] += 1
            return
        model, state = append_film(self.model, self.state, self._next_generation(), f.x, f.triangles,
                                   f.rest_length, f.mass, f.inv_mass, f.water, f.boundary, f.boundary_wire,
                                   f.spring_i, f.spring_j)
        self.counters["films"] += 1
        self._set(model, state)

    def _seat(self, ctl: Control) -> None:
        """Re-mesh the tool at the first tracked wand tips when they are far from tool.left0/right0."""
        if not (ctl.right_tracked and (ctl.left_tracked or isinstance(self.wire, Ring))):
            return
        self._seated = True
        off = max(float(np.linalg.norm(ctl.left - np.array(self.tool.left0))),
                  float(np.linalg.norm(ctl.right - np.array(self.tool.right0))))
        if off <= SEAT_TOLERANCE or self.model.n_films != 1 or self.attached_film() != 0:
            return
        self.tool = dataclasses.replace(self.tool, left0=tuple(ctl.left.tolist()),
                                        right0=tuple(ctl.right.tolist()))
        self.wire = make_wire(self.tool)
        generation, n_old = self.model.generation, self.model.n_particles
        model, _ = empty_model_state()
        gone = np.full(n_old, -1, np.int64)
        state = self.state.remapped(np.zeros(0, np.int64), gone, np.zeros(0, np.int64))    # time, droplets kept
        self._set(dataclasses.replace(model, generation=generation), state, gone)
        self._spawn_film()

    def _pinch_off(self, k: int) -> None:
        """Film k closes into a free bubble (topology.pinch_off); the tool's solution and counters follow."""
        model, state, index = pinch_off(self.model, self.state, k, self._next_generation(), WATER_DENSITY,
                                        stiffness=self.stiffness_rows)
        self.solution.use_for_bubble()
        self.counters["bubbles"] += 1
        self._last_film_end = self.state.time
        self._set(model, state, index)

    def stiffness_rows(self, model: Model, state: State) -> np.ndarray:
        """Per-particle rows of the per-substep effects' step bounds, summed, with the inertia the substeps will
        see (the entrained air of tool.air_mass included): which particles set the substeps."""
        if self.tool.air_mass:
            model = dataclasses.replace(model, inv_mass=air_loaded_inv_mass(model.mass, model.inv_mass, state.area,
                                                                            self.tool.air_wavenumber))
        rows = np.zeros(model.n_particles)
        for _, effect in self.effects:
            if effect.per_substep:
                part = effect.omega_sq_rows(model, state)
                if part is not None:
                    rows += part
        return rows

    def _mark_lost_bubbles(self) -> None:
        """A bubble that touches the floor bursts from the contact (a wet bubble pops on a floor) when the scene
        has the bursting effect, else it is removed; the oldest beyond max_bubbles are removed."""
        s, m = self.state, self.model
        bubbles = np.flatnonzero(s.film_state == FilmState.BUBBLE)
        pops = any(name == "bursting" for name, _ in self.effects)
        drop, popped = [], []
        for k in bubbles:
            a, b = m.film_offsets[k], m.film_offsets[k + 1]
            low = a + np.flatnonzero(s.x[a:b, 2] < self.tool.physics.floor_z)
            if low.shape[0] == 0:
                continue
            if pops:
                s.ignite(low, s.time)
                popped.append(k)
                self.counters["bubbles_popped_on_floor"] += 1
            else:
                drop.append(k)
        rest = [k for k in bubbles if k not in drop and k not in popped]
        drop += rest[: max(0, len(rest) - self.tool.max_bubbles)]
        for k in drop:
            s.alive[m.film_offsets[k]:m.film_offsets[k + 1]] = False
            self.counters["bubbles_removed"] += 1
