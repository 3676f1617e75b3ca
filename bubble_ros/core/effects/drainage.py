"""Position-dependent draining (paper Eq. 14–15): each particle passes water to its most gravity-aligned neighbour.

Two laws (`DrainageLaw`):
- PAPER: Eq. 15, e_j += d_dir/Sticky per frame (0.02 s) in paper thickness units, mapped to nanometres
  (the same mapping as λ_thi in bursting): a thickness-independent drain rate d_dir·1 nm/(Sticky·0.02 s).
- LUBRICATION: the flux of a vertical film with immobile surfaces, q = ρ g_∥ e³/(3μ) per unit width
  (Mysels et al. 1959), whose solution from a uniform film is h(z, t) = √(μz/(ρgt)).
Water moves as volumes (state.water), so the total is conserved to rounding; the outgoing fraction is
1 − exp(−rate·h), never more than the particle holds. Receivers gather from the neighbours that chose
them. state.thickness is rescaled by water_new/water_old (area unchanged within the pass). Drainage is
slow (seconds), so it runs once per `interval` (default the 0.02 s frame) on the accumulated time.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np
from numba import njit, prange

from bubble_ros.core.effects.base import EffectBase
from bubble_ros.core.geometry import vertex_area_vectors
from bubble_ros.core.model import Control, Model, State
from bubble_ros.core.params import Physics, check_fields, effect_params, ranged

LIQUID_DENSITY = 1000.0
PAPER_THICKNESS_UNIT = 1e-9     # m per paper thickness unit
PAPER_FRAME = 0.02              # s, the paper's step in which Eq. 15 is applied once


class DrainageLaw(Enum):
    """Which drain rate moves the water."""

    PAPER = "paper"
    LUBRICATION = "lubrication"


@dataclass(frozen=True)
class Params:
    """Sticky (paper Eq. 15, [20, 30]), the law, viscosity μ (Pa·s, lubrication law), how often it runs (s)."""

    sticky: float = ranged(25.0, 1.0, 1000.0, "Sticky of paper Eq. 15 (Table 2: [20, 30])")
    law: DrainageLaw = ranged(DrainageLaw.PAPER, description="paper (Eq. 15) or lubrication (Mysels flux)")
    viscosity: float = ranged(1e-3, 1e-4, 10.0, "Lubrication law: liquid viscosity μ, Pa s")
    interval: float = ranged(PAPER_FRAME, 0.0, 1.0, "Drainage runs once per this much time, s")

    def __post_init__(self) -> None:
        check_fields(self, "drainage")


@njit(cache=True, parallel=True)
def choose_outflow(x, water, thickness, ring_ptr, ring_nbr, alive, g, law_lubrication, paper_rate, lub_coeff,
                   h, target, out):  # pragma: no cover - numba
    """Per vertex: target = most gravity-aligned live neighbour (Eq. 14, lowest index on ties, -1 if none), out = volume
    sent (a prange over vertices, each writing its own entries: the same bits on any thread count)."""
    gn = math.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
    for i in prange(x.shape[0]):
        target[i] = -1
        out[i] = 0.0
        if not alive[i] or water[i] <= 0.0 or thickness[i] <= 0.0:
            continue
        best = 0.0
        best_len = 1.0
        best_j = -1
        for k in range(ring_ptr[i], ring_ptr[i + 1]):
            j = ring_nbr[k]
            if not alive[j]:
                continue
            dx = x[j, 0] - x[i, 0]
            dy = x[j, 1] - x[i, 1]
            dz = x[j, 2] - x[i, 2]
            along = dx * g[0] + dy * g[1] + dz * g[2]
            if not along > 0.0:         # uphill or level: its d <= 0 never beats best >= 0
                continue
            length = math.sqrt(dx * dx + dy * dy + dz * dz)
            if length <= 0.0:
                continue
            d = along / (length * gn)
            if d > best:
                best = d
                best_len = length
                best_j = j
        if best_j < 0:
            continue
        target[i] = best_j
        e = thickness[i]
        if law_lubrication:
            rate = lub_coeff * best * e * e / best_len       # ρ g d e² / (3 μ l), 1/s
        else:
            rate = paper_rate * best / e                      # (d/Sticky)·unit/frame ÷ e, 1/s
        out[i] = water[i] * (1.0 - math.exp(-rate * h))


@njit(cache=True, parallel=True)
def gather_water(water, thickness, ring_ptr, ring_nbr, target, out, new_water, new_thickness,
                 received):  # pragma: no cover - numba
    """new_water_j = water_j − out_j + Σ_{i ∈ ring(j), target_i = j} out_i; thickness scaled by the same ratio;
    received_j: j was dry and got water. Returns how many did. new_water/new_thickness may be water/thickness
    themselves (entry j reads only its own old values); a prange, one write per particle."""
    count = 0
    for j in prange(water.shape[0]):
        w0 = water[j]
        w = w0 - out[j]
        for k in range(ring_ptr[j], ring_ptr[j + 1]):
            i = ring_nbr[k]
            if target[i] == j:
                w += out[i]
        new_water[j] = w
        if w0 > 0.0:
            new_thickness[j] = thickness[j] * (w / w0)
        else:
            new_thickness[j] = thickness[j]
        dry_filled = w0 <= 0.0 and w > 0.0
        received[j] = dry_filled
        if dry_filled:
            count += 1
    return count


class DrainageEffect(EffectBase):
    """Moves water downhill along the mesh each substep; adds no force."""

    name = "drainage"

    def __init__(self, params: Params, model: Model, physics: Physics | None = None) -> None:
        self.params = params
        self.g = np.array((physics or Physics()).g, dtype=np.float64)
        self.rebuild(model)

    def rebuild(self, model: Model) -> None:
        n = model.n_particles
        self._target = np.empty(n, dtype=np.int32)
        self._out = np.empty(n)
        self._received = np.empty(n, dtype=np.bool_)
        self._area_vec = np.empty((n, 3))
        self._area = np.empty(n)

    per_substep = False

    def frame(self, model: Model, state: State, control: Control, forces: np.ndarray, dt: float) -> None:
        """Drain the water of the time accumulated since the last pass once it reaches `interval` (in place)."""
        p = self.params
        state.drain_clock += dt          # film time not drained yet: state, so a checkpoint holds it
        if state.drain_clock < p.interval * (1.0 - 1e-9):
            return
        h, state.drain_clock = state.drain_clock, 0.0
        lub = p.law is DrainageLaw.LUBRICATION
        paper_rate = PAPER_THICKNESS_UNIT / (p.sticky * PAPER_FRAME)
        lub_coeff = LIQUID_DENSITY * float(np.linalg.norm(self.g)) / (3.0 * p.viscosity)
        choose_outflow(state.x, state.water, state.thickness, model.ring_ptr, model.ring_nbr, state.alive, self.g,
                       lub, paper_rate, lub_coeff, h, self._target, self._out)
        filled = gather_water(state.water, state.thickness, model.ring_ptr, model.ring_nbr, self._target, self._out,
                              state.water, state.thickness, self._received)           # in place
        if filled:       # a dry particle got water: thickness from its barycentric area
            vertex_area_vectors(state.x, model.triangles, model.vt_ptr, model.vt_tri, state.alive,
                                self._area_vec, self._area)
            ok = self._received & (self._area > 0.0)
            state.thickness[ok] = state.water[ok] / self._area[ok]


def build(params: Mapping[str, Any] | Params, model: Model, physics: Physics | None = None) -> DrainageEffect:
    """Build the drainage effect from scene parameters (see Params) and the shared physics (g)."""
    prm, physics = effect_params(Params, "drainage", params, physics)
    return DrainageEffect(prm, model, physics)
