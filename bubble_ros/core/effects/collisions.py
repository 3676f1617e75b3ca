"""Collisions (paper sec. 8): film/bubble self-collision, wand tips and the ground plane, by penalty forces.

Broad phase, once per frame (`frame`): each live particle's motion over the frame is predicted as linear,
x̂_i(s) = x_i + u_i·s for s in [0, T] (T = the frame; u_i = its mean velocity over the last frame, which
averages out the film's fast oscillations, or v_i for a kinematic particle or without a last frame), and the
pairs of non-neighbours whose predicted paths come within reach = contact distance + skin are listed (a
Verlet list over swept paths, per particle, sorted by j). Particles that move together (the film riding the
stroke) stay out of each other's list however fast they go, so the list is as short as a static one. A
uniform-grid spatial hash (Teschner et al. 2003) of the mid-frame positions, filled by a serial counting
sort, finds the pairs: each sorted particle gathers its own partners from the half shell of cells above it
(its mesh neighbours masked out, a bucket skipped when its box is out of reach, the 14 buckets looked up once
per cell) into its own row, in parallel over particles from PARALLEL_MIN on; the rows are then read in order.
No tree, no scattered writes, bitwise deterministic for any thread count.

Narrow phase, every substep (`apply`): one pass over the particles measures the deviations e_i = x_i − x̂_i
from the prediction and does the obstacle contacts. An unlisted pair came no closer than reach along the
prediction, so it can touch only if |e_i − e_j| > skin; when the deviations' spread (bounding-box diagonal,
then the diameter about its centre) could exceed the skin the list is rebuilt on the spot, so no contact is
ever missed (the pass can split the particles among the threads, SCAN_PARALLEL_MIN; its min/max reductions
are exact, so any thread count decides alike). The listed pairs closer than the contact distance push (each
particle gathers its own). The penalty acts along the contact normal only, with normal damping, so colliding
particles slip tangentially (as the paper's collision forces). An approach speed above λ_col (m/s; the
paper's 1.5–2.0) sets `state.burst_request[i]`, which the bursting effect reads each frame. Wand tips collide
only with bubbles (an attached film hangs from them). Without a `frame` call (standalone use) the first apply
builds a static list (T = 0: a plain Verlet list).
"""
from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numba import njit, prange

from bubble_ros.core.effects.base import EffectBase
from bubble_ros.core.model import Control, FilmState, Model, State
from bubble_ros.core.params import Physics, check_fields, effect_params, ranged

P1, P2, P3 = 73856093, 19349663, 83492791
SKIN_FRACTION = 2.0      # skin (allowed spread of deviations from the prediction) / contact distance
SWEEP_CAP = 2.0          # a particle's predicted half-sweep is capped at SWEEP_CAP × reach (a teleport stays cheap)
SPEED_LIMIT = 100.0      # m/s: a faster particle (no film moves so) is predicted to stay put
BUBBLE = np.uint8(FilmState.BUBBLE)
SLACK = 1.0 + 1e-9       # relative slack of the broad-phase rejections (rounding never drops a pair)
CELL_LIMIT = 2.0 ** 30   # grid coordinates are clamped here (absurd positions hash, never overflow int32)
HALF_SHELL = 14          # a cell and the 13 of its 26 neighbours above it: each unordered pair of cells once
BLOCK = 32               # sorted particles the candidate search filters per branch-free block
CHUNKS_PER_THREAD = 4    # the candidate search's ranges of sorted particles per thread (scratch, not results)
ROW_WIDTH = 8            # partners a particle's row holds at first (grown when one overflows)
PARALLEL_MIN = 4096      # fewer particles: the candidate search runs serially (a thread team costs more)
SCAN_PARALLEL_MIN = 1 << 62  # the same for the per-substep scan: off (its fork-join every substep costs a
                             # scheduler slice whenever another process holds a core; 4096 turns it on)


@dataclass(frozen=True)
class Params:
    """Contact distance (fraction of the mean rest length), penalty ω (rad/s), damping ratio, λ_col (m/s), obstacles
    (the ground plane at physics.floor_z)."""

    contact_fraction: float = ranged(0.5, 0.05, 1.0, "Contact distance as a fraction of the mean rest length")
    contact_omega: float = ranged(300.0, 1.0, 1e5, "Penalty angular frequency ω, rad/s")
    damping_ratio: float = ranged(0.5, 0.0, 2.0, "Damping ratio of the contact normal")
    lambda_col: float = ranged(1.75, 0.01, 50.0, "λ_col: an approach faster than this bursts, m/s "
                                                 "(Table 2: [1.5, 2])")
    self_collision: bool = ranged(True, description="Film/bubble self-collision on")
    wand_radius: float = ranged(0.02, 0.0, 0.5, "Radius of the wand-tip spheres (touch bubbles only), m")
    ground: bool = ranged(True, description="The ground plane at physics.floor_z pushes back")

    def __post_init__(self) -> None:
        check_fields(self, "collisions")


