"""Model (static topology and parameters), State (evolving per particle) and Control (per-frame inputs).

Split as MuJoCo's mjModel/mjData and Warp's Model/State/Control: effects read Model, read/write State,
read Control, and never keep their own copies of topology. A topology change (bursting, pinch-off,
a new film) builds a new Model and bumps `generation`.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
from enum import IntEnum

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


@dataclass
class State:
    """Evolving per-particle and per-film data, advanced by the integrator and the effects."""

    x: np.ndarray                  # (N,3) float64 positions, m
    v: np.ndarray                  # (N,3) float64 velocities, m/s
    water: np.ndarray              # (N,) float64 liquid volume carried by each particle, m^3
    thickness: np.ndarray          # (N,) float64 film thickness e_i, m (water / Voronoi area)
    air: np.ndarray                # (N,3) float64 air-flow vector per particle (transferred air)
    alive: np.ndarray              # (N,) bool
    film_state: np.ndarray         # (F,) uint8 FilmState values
    film_age: np.ndarray           # (F,) float64 seconds since the film formed (Marangoni → Gibbs)
    film_volume0: np.ndarray       # (F,) float64 enclosed volume at pinch-off (Boyle), 0 for films
    time: float = 0.0              # simulated seconds
    # (F,) float64 simulated time by which a BURSTING film must be gone, 0 while it has none (not bursting): set
    # when it starts to burst, from how long its crack can take; past it the simulator finishes the film
    film_burst_deadline: np.ndarray = field(default_factory=lambda: np.zeros(0))
    # Filled once per frame by Simulation from core.geometry (effects read them, never recompute).
    area: np.ndarray = field(default_factory=lambda: np.zeros(0))             # (N,) Meyer mixed Voronoi area, m^2
    normal: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))      # (N,3) unit area-weighted normals
    film_volume: np.ndarray = field(default_factory=lambda: np.zeros(0))      # (F,) current enclosed volume, m^3
    # The air's velocity at each particle (m/s, world frame, wind excluded): zeroed each frame, then written
    # by the air effects' `frame` (inflow, transfer, bubble pressure); air_drag drags the film toward it.
    air_velocity: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (N,3)
    # Aerosol droplets made by bursting (paper sec. 6.1); free spheres, not film particles.
    droplet_x: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))   # (D,3) m
    droplet_v: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))   # (D,3) m/s
    droplet_r: np.ndarray = field(default_factory=lambda: np.zeros(0))        # (D,) radius, m

    def __post_init__(self) -> None:
        if self.film_burst_deadline.shape[0] == 0 and self.film_state.shape[0]:
            self.film_burst_deadline = np.zeros(self.film_state.shape[0])

    def copy(self) -> State:
        """An independent copy (every array copied), e.g. the plausibility guard's checkpoint."""
        return State(**{f.name: (value.copy() if isinstance(value := getattr(self, f.name), np.ndarray) else value)
                        for f in fields(self)})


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
