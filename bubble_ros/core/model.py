"""Model (static topology and parameters), State (evolving per particle) and Control (per-frame inputs).

Split as MuJoCo's mjModel/mjData and Warp's Model/State/Control: effects read Model, read/write State,
read Control, and never keep their own copies of topology. A topology change (bursting, pinch-off,
a new film) builds a new Model and bumps `generation`.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from enum import Enum, IntEnum
from typing import Any

import numpy as np


class FilmState(IntEnum):
    """Lifecycle of one film; values match the FILM_* constants of msg/FilmMesh.msg."""

    ATTACHED = 0
    BUBBLE = 1
    BURSTING = 2


@dataclass
class Model:
    """Static data of all particles for one topology generation (structure of arrays).

    Springs are the mesh edges. The CSR one-ring (`ring_ptr`, `ring_nbr`, `ring_rest`, `ring_spring`)
    lists, for vertex i, entries ring_ptr[i]..ring_ptr[i+1]-1: neighbour index, rest length of that
    edge (duplicated per direction so kernels avoid an indirection) and the spring index.
    `vt_ptr`/`vt_tri` is the vertex→triangle CSR used by per-vertex gathers of areas and normals.
    Films are consecutive vertex ranges `film_offsets[k]..film_offsets[k+1]-1`.
    """

    generation: int
    triangles: np.ndarray          # (T,3) int32
    spring_i: np.ndarray           # (S,) int32, spring_i < spring_j
    spring_j: np.ndarray           # (S,) int32
    rest_length: np.ndarray        # (S,) float64
    ring_ptr: np.ndarray           # (N+1,) int32
    ring_nbr: np.ndarray           # (nnz,) int32
    ring_rest: np.ndarray          # (nnz,) float64
    ring_spring: np.ndarray        # (nnz,) int32
    vt_ptr: np.ndarray             # (N+1,) int32
    vt_tri: np.ndarray             # (nvt,) int32
    mass: np.ndarray               # (N,) float64, kg
    inv_mass: np.ndarray           # (N,) float64 1/inertia (water, + entrained air with tool.air_mass), 0 = kinematic
    boundary: np.ndarray           # (B,) int32 vertex indices attached to the wire
    boundary_wire: np.ndarray      # (B,) float64 parameter along the wire polyline in [0, 1)
    film_offsets: np.ndarray       # (F+1,) int32
    film_of_vertex: np.ndarray     # (N,) int32

    @property
    def n_particles(self) -> int:
        return int(self.mass.shape[0])

    @property
    def n_springs(self) -> int:
        return int(self.spring_i.shape[0])

    @property
    def n_films(self) -> int:
        return int(self.film_offsets.shape[0] - 1)


class Per(Enum):
    """What one row of a State array belongs to (the axis a topology change re-indexes)."""

    PARTICLE = "particle"
    FILM = "film"
    DROPLET = "droplet"


class Carry(Enum):
    """How a compaction carries a per-particle array (State.remapped); films and droplets are taken as they are."""

    TAKE = "take"        # the surviving particle's value (a merged seam particle keeps its own)
    SUM = "sum"          # merged particles add up (liquid volume)
    MIN = "min"          # the earliest of the merged (crack times)
    RESET = "reset"      # starts afresh at every topology change (per-frame data, the contact requests)


def _rows(per: Per, fill: float | bool = 0.0, carry: Carry = Carry.TAKE, width: int = 0,
          dtype: type = np.float64) -> dict[str, Any]:
    """Field metadata of a State array: its axis, the value new or reset rows get, the compaction rule, shape."""
    return {"per": per, "fill": fill, "carry": carry, "width": width, "dtype": dtype}


def _array(per: Per, fill: float | bool = 0.0, carry: Carry = Carry.TAKE, width: int = 0,
           dtype: type = np.float64) -> Any:
    """A State array field that may be left out (no rows yet: it is created full of `fill` when needed)."""
    shape = (0, width) if width else (0,)
    return field(default_factory=lambda: np.zeros(shape, dtype), metadata=_rows(per, fill, carry, width, dtype))


@dataclass
class State:
    """Evolving per-particle, per-film and per-droplet data, advanced by the integrator and the effects.

    Everything that changes over time lives here, so `copy` is a complete checkpoint and a topology change
    re-indexes it in one place (`remapped`, `appended`, by each field's Per/Carry metadata); effects keep
    only workspace and per-topology caches.
    """

    x: np.ndarray = field(metadata=_rows(Per.PARTICLE, width=3))              # (N,3) positions, m
    v: np.ndarray = field(metadata=_rows(Per.PARTICLE, width=3))              # (N,3) velocities, m/s
    # (N,) liquid volume carried by each particle, m^3
    water: np.ndarray = field(metadata=_rows(Per.PARTICLE, carry=Carry.SUM))
    thickness: np.ndarray = field(metadata=_rows(Per.PARTICLE))               # (N,) e_i, m (water / Voronoi area)
    air: np.ndarray = field(metadata=_rows(Per.PARTICLE, width=3))            # (N,3) transferred air-flow vector
    alive: np.ndarray = field(metadata=_rows(Per.PARTICLE, True, dtype=bool))   # (N,) compaction keeps the live
    film_state: np.ndarray = field(metadata=_rows(Per.FILM, int(FilmState.ATTACHED), dtype=np.uint8))  # (F,)
    # (F,) seconds since the film formed (Marangoni → Gibbs)
    film_age: np.ndarray = field(metadata=_rows(Per.FILM))
    film_volume0: np.ndarray = field(metadata=_rows(Per.FILM))  # (F,) enclosed volume at pinch-off (Boyle), 0: film
    time: float = 0.0              # simulated seconds
    # (F,) simulated time by which a BURSTING film must be gone, 0 while it has none (not bursting): set
    # when it starts to burst, from how long its crack can take; past it the simulator finishes the film
    film_burst_deadline: np.ndarray = _array(Per.FILM)
    # Filled once per frame by Simulation from core.geometry (effects read them, never recompute).
    area: np.ndarray = _array(Per.PARTICLE)                      # (N,) Meyer mixed Voronoi area, m^2
    normal: np.ndarray = _array(Per.PARTICLE, width=3)           # (N,3) unit area-weighted normals
    film_volume: np.ndarray = _array(Per.FILM)                   # (F,) current enclosed volume, m^3
    # The air's velocity at each particle (m/s, world frame, wind excluded): zeroed each frame, then written
    # by the air effects' `frame` (inflow, transfer, bubble pressure); air_drag drags the film toward it.
    air_velocity: np.ndarray = _array(Per.PARTICLE, carry=Carry.RESET, width=3)   # (N,3)
    # Crack front of the bursting effect: when each particle burns (inf: not ignited), and the front's arrival
    # times at live particles beside a crack (inf: none), so a compaction between frames loses no front.
    burst_ignite: np.ndarray = _array(Per.PARTICLE, np.inf, Carry.MIN)            # (N,) s
    burst_scheduled: np.ndarray = _array(Per.PARTICLE, np.inf, Carry.MIN)         # (N,) s
    # Set by the collisions effect in each substep (impact faster than λ_col), read by bursting each frame.
    burst_request: np.ndarray = _array(Per.PARTICLE, False, Carry.RESET, dtype=bool)   # (N,)
    # Positions at the collisions effect's last `frame` (its mean-velocity prediction), NaN: none yet.
    contact_x_frame: np.ndarray = _array(Per.PARTICLE, np.nan, Carry.RESET, width=3)   # (N,3) m
    drain_clock: float = 0.0       # s of film time the drainage effect has not drained yet
    contact_max: int = 1           # most contacts of one particle in the collisions' last substep (their bound)
    contact_frame_s: float = 0.0   # film time the last frame advanced (the collisions' velocity prediction)
    # Aerosol droplets made by bursting (paper sec. 6.1); free spheres, not film particles (core.droplets).
    droplet_x: np.ndarray = _array(Per.DROPLET, width=3)         # (D,3) m
    droplet_v: np.ndarray = _array(Per.DROPLET, width=3)         # (D,3) m/s
    droplet_r: np.ndarray = _array(Per.DROPLET)                  # (D,) radius, m
    droplet_mass: np.ndarray = _array(Per.DROPLET)               # (D,) kg
    droplet_age: np.ndarray = _array(Per.DROPLET)                # (D,) s

    def __post_init__(self) -> None:
        if self.film_burst_deadline.shape[0] == 0 and self.film_state.shape[0]:
            self.film_burst_deadline = np.zeros(self.film_state.shape[0])

    @property
    def n_particles(self) -> int:
        return int(self.x.shape[0])

    def copy(self) -> State:
        """An independent copy (every array copied), e.g. the plausibility guard's checkpoint."""
        return State(**{f.name: (value.copy() if isinstance(value := getattr(self, f.name), np.ndarray) else value)
                        for f in fields(self)})

    def all_finite(self) -> bool:
        """Every float array and scalar is finite, where an array's fill is inf or NaN apart from that sentinel
        (burst_ignite's inf: not ignited; contact_x_frame's NaN: no last frame)."""
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float) and not math.isfinite(value):
                return False
            if not (isinstance(value, np.ndarray) and value.dtype.kind == "f"):
                continue
            fill = float(f.metadata["fill"])
            ok = np.isfinite(value) | (np.isnan(value) if math.isnan(fill) else (value == fill))
            if not ok.all():
                return False
        return True

    def rows(self, name: str, n: int) -> np.ndarray:
        """The named array with n rows: itself, or (left out so far) a new one full of its fill value, stored."""
        value = getattr(self, name)
        if value.shape[0] != n:
            value = _filled(_meta(name), n)
            setattr(self, name, value)
        return value

    def ignite(self, indices: np.ndarray, time: float) -> None:
        """Start a crack at these particles at `time` (s): the bursting effect burns them and runs the front."""
        idx = np.asarray(indices, dtype=np.int64)
        times = self.rows("burst_ignite", self.n_particles)
        times[idx] = np.minimum(times[idx], time)

    def remapped(self, keep: np.ndarray, old_to_new: np.ndarray, films_kept: np.ndarray) -> State:
        """This State after a compaction, every array re-indexed here by its Carry rule: particles `keep` (old
        indices in new order), `old_to_new` every old particle's new index through merges (-1 dropped), films
        `films_kept`; droplets and scalars unchanged."""
        n, m = self.n_particles, int(keep.shape[0])
        sources = np.flatnonzero(old_to_new >= 0)

        def rows(name: str, meta: Mapping[str, Any], value: np.ndarray) -> np.ndarray:
            if meta["per"] is Per.FILM:
                return value[films_kept].copy() if value.shape[0] else _filled(meta, films_kept.shape[0])
            if value.shape[0] != n or meta["carry"] is Carry.RESET:
                return _filled(meta, m)
            if meta["carry"] is Carry.TAKE:
                return value[keep].copy()
            if meta["carry"] is Carry.SUM:
                return np.bincount(old_to_new[sources], weights=value[sources], minlength=m)
            out = _filled(meta, m)
            np.minimum.at(out, old_to_new[sources], value[sources])
            return out

        return self._rebuilt(rows)

    def appended(self, n_new: int, n_new_films: int, **new: np.ndarray) -> State:
        """This State with n_new particles and n_new_films films after the existing ones: `new` gives their rows
        by field name (e.g. x, water), every other array gets its fill value (a RESET array on every row)."""
        n, k = self.n_particles, int(self.film_state.shape[0])

        def rows(name: str, meta: Mapping[str, Any], value: np.ndarray) -> np.ndarray:
            count, added = (n, n_new) if meta["per"] is Per.PARTICLE else (k, n_new_films)
            keep_old = value.shape[0] == count and meta["carry"] is not Carry.RESET
            extra = np.asarray(new[name], dtype=meta["dtype"]) if name in new else _filled(meta, added)
            return np.concatenate([value if keep_old else _filled(meta, count), extra])

        return self._rebuilt(rows)

    def _rebuilt(self, rows: Callable[[str, Mapping[str, Any], np.ndarray], np.ndarray]) -> State:
        """A new State with each particle and film array given by rows(name, metadata, array); droplets copied,
        scalars kept."""
        values: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, np.ndarray):
                values[f.name] = value
            elif f.metadata["per"] is Per.DROPLET:
                values[f.name] = value.copy()
            else:
                values[f.name] = rows(f.name, f.metadata, value)
        return State(**values)