@njit(cache=True)
def frame_velocity(x, x_prev, v, inv_mass, dt_prev, out):
    """The velocity to predict with: a free particle's mean velocity over the last frame (x − x_prev)/dt_prev,
    which averages out the film's fast oscillations (the instantaneous v overshoots them); a kinematic
    particle's own v (set for this frame); v where the mean is not finite."""
    for i in range(x.shape[0]):
        for k in range(3):
            out[i, k] = v[i, k]
        if inv_mass[i] > 0.0:
            u0 = (x[i, 0] - x_prev[i, 0]) / dt_prev
            u1 = (x[i, 1] - x_prev[i, 1]) / dt_prev
            u2 = (x[i, 2] - x_prev[i, 2]) / dt_prev
            if math.isfinite(u0) and math.isfinite(u1) and math.isfinite(u2):
                out[i, 0] = u0
                out[i, 1] = u1
                out[i, 2] = u2


@njit(cache=True, inline="always")
def _predicted_velocity(v, i, k, speed_limit):
    """Component k of the velocity particle i is extrapolated with: 0 unless all of v[i] is finite and within
    ±speed_limit (a teleport is not extrapolated, and cannot drag the reference velocity with it)."""
    for c in range(3):
        if not abs(v[i, c]) <= speed_limit:
            return 0.0
    return v[i, k]


@njit(cache=True)
def predict(x, v, alive, window, sweep_cap, speed_limit, x_build, v_build, rho, listed):
    """Record the linear prediction x_build + v_build·s (from the velocities v, which may be v_build itself) of
    every live finite particle (listed), its half-sweep rho = |v_build − w|·window/2 about the mid-range
    velocity w (capped at sweep_cap: a fast particle stays cheap), and return the largest.

    A pair's paths then come within reach only if their mid-window positions are within reach plus both
    half-sweeps; reach plus twice the largest is the grid's cell size."""
    n = x.shape[0]
    lo0 = lo1 = lo2 = np.inf
    hi0 = hi1 = hi2 = -np.inf
    for i in range(n):
        ok = alive[i] and math.isfinite(x[i, 0]) and math.isfinite(x[i, 1]) and math.isfinite(x[i, 2])
        listed[i] = ok
        u0 = _predicted_velocity(v, i, 0, speed_limit)
        u1 = _predicted_velocity(v, i, 1, speed_limit)
        u2 = _predicted_velocity(v, i, 2, speed_limit)
        lo0 = min(lo0, u0 if ok else np.inf)
        lo1 = min(lo1, u1 if ok else np.inf)
        lo2 = min(lo2, u2 if ok else np.inf)
        hi0 = max(hi0, u0 if ok else -np.inf)
        hi1 = max(hi1, u1 if ok else -np.inf)
        hi2 = max(hi2, u2 if ok else -np.inf)
    w0 = w1 = w2 = 0.0
    if lo0 <= hi0:
        w0 = 0.5 * (lo0 + hi0)
        w1 = 0.5 * (lo1 + hi1)
        w2 = 0.5 * (lo2 + hi2)
    rho_max = 0.0
    for i in range(n):
        dx = _predicted_velocity(v, i, 0, speed_limit) - w0
        dy = _predicted_velocity(v, i, 1, speed_limit) - w1
        dz = _predicted_velocity(v, i, 2, speed_limit) - w2
        for k in range(3):
            x_build[i, k] = x[i, k]
        r = 0.5 * window * math.sqrt(dx * dx + dy * dy + dz * dz)
        if not listed[i]:
            r = 0.0
            dx = dy = dz = 0.0
        scale = 1.0
        if r > sweep_cap:
            scale = sweep_cap / r
            r = sweep_cap
        v_build[i, 0] = w0 + scale * dx
        v_build[i, 1] = w1 + scale * dy
        v_build[i, 2] = w2 + scale * dz
        rho[i] = r
        rho_max = max(rho_max, r)
    return rho_max


@njit(cache=True, inline="always")
def _cell(p, cell):
    """Grid coordinate of one coordinate value (clamped: a far-away particle still gets a cell)."""
    return int(math.floor(min(max(p / cell, -CELL_LIMIT), CELL_LIMIT)))


@njit(cache=True, inline="always")
def _bucket(cx, cy, cz, table_size):
    """Hash bucket of grid cell (cx, cy, cz)."""
    return ((cx * P1) ^ (cy * P2) ^ (cz * P3)) & (table_size - 1)