def _meta(name: str) -> Mapping[str, Any]:
    return next(f.metadata for f in fields(State) if f.name == name)


def _filled(meta: Mapping[str, Any], n: int) -> np.ndarray:
    """n rows of a State array full of its fill value."""
    shape = (n, meta["width"]) if meta["width"] else (n,)
    return np.full(shape, meta["fill"], dtype=meta["dtype"])


@dataclass
class Control:
    """Per-frame inputs: the two wand tips in the world frame and their velocities."""

    left: np.ndarray = field(default_factory=lambda: np.zeros(3))
    right: np.ndarray = field(default_factory=lambda: np.zeros(3))
    left_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    right_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    left_tracked: bool = True
    right_tracked: bool = True


@dataclass
class Relaxation:
    """Exact relaxation of film velocities toward the air, fixed for one frame (air drag, applied in the
    integration pass of every substep). The relative velocity r = v − target decays as r ← r·exp(−rate·h),
    then its normal part w = r·n as w ← w / (1 + quadratic_i·|w|·h), the exact step of dw/dt = −k w|w|."""

    target: np.ndarray             # (N,3) m/s, the air's velocity at each particle (wind included)
    normal: np.ndarray             # (N,3) unit normals of this frame
    quadratic: np.ndarray          # (N,) 1/m, k_i of the pressure drag (0: none)
    active: np.ndarray             # (N,) bool, particles the air drags (alive and free)
    rate: float = 0.0              # 1/s, linear drag