@njit(cache=True)
def build_hash(x_build, v_build, rho, listed, half_window, cell, table_size, bucket, cells, bucket_start,
               bucket_cell, bucket_mixed, bucket_box, s_idx, s_pos, s_mid, s_cell):
    """Counting sort of the listed particles into hash buckets of the grid cell of their mid-window position
    (serial, stable, deterministic); the sorted copies s_* make each bucket one contiguous run (s_mid:
    mid-window position and half-sweep), s_pos[i] is particle i's place in them (-1: not listed);
    bucket_cell/bucket_mixed: a bucket's cell, or that it holds several; bucket_box: the bounding box of its
    mid-window positions (lo, hi) and its largest half-sweep. Returns M, the number sorted."""
    n = x_build.shape[0]
    for i in range(n):
        s_pos[i] = -1
        bucket[i] = -1
        if listed[i]:
            for k in range(3):
                cells[i, k] = _cell(x_build[i, k] + half_window * v_build[i, k], cell)
            bucket[i] = _bucket(cells[i, 0], cells[i, 1], cells[i, 2], table_size)
    bucket_start[:] = 0
    for i in range(n):
        if bucket[i] >= 0:
            bucket_start[bucket[i] + 1] += 1
    for b in range(table_size):
        bucket_start[b + 1] += bucket_start[b]
    fill = bucket_start[:-1].copy()
    for i in range(n):
        b = bucket[i]
        if b >= 0:
            a = fill[b]
            fill[b] += 1
            s_idx[a] = i
            s_pos[i] = a
            s_mid[a, 3] = rho[i]
            for k in range(3):                   # (the mid-window position again: not stored per particle)
                s_mid[a, k] = x_build[i, k] + half_window * v_build[i, k]
                s_cell[a, k] = cells[i, k]
    for b in range(table_size):                  # per bucket, over its run: its cell(s), box and sweep
        a0 = bucket_start[b]
        a1 = bucket_start[b + 1]
        if a1 == a0:
            continue
        mixed = False
        for k in range(3):
            bucket_cell[b, k] = s_cell[a0, k]
            bucket_box[b, k] = s_mid[a0, k]
            bucket_box[b, k + 3] = s_mid[a0, k]
        bucket_box[b, 6] = s_mid[a0, 3]
        for a in range(a0 + 1, a1):
            for k in range(3):
                bucket_box[b, k] = min(bucket_box[b, k], s_mid[a, k])
                bucket_box[b, k + 3] = max(bucket_box[b, k + 3], s_mid[a, k])
                mixed = mixed or s_cell[a, k] != s_cell[a0, k]
            bucket_box[b, 6] = max(bucket_box[b, 6], s_mid[a, 3])
        bucket_mixed[b] = mixed
    return bucket_start[table_size]


@njit(cache=True, inline="always")
def _paths_close(x_build, v_build, i, j, window, reach):
    """Whether the predicted paths of particles i and j come within reach over [0, window]."""
    rx = x_build[i, 0] - x_build[j, 0]
    ry = x_build[i, 1] - x_build[j, 1]
    rz = x_build[i, 2] - x_build[j, 2]
    ux = v_build[i, 0] - v_build[j, 0]
    uy = v_build[i, 1] - v_build[j, 1]
    uz = v_build[i, 2] - v_build[j, 2]
    if rx * rx + ry * ry + rz * rz < reach * reach:          # already within reach at the start
        return True
    uu = ux * ux + uy * uy + uz * uz
    t = 0.0
    if uu > 0.0:
        t = min(max(-(rx * ux + ry * uy + rz * uz) / uu, 0.0), window)
    dx = rx + t * ux
    dy = ry + t * uy
    dz = rz + t * uz
    return dx * dx + dy * dy + dz * dz < reach * reach


@njit(cache=True, inline="always")
def _shell_ranges(c0, c1, c2, bucket_start, bucket_cell, bucket_mixed, bucket_box, table_size, ranges, boxes):
    """For the cell (c0, c1, c2): per half-shell offset q (0 = the cell itself, then the 13 above) the sorted
    range of its bucket, whether the bucket is mixed (an unmixed bucket of another cell: empty range) and its
    box and largest half-sweep."""
    for q in range(HALF_SHELL):
        cx = c0 + (q + 13) // 9 - 1
        cy = c1 + ((q + 13) // 3) % 3 - 1
        cz = c2 + (q + 13) % 3 - 1
        bk = _bucket(cx, cy, cz, table_size)
        b0 = bucket_start[bk]
        end = bucket_start[bk + 1]
        mixed = False
        if end > b0:                                 # (an empty bucket's other arrays are not read)
            mixed = bucket_mixed[bk]
            if not mixed and (bucket_cell[bk, 0] != cx or bucket_cell[bk, 1] != cy or bucket_cell[bk, 2] != cz):
                end = b0
            else:
                for k in range(7):
                    boxes[q, k] = bucket_box[bk, k]
        ranges[q, 0] = b0
        ranges[q, 1] = end
        ranges[q, 2] = 1 if mixed else 0


@njit(cache=True)
def candidate_rows(a0, a1, s_idx, s_pos, x_build, v_build, s_mid, s_cell, bucket_start, bucket_cell, bucket_mixed,
                   bucket_box, table_size, window, reach, ring_ptr, ring_nbr, found, n_found):
    """Per sorted particle a in a0..a1-1 (a row each, no shared writes: any split of the particles among
    threads gives the same rows): its partners b > a in its own cell and all in the 13 cells above whose
    predicted paths come within reach, not mesh neighbours, as particle indices in found[a, :] (n_found[a] of
    them; more than the row holds are counted, not stored). A bucket whose box is farther than its farthest
    possible partner (by its largest half-sweep) is skipped; the mid-window distance filter runs branch-free
    over blocks of a bucket."""
    width = found.shape[1]
    mark = np.full(s_pos.shape[0], -1, dtype=np.int64)    # mark[b] == a: b is a mesh neighbour of a
    buf = np.empty(BLOCK, dtype=np.int64)
    ranges = np.empty((HALF_SHELL, 3), dtype=np.int64)
    boxes = np.empty((HALF_SHELL, 7))
    pc0 = pc1 = pc2 = 0
    have = False
    for a in range(a0, a1):
        i = s_idx[a]
        for r in range(ring_ptr[i], ring_ptr[i + 1]):
            sp = s_pos[ring_nbr[r]]
            if sp >= 0:
                mark[sp] = a
        c0 = s_cell[a, 0]
        c1 = s_cell[a, 1]
        c2 = s_cell[a, 2]
        if not (have and c0 == pc0 and c1 == pc1 and c2 == pc2):        # sorted: a cell's particles in a run
            _shell_ranges(c0, c1, c2, bucket_start, bucket_cell, bucket_mixed, bucket_box, table_size, ranges,
                          boxes)
            pc0, pc1, pc2 = c0, c1, c2
            have = True
        p0 = s_mid[a, 0]
        p1 = s_mid[a, 1]
        p2 = s_mid[a, 2]
        ra = reach + s_mid[a, 3]
        count = 0
        for q in range(HALF_SHELL):
            b0 = a + 1 if q == 0 else ranges[q, 0]
            end = ranges[q, 1]
            if b0 >= end:
                continue
            gx = max(boxes[q, 0] - p0, p0 - boxes[q, 3], 0.0)         # (a lower bound on every mx below)
            gy = max(boxes[q, 1] - p1, p1 - boxes[q, 4], 0.0)
            gz = max(boxes[q, 2] - p2, p2 - boxes[q, 5], 0.0)
            if gx * gx + gy * gy + gz * gz >= ((ra + boxes[q, 6]) * SLACK) ** 2:
                continue
            ox = (q + 13) // 9 - 1
            oy = ((q + 13) // 3) % 3 - 1
            oz = (q + 13) % 3 - 1
            mixed = ranges[q, 2] != 0
            while b0 < end:
                stop = min(end, b0 + BLOCK)
                k = 0
                for b in range(b0, stop):             # cheap reject: mid-window distance beyond reach + sweeps
                    ub = np.uint64(b)                     # (unsigned: no wrap-around checks on the indices)
                    mx = p0 - s_mid[ub, 0]
                    my = p1 - s_mid[ub, 1]
                    mz = p2 - s_mid[ub, 2]
                    bound = (ra + s_mid[ub, 3]) * SLACK
                    buf[np.uint64(k)] = b
                    k += (mx * mx + my * my + mz * mz < bound * bound) & (mark[ub] != a)
                b0 = stop
                for t in range(k):
                    b = buf[t]
                    if mixed and (s_cell[b, 0] != c0 + ox or s_cell[b, 1] != c1 + oy or
                                  s_cell[b, 2] != c2 + oz):
                        continue
                    j = s_idx[b]
                    if not _paths_close(x_build, v_build, i, j, window, reach):
                        continue
                    if count < width:
                        found[a, count] = j
                    count += 1
        n_found[a] = count


@njit(cache=True, parallel=True)
def candidate_rows_parallel(m, n_chunks, s_idx, s_pos, x_build, v_build, s_mid, s_cell, bucket_start, bucket_cell,
                            bucket_mixed, bucket_box, table_size, window, reach, ring_ptr, ring_nbr, found, n_found):
    """candidate_rows over the m sorted particles in n_chunks ranges, in parallel."""
    for ch in prange(n_chunks):
        candidate_rows(ch * m // n_chunks, (ch + 1) * m // n_chunks, s_idx, s_pos, x_build, v_build, s_mid, s_cell,
                       bucket_start, bucket_cell, bucket_mixed, bucket_box, table_size, window, reach, ring_ptr,
                       ring_nbr, found, n_found)


@njit(cache=True)
def rows_to_pairs(m, s_idx, found, n_found, pair_i, pair_j):
    """The rows of candidate_rows as pairs (i, j), in sorted order. Returns their number; -1 when a row
    overflowed, -2 - number when pair_i/pair_j are too small (the caller grows them and calls again)."""
    total = 0
    for a in range(m):
        if n_found[a] > found.shape[1]:
            return -1
        total += n_found[a]
    if total > pair_i.shape[0]:
        return -2 - total
    p = 0
    for a in range(m):
        for c in range(n_found[a]):
            pair_i[p] = s_idx[a]
            pair_j[p] = found[a, c]
            p += 1
    return total


@njit(cache=True)
def pairs_to_lists(pair_i, pair_j, n_pairs, degree, active, seg, cand):
    """Both directions of every pair as per-particle lists sorted by j (so the force sum order is canonical):
    the particles with any (active, ascending), their segments seg[a]..seg[a + 1] of cand. Returns the count."""
    degree[:] = 0
    for p in range(n_pairs):
        degree[pair_i[p]] += 1
        degree[pair_j[p]] += 1
    n_active = 0
    seg[0] = 0
    for i in range(degree.shape[0]):
        if degree[i]:
            active[n_active] = i
            seg[n_active + 1] = seg[n_active] + degree[i]
            degree[i] = seg[n_active]            # now the fill position of i
            n_active += 1
    for p in range(n_pairs):
        i = pair_i[p]
        j = pair_j[p]
        cand[degree[i]] = j
        degree[i] += 1
        cand[degree[j]] = i
        degree[j] += 1
    for a in range(n_active):
        for q in range(seg[a] + 1, seg[a + 1]):
            j = cand[q]
            r = q - 1
            while r >= seg[a] and cand[r] > j:
                cand[r + 1] = cand[r]
                r -= 1
            cand[r + 1] = j
    return n_active


@njit(cache=True, inline="always")
def _tip_push(x, v, mass, i, c, cv, r, omega_sq, damping, forces, impact):
    """Penalty of the wand sphere (centre c, velocity cv, radius r) on particle i, normal only."""
    dx = x[i, 0] - c[0]
    dy = x[i, 1] - c[1]
    dz = x[i, 2] - c[2]
    d2 = dx * dx + dy * dy + dz * dz
    if not d2 < r * r or d2 == 0.0:
        return
    d = math.sqrt(d2)
    ux = dx / d
    uy = dy / d
    uz = dz / d
    vn = (v[i, 0] - cv[0]) * ux + (v[i, 1] - cv[1]) * uy + (v[i, 2] - cv[2]) * uz
    push = mass[i] * (omega_sq * (r - d) - damping * vn)
    forces[i, 0] += push * ux
    forces[i, 1] += push * uy
    forces[i, 2] += push * uz
    if -vn > impact[i]:
        impact[i] = -vn


@njit(cache=True)
def _scan_range(start, end, x, v, mass, inv_mass, alive, x_build, v_build, listed, s, check, film_of_vertex,
                film_state, bubble, tips, left, left_v, left_r, right, right_v, right_r, ground_on, ground_z, omega_sq,
                damping, lambda_col, forces, impact, burst, part, ch):
    """substep_scan over particles start..end-1; part[ch] = the deviations' lo, hi and the stale count."""
    lo0 = lo1 = lo2 = np.inf
    hi0 = hi1 = hi2 = -np.inf
    stale = 0
    for k in range(end - start):
        i = np.uint64(start + k)                     # (unsigned: no wrap-around checks on every index)
        impact[i] = 0.0
        burst[i] = False
        if not alive[i]:
            continue
        if check:
            if listed[i]:
                e0 = x[i, 0] - x_build[i, 0] - s * v_build[i, 0]
                e1 = x[i, 1] - x_build[i, 1] - s * v_build[i, 1]
                e2 = x[i, 2] - x_build[i, 2] - s * v_build[i, 2]
                lo0 = min(lo0, e0)                       # (a NaN component is ignored: min(lo, nan) = lo)
                hi0 = max(hi0, e0)
                lo1 = min(lo1, e1)
                hi1 = max(hi1, e1)
                lo2 = min(lo2, e2)
                hi2 = max(hi2, e2)
            elif math.isfinite(x[i, 0]) and math.isfinite(x[i, 1]) and math.isfinite(x[i, 2]):
                stale += 1
        if not inv_mass[i] > 0.0:
            continue
        if tips and film_state[film_of_vertex[i]] == bubble:
            if left_r > 0.0:
                _tip_push(x, v, mass, i, left, left_v, left_r, omega_sq, damping, forces, impact)
            if right_r > 0.0:
                _tip_push(x, v, mass, i, right, right_v, right_r, omega_sq, damping, forces, impact)
        if ground_on and x[i, 2] < ground_z:
            vn = v[i, 2]
            forces[i, 2] += mass[i] * (omega_sq * (ground_z - x[i, 2]) - damping * vn)
            if -vn > impact[i]:
                impact[i] = -vn
        if impact[i] > 0.0:
            burst[i] = impact[i] > lambda_col
    part[ch, 0] = lo0
    part[ch, 1] = lo1
    part[ch, 2] = lo2
    part[ch, 3] = hi0
    part[ch, 4] = hi1
    part[ch, 5] = hi2
    part[ch, 6] = stale


@njit(cache=True)
def _tips_touch(film_state, bubble, left_r, right_r):
    """Whether the wand spheres touch anything: some radius > 0 and some film a bubble."""
    tips = False
    if left_r > 0.0 or right_r > 0.0:
        for k in range(film_state.shape[0]):
            tips = tips or film_state[k] == bubble
    return tips


@njit(cache=True)
def _scan_result(part, check, box):
    """Combine the ranges' deviation boxes (min/max: exact in any order) into box; the spread substep_scan
    returns."""
    for k in range(6):
        box[k] = part[0, k]
    stale = part[0, 6]
    for ch in range(1, part.shape[0]):
        for k in range(3):
            box[k] = min(box[k], part[ch, k])
            box[k + 3] = max(box[k + 3], part[ch, k + 3])
        stale += part[ch, 6]
    if stale:
        return np.inf
    if not check or box[0] > box[3]:
        return 0.0
    return (box[3] - box[0]) ** 2 + (box[4] - box[1]) ** 2 + (box[5] - box[2]) ** 2


@njit(cache=True)
def substep_scan(n_chunks, x, v, mass, inv_mass, alive, x_build, v_build, listed, s, check, film_of_vertex,
                 film_state, bubble, left, left_v, left_r, right, right_v, right_r, ground_on, ground_z, omega_sq,
                 damping, lambda_col, forces, impact, burst, box):
    """One pass per substep: resets impact and burst requests, adds the obstacle contacts (wand spheres of
    radius > 0 touch bubbles only, the ground plane z = ground_z everything free), and with check returns the
    squared diagonal of the bounding box (out: box = lo, hi) of the deviations x − (x_build + v_build·s); inf
    when a live particle is missing from the list. Over n_chunks ranges of particles, one after the other
    (substep_scan_parallel: at once; the same results for any split)."""
    tips = _tips_touch(film_state, bubble, left_r, right_r)
    n = x.shape[0]
    n_chunks = max(1, min(n_chunks, n))
    part = np.empty((n_chunks, 7))
    for ch in range(n_chunks):
        _scan_range(ch * n // n_chunks, (ch + 1) * n // n_chunks, x, v, mass, inv_mass, alive, x_build, v_build,
                    listed, s, check, film_of_vertex, film_state, bubble, tips, left, left_v, left_r, right, right_v,
                    right_r, ground_on, ground_z, omega_sq, damping, lambda_col, forces, impact, burst, part, ch)
    return _scan_result(part, check, box)


@njit(cache=True, parallel=True)
def substep_scan_parallel(n_chunks, x, v, mass, inv_mass, alive, x_build, v_build, listed, s, check, film_of_vertex,
                          film_state, bubble, left, left_v, left_r, right, right_v, right_r, ground_on, ground_z,
                          omega_sq, damping, lambda_col, forces, impact, burst, box):
    """substep_scan with its n_chunks ranges in parallel."""
    tips = _tips_touch(film_state, bubble, left_r, right_r)
    n = x.shape[0]
    n_chunks = max(1, min(n_chunks, n))
    part = np.empty((n_chunks, 7))
    for ch in prange(n_chunks):
        _scan_range(ch * n // n_chunks, (ch + 1) * n // n_chunks, x, v, mass, inv_mass, alive, x_build, v_build,
                    listed, s, check, film_of_vertex, film_state, bubble, tips, left, left_v, left_r, right, right_v,
                    right_r, ground_on, ground_z, omega_sq, damping, lambda_col, forces, impact, burst, part, ch)
    return _scan_result(part, check, box)


@njit(cache=True)
def deviation_diameter_sq(x, alive, x_build, v_build, listed, s, box):
    """(2·max_i |e_i − c|)² with c the centre of the deviations' bounding box: a bound on every |e_i − e_j|
    tighter than the box diagonal, for when that diagonal alone exceeds the skin."""
    c0 = 0.5 * (box[0] + box[3])
    c1 = 0.5 * (box[1] + box[4])
    c2 = 0.5 * (box[2] + box[5])
    worst = 0.0
    for i in range(x.shape[0]):
        if alive[i] and listed[i]:
            e0 = x[i, 0] - x_build[i, 0] - s * v_build[i, 0] - c0
            e1 = x[i, 1] - x_build[i, 1] - s * v_build[i, 1] - c1
            e2 = x[i, 2] - x_build[i, 2] - s * v_build[i, 2] - c2
            worst = max(worst, e0 * e0 + e1 * e1 + e2 * e2)
    return 4.0 * worst


@njit(cache=True)
def self_contacts(x, v, mass, alive, active, n_active, seg, cand, d_contact, omega_sq, damping, lambda_col,
                  forces, impact, burst):
    """Per active particle: penalty + normal damping from every live candidate closer than d_contact (gather),
    raising its impact and burst request (reset by substep_scan); returns the most contacts of one particle."""
    most = 0
    for a in range(n_active):
        i = active[a]
        if not alive[i]:
            continue
        fx = 0.0
        fy = 0.0
        fz = 0.0
        contacts = 0
        for q in range(seg[a], seg[a + 1]):
            j = cand[q]
            if not alive[j]:
                continue
            dx = x[i, 0] - x[j, 0]
            dy = x[i, 1] - x[j, 1]
            dz = x[i, 2] - x[j, 2]
            d2 = dx * dx + dy * dy + dz * dz
            if not d2 < d_contact * d_contact or d2 == 0.0:      # (a non-finite position never pushes)
                continue
            msum = mass[i] + mass[j]
            if msum <= 0.0:
                continue
            d = math.sqrt(d2)
            ux = dx / d
            uy = dy / d
            uz = dz / d
            mu = 2.0 * mass[i] * mass[j] / msum
            vn = (v[i, 0] - v[j, 0]) * ux + (v[i, 1] - v[j, 1]) * uy + (v[i, 2] - v[j, 2]) * uz
            push = mu * (omega_sq * (d_contact - d) - damping * vn)
            fx += push * ux
            fy += push * uy
            fz += push * uz
            contacts += 1
            if -vn > impact[i]:
                impact[i] = -vn
        if contacts:
            forces[i, 0] += fx
            forces[i, 1] += fy
            forces[i, 2] += fz
            burst[i] = impact[i] > lambda_col
        most = max(most, contacts)
    return most


class CollisionsEffect(EffectBase):
    """Penalty contacts; `impact` (m/s, workspace) and state.burst_request (impact > λ_col) per particle after
    each apply. The candidate list is a cache rebuilt by every `frame`; what carries over frames is state."""

    name = "collisions"

    def __init__(self, params: Params, model: Model, physics: Physics | None = None) -> None:
        self.params = params
        self.ground_z = (physics or Physics()).floor_z
        self.list_builds = 0
        self.rebuild(model)

    # workspace only `_build` reads, rebuilt by every build: a deep copy (the simulator's guard checkpoint,
    # every frame) shares it instead of copying ~1 MB per frame
    _SCRATCH = frozenset({"_bucket_start", "_bucket_cell", "_bucket_mixed", "_bucket_box", "_bucket", "_cells",
                          "_s_idx", "_s_pos", "_s_mid", "_s_cell", "_rho", "_found", "_n_found",
                          "_pair_i", "_pair_j", "_degree"})

    def __deepcopy__(self, memo: dict[int, Any]) -> CollisionsEffect:
        twin = object.__new__(type(self))
        memo[id(self)] = twin
        for key, value in self.__dict__.items():
            twin.__dict__[key] = value if key in self._SCRATCH else copy.deepcopy(value, memo)
        return twin

    def rebuild(self, model: Model) -> None:
        """Size the workspace for the model's particles; the candidate list is rebuilt at the next use."""
        n = model.n_particles
        mean_rest = float(model.rest_length.mean()) if model.rest_length.size else 0.01
        self.contact_distance = self.params.contact_fraction * mean_rest
        self.skin = SKIN_FRACTION * self.contact_distance    # allowed spread of deviations from the prediction
        # a cell holds >= 2 particles of a film (its size is >= 1.5 rest lengths): n buckets, half full at most
        self._table = 1 << max(4, int(math.ceil(math.log2(max(n, 2)))))
        self._bucket_start = np.zeros(self._table + 1, dtype=np.int32)
        self._bucket_cell = np.zeros((self._table, 3), dtype=np.int32)     # a bucket's cell, or several
        self._bucket_mixed = np.zeros(self._table, dtype=bool)
        self._bucket_box = np.zeros((self._table, 7))        # a bucket's box of mid-window positions, sweep
        self._bucket = np.zeros(n, dtype=np.int64)           # per particle: its bucket and grid cell
        self._cells = np.zeros((n, 3), dtype=np.int32)
        self._s_idx = np.zeros(n, dtype=np.int64)            # the listed particles in hash order (and back)
        self._s_pos = np.zeros(n, dtype=np.int64)
        self._s_mid = np.zeros((n, 4))                       # in hash order: mid-window position, half-sweep
        self._rho = np.zeros(n)
        self._s_cell = np.zeros((n, 3), dtype=np.int32)
        self._found = np.zeros((n, ROW_WIDTH), dtype=np.int64)   # per sorted particle: its partners (rows)
        self._n_found = np.zeros(n, dtype=np.int64)
        self._pair_i = np.zeros(max(n // 4, 16), dtype=np.int64)
        self._pair_j = np.zeros_like(self._pair_i)
        self._n_pairs = 0
        self._degree = np.zeros(n, dtype=np.int64)
        self._active = np.zeros(n, dtype=np.int64)           # particles with candidates, their segments of cand
        self._seg = np.zeros(n + 1, dtype=np.int64)
        self._cand = np.zeros(2 * self._pair_i.shape[0], dtype=np.int64)
        self._n_active = 0
        self._x_build = np.zeros((n, 3))
        self._v_build = np.zeros((n, 3))
        self._listed = np.zeros(n, dtype=bool)
        self._box = np.zeros(6)
        self.impact = np.zeros(n)                   # the last substep's approach speeds, m/s (reset every substep)
        self._built = False          # no list yet: the first apply builds one (standalone use needs no frame)
        self._window = 0.0           # prediction window of the list (film seconds)
        self._since_build = 0.0      # film time the substeps advanced since the list was built
        self._frame_dt = 0.0         # the frame length given to `frame` (0 without one: a static prediction)
        self._since_frame = 0.0      # film time since this frame's `frame` (within the frame; state keeps the last)

    @property
    def candidates(self) -> int:
        """Unordered pairs in the current candidate list."""
        return self._n_pairs if self._built else 0

    def frame(self, model: Model, state: State, control: Control, forces: np.ndarray, dt: float) -> None:
        """Once per frame, before the substeps: build the candidate list over the frame's predicted motion
        (`forces`, the frame-constant forces, are not touched)."""
        frame_dt = float(dt)
        last_dt = state.contact_frame_s
        self._frame_dt = frame_dt if math.isfinite(frame_dt) and frame_dt > 0.0 else 0.0
        self._since_frame = 0.0
        if not (self.params.self_collision and self.contact_distance > 0.0):
            return
        x_frame = state.rows("contact_x_frame", model.n_particles)     # NaN: no last frame since the topology
        if last_dt > 0.0:
            frame_velocity(state.x, x_frame, state.v, model.inv_mass, last_dt, self._v_build)
            self._build(model, state, self._frame_dt, self._v_build)
        else:
            self._build(model, state, self._frame_dt, state.v)
        x_frame[:] = state.x

    def _build(self, model: Model, state: State, window: float, velocity: np.ndarray) -> None:
        """Predict every particle's path over `window` at `velocity` and list the pairs whose paths come
        within reach."""
        reach = self.contact_distance + self.skin
        half_sweep = predict(state.x, velocity, state.alive, window, SWEEP_CAP * reach, SPEED_LIMIT, self._x_build,
                             self._v_build, self._rho, self._listed)
        cell = (reach + 2.0 * half_sweep) * SLACK
        m = int(build_hash(self._x_build, self._v_build, self._rho, self._listed, 0.5 * window, cell, self._table,
                           self._bucket, self._cells, self._bucket_start, self._bucket_cell, self._bucket_mixed,
                           self._bucket_box, self._s_idx, self._s_pos, self._s_mid, self._s_cell))
        n_pairs = self._find_pairs(model, m, window, reach)
        if self._cand.shape[0] < 2 * n_pairs:
            self._cand = np.zeros(2 * self._pair_i.shape[0], dtype=np.int64)
        self._n_pairs = int(n_pairs)
        self._n_active = int(pairs_to_lists(self._pair_i, self._pair_j, n_pairs, self._degree, self._active,
                                            self._seg, self._cand))
        self._window = window
        self._since_build = 0.0
        self._built = True
        self.list_builds += 1

    def _find_pairs(self, model: Model, m: int, window: float, reach: float) -> int:
        """The candidate pairs of the m sorted particles into _pair_i/_pair_j (grown when they or a row
        overflow); returns their number."""
        threads = numba.get_num_threads()
        while True:
            args = (self._s_idx, self._s_pos, self._x_build, self._v_build, self._s_mid, self._s_cell,
                    self._bucket_start, self._bucket_cell, self._bucket_mixed, self._bucket_box, self._table, window,
                    reach, model.ring_ptr, model.ring_nbr, self._found, self._n_found)
            if threads > 1 and m >= PARALLEL_MIN:
                candidate_rows_parallel(m, min(m, CHUNKS_PER_THREAD * threads), *args)
            else:
                candidate_rows(0, m, *args)
            n_pairs = int(rows_to_pairs(m, self._s_idx, self._found, self._n_found, self._pair_i, self._pair_j))
            if n_pairs >= 0:
                return n_pairs
            if n_pairs == -1:                                 # a row overflowed: widen the rows to the longest
                width = max(2 * self._found.shape[1], int(self._n_found[:m].max()))
                self._found = np.zeros((self._found.shape[0], width), dtype=np.int64)
            else:
                self._pair_i = np.zeros(max(-2 - n_pairs, 2 * self._pair_i.shape[0]), dtype=np.int64)
                self._pair_j = np.zeros_like(self._pair_i)

    def _list_valid(self, state: State, spread_sq: float, s: float) -> bool:
        """Whether no two deviations from the prediction can differ by more than the skin (so no contact
        outside the list): the bounding-box diagonal first, the tighter diameter about its centre if needed."""
        skin_sq = self.skin * self.skin
        if spread_sq <= skin_sq:
            return True
        if not math.isfinite(spread_sq):
            return False
        return bool(deviation_diameter_sq(state.x, state.alive, self._x_build, self._v_build, self._listed, s,
                                          self._box) <= skin_sq)

    def apply(self, model: Model, state: State, control: Control, forces: np.ndarray, h: float) -> None:
        """Add contact forces and flag particles hit faster than λ_col (rebuilds the list if it could miss one)."""
        p = self.params
        w2 = p.contact_omega ** 2
        damping = 2.0 * p.damping_ratio * p.contact_omega
        self_on = p.self_collision and self.contact_distance > 0.0
        c = control
        left_r = p.wand_radius if c.left_tracked else 0.0
        right_r = p.wand_radius if c.right_tracked else 0.0
        s = min(self._since_build, self._window)
        threads = numba.get_num_threads()
        scan = substep_scan_parallel if threads > 1 and model.n_particles >= SCAN_PARALLEL_MIN else substep_scan
        spread_sq = scan(threads, state.x, state.v, model.mass, model.inv_mass, state.alive, self._x_build,
                         self._v_build, self._listed, s, self_on and self._built, model.film_of_vertex,
                         state.film_state, BUBBLE, _vec(c.left), _vec(c.left_velocity), left_r, _vec(c.right),
                         _vec(c.right_velocity), right_r, p.ground, self.ground_z, w2, damping, p.lambda_col, forces,
                         self.impact, state.rows("burst_request", model.n_particles), self._box)
        if self_on:
            if not self._built or not self._list_valid(state, spread_sq, s):
                self._build(model, state, max(self._frame_dt - self._since_frame, 0.0), state.v)
            most = 0
            if self._n_active:
                most = self_contacts(state.x, state.v, model.mass, state.alive, self._active, self._n_active,
                                     self._seg, self._cand, self.contact_distance, w2, damping, p.lambda_col,
                                     forces, self.impact, state.burst_request)
            state.contact_max = max(1, int(most))
        self._since_build += h
        self._since_frame += h
        state.contact_frame_s = self._since_frame

    def omega_sq_bound(self, model: Model, state: State) -> float:
        """Gershgorin: each pair adds ≤ 2ω²·m_j/(m_i+m_j) < 2ω² per side; obstacles add ω²; all times
        max_i m_i·inv_mass_i (contacts are sized by the film's mass, the inertia may carry air too)."""
        return self.params.contact_omega ** 2 * (4.0 * state.contact_max + 2.0) * inertia_ratio(model)

    def damping_rate(self, model: Model, state: State) -> float:
        c = 2.0 * self.params.damping_ratio * self.params.contact_omega
        return c * (2.0 * state.contact_max + 1.0) * inertia_ratio(model)


def _vec(a: np.ndarray) -> np.ndarray:
    """A control vector as the float64 array the kernels take (no copy when it already is one)."""
    return np.asarray(a, dtype=np.float64)


def inertia_ratio(model: Model) -> float:
    """max_i m_i / inertia_i over free particles: 1 without air mass, < 1 with it (1 if none is free)."""
    free = model.inv_mass > 0.0
    return float(np.max(model.mass[free] * model.inv_mass[free])) if np.any(free) else 1.0


def build(params: Mapping[str, Any] | Params, model: Model, physics: Physics | None = None) -> CollisionsEffect:
    """Build the collisions effect from scene parameters (see Params) and the shared physics (the floor)."""
    prm, physics = effect_params(Params, "collisions", params, physics)
    return CollisionsEffect(prm, model, physics)
