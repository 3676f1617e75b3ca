"""Time integration: semi-implicit Euler (paper Eq. 12-13) with substeps from the stability bound,
and implicit Euler (one Newton step, Baraff & Witkin 1998) solved by matrix-free Jacobi-PCG.

Kinematic particles (inv_mass 0) are not moved by either integrator (x and v untouched); the wire
driver places them.
"""
from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np
from numba import njit, prange

from bubble_ros.core.errors import FilmError
from bubble_ros.core.model import Control, Model, Relaxation, State
from bubble_ros.core.params import check_range

DEFAULT_MAX_SUBSTEPS = 4096
DOT_BLOCK = 256   # rows per partial sum: reductions do not depend on the thread count


class Integrator(Enum):
    """Which time integrator a scene uses."""

    SEMI_IMPLICIT = "semi_implicit"
    IMPLICIT = "implicit"


@njit(cache=True, parallel=True)
def symplectic_euler(x, v, f, inv_mass, h):  # pragma: no cover - numba
    """v += h f / m; x += h v (Eq. 12-13), in place; particles with inv_mass 0 are left untouched."""
    for i in prange(x.shape[0]):
        w = inv_mass[i]
        if w == 0.0:
            continue
        for c in range(3):
            v[i, c] += h * w * f[i, c]
            x[i, c] += h * v[i, c]


@dataclass(frozen=True)
class SubstepPlan:
    """Substeps for one frame: n used, n the bound asks for, and whether n was clamped to the maximum."""

    n: int
    required: int
    clamped: bool
    h: float


def max_stable_step(omega_sq: float, damping: float, safety: float = 0.8) -> float:
    """Largest h with h²ω² + 2hc = 4 s² (the positive root, written to stay exact as ω → 0)."""
    s2 = 4.0 * safety * safety
    denominator = damping + math.sqrt(damping * damping + s2 * omega_sq)
    return math.inf if denominator <= 0.0 else s2 / denominator


def substep_plan(frame_dt: float, omega_sq: float, damping: float, safety: float = 0.8,
                 max_substeps: int = DEFAULT_MAX_SUBSTEPS) -> SubstepPlan:
    """Smallest n with h = frame_dt/n satisfying h²ω² + 2hc < 4 safety², clamped (and flagged) at max."""
    check_range("frame_dt", float(frame_dt), 0.0, None, lo_open=True)
    check_range("omega_sq", float(omega_sq), 0.0, None)
    check_range("damping", float(damping), 0.0, None)
    check_range("safety", float(safety), 0.0, 1.0, lo_open=True)
    check_range("max_substeps", int(max_substeps), 1, None)
    h_max = max_stable_step(omega_sq, damping, safety)
    ratio = frame_dt / h_max
    required = 1 if ratio < 1.0 else (int(ratio) + 1 if ratio < 1e15 else 10**15)
    n = min(required, max_substeps)
    return SubstepPlan(n=n, required=required, clamped=required > max_substeps, h=frame_dt / n)


def substeps_for(frame_dt: float, omega_sq: float, damping: float, safety: float = 0.8,
                 max_substeps: int = DEFAULT_MAX_SUBSTEPS) -> int:
    """Substep count for a frame; raises FilmError when the bound needs more than max_substeps."""
    plan = substep_plan(frame_dt, omega_sq, damping, safety, max_substeps)
    if plan.clamped:
        raise FilmError(f"stability bound needs {plan.required} substeps (omega_sq={omega_sq:.3g}, "
                        f"damping={damping:.3g}) > max_substeps={max_substeps}; use Integrator.IMPLICIT")
    return plan.n


# ---------------------------------------------------------------- implicit Euler (matrix-free PCG)

@njit(cache=True, parallel=True)
def _add_spring_stiffness(x, ring_ptr, ring_nbr, ring_rest, ring_k, u, axial, geometric):  # pragma: no cover
    """Per CSR entry add one spring set's stiffness S = (k - g) uu^T + g I, g = k (l - l0)⁺ / l."""
    for i in prange(x.shape[0]):
        for p in range(ring_ptr[i], ring_ptr[i + 1]):
            j = ring_nbr[p]
            dx = x[j, 0] - x[i, 0]
            dy = x[j, 1] - x[i, 1]
            dz = x[j, 2] - x[i, 2]
            length = np.sqrt(dx * dx + dy * dy + dz * dz)
            if length <= 0.0:
                u[p, 0] = 0.0
                u[p, 1] = 0.0
                u[p, 2] = 0.0
                continue
            u[p, 0] = dx / length
            u[p, 1] = dy / length
            u[p, 2] = dz / length
            k = ring_k[p]
            g = max(k * (length - ring_rest[p]), 0.0) / length
            axial[p] += k - g
            geometric[p] += g


@njit(cache=True, parallel=True)
def _system_blocks(axial, geometric, kd, h, a, b):  # pragma: no cover - numba
    """System block B = a uu^T + b I per entry: a = h kd + h² axial, b = h² geometric."""
    for p in prange(a.shape[0]):
        a[p] = h * kd + h * h * axial[p]
        b[p] = h * h * geometric[p]


@njit(cache=True, parallel=True)
def _apply_system(d, mass, inv_mass, ring_ptr, ring_nbr, u, a, b, out):  # pragma: no cover
    """out = A d, A = M + Σ B_ij (d_i - d_j) on free particles; kinematic rows are identity, d_j = 0."""
    for i in prange(d.shape[0]):
        if inv_mass[i] == 0.0:
            for c in range(3):
                out[i, c] = d[i, c]
            continue
        ox = mass[i] * d[i, 0]
        oy = mass[i] * d[i, 1]
        oz = mass[i] * d[i, 2]
        for p in range(ring_ptr[i], ring_ptr[i + 1]):
            j = ring_nbr[p]
            free = 1.0 if inv_mass[j] != 0.0 else 0.0
            rx = d[i, 0] - free * d[j, 0]
            ry = d[i, 1] - free * d[j, 1]
            rz = d[i, 2] - free * d[j, 2]
            dot = u[p, 0] * rx + u[p, 1] * ry + u[p, 2] * rz
            ox += a[p] * dot * u[p, 0] + b[p] * rx
            oy += a[p] * dot * u[p, 1] + b[p] * ry
            oz += a[p] * dot * u[p, 2] + b[p] * rz
        out[i, 0] = ox
        out[i, 1] = oy
        out[i, 2] = oz


@njit(cache=True, parallel=True)
def _rhs_and_diagonal(v, f, mass, inv_mass, ring_ptr, ring_nbr, u, axial, geometric, a, b, h,
                      rhs, diag):  # pragma: no cover
    """rhs = h (f + h K v) with K the stiffness part of the blocks; diag = Jacobi diagonal of A."""
    for i in prange(v.shape[0]):
        if inv_mass[i] == 0.0:
            for c in range(3):
                rhs[i, c] = 0.0
                diag[i, c] = 1.0
            continue
        kx = 0.0
        ky = 0.0
        kz = 0.0
        dx = mass[i]
        dy = mass[i]
        dz = mass[i]
        for p in range(ring_ptr[i], ring_ptr[i + 1]):
            j = ring_nbr[p]
            g = geometric[p]
            ax = axial[p]
            free = 1.0 if inv_mass[j] != 0.0 else 0.0      # kinematic neighbours do not move this step
            rx = free * v[j, 0] - v[i, 0]
            ry = free * v[j, 1] - v[i, 1]
            rz = free * v[j, 2] - v[i, 2]
            dot = u[p, 0] * rx + u[p, 1] * ry + u[p, 2] * rz
            kx += ax * dot * u[p, 0] + g * rx
            ky += ax * dot * u[p, 1] + g * ry
            kz += ax * dot * u[p, 2] + g * rz
            dx += a[p] * u[p, 0] * u[p, 0] + b[p]
            dy += a[p] * u[p, 1] * u[p, 1] + b[p]
            dz += a[p] * u[p, 2] * u[p, 2] + b[p]
        rhs[i, 0] = h * (f[i, 0] + h * kx)
        rhs[i, 1] = h * (f[i, 1] + h * ky)
        rhs[i, 2] = h * (f[i, 2] + h * kz)
        diag[i, 0] = dx
        diag[i, 1] = dy
        diag[i, 2] = dz


@njit(cache=True, parallel=True)
def _dot(p, q):  # pragma: no cover - numba
    """Σ p·q over (N,3) arrays in fixed row blocks, so the result is independent of the thread count."""
    n = p.shape[0]
    blocks = (n + DOT_BLOCK - 1) // DOT_BLOCK
    partial = np.zeros(blocks)
    for k in prange(blocks):
        s = 0.0
        for i in range(k * DOT_BLOCK, min(n, (k + 1) * DOT_BLOCK)):
            s += p[i, 0] * q[i, 0] + p[i, 1] * q[i, 1] + p[i, 2] * q[i, 2]
        partial[k] = s
    total = 0.0
    for k in range(blocks):
        total += partial[k]
    return total


@njit(cache=True, parallel=True)
def _axpy(y, alpha, x):  # pragma: no cover - numba
    """y += alpha x."""
    for i in prange(y.shape[0]):
        for c in range(3):
            y[i, c] += alpha * x[i, c]


@njit(cache=True, parallel=True)
def _precondition(r, diag, z):  # pragma: no cover - numba
    """z = r / diag."""
    for i in prange(r.shape[0]):
        for c in range(3):
            z[i, c] = r[i, c] / diag[i, c]


@njit(cache=True, parallel=True)
def _update_direction(p, z, beta):  # pragma: no cover - numba
    """p = z + beta p."""
    for i in prange(p.shape[0]):
        for c in range(3):
            p[i, c] = z[i, c] + beta * p[i, c]


@njit(cache=True, parallel=True)
def _finish_step(x, v, dv, inv_mass, h):  # pragma: no cover - numba
    """v += dv; x += h v on free particles."""
    for i in prange(x.shape[0]):
        if inv_mass[i] == 0.0:
            continue
        for c in range(3):
            v[i, c] += dv[i, c]
            x[i, c] += h * v[i, c]


@njit(cache=True)
def _solve_implicit(x, v, f, mass, inv_mass, ring_ptr, ring_nbr, u, axial, geometric, kd, h,
                    max_iterations, tolerance):  # pragma: no cover - numba
    """Jacobi-PCG on (M - h C - h² K) Δv = h (f + h K v), then v += Δv, x += h v."""
    n = x.shape[0]
    nnz = ring_nbr.shape[0]
    a = np.empty(nnz)
    b = np.empty(nnz)
    rhs = np.empty((n, 3))
    diag = np.empty((n, 3))
    _system_blocks(axial, geometric, kd, h, a, b)
    _rhs_and_diagonal(v, f, mass, inv_mass, ring_ptr, ring_nbr, u, axial, geometric, a, b, h, rhs, diag)
    dv = np.zeros((n, 3))
    r = rhs.copy()
    z = np.empty((n, 3))
    _precondition(r, diag, z)
    p = z.copy()
    ap = np.empty((n, 3))
    rz = _dot(r, z)
    norm = _dot(rhs, rhs)
    target = tolerance * tolerance * norm
    iterations = 0
    rr = norm
    while iterations < max_iterations and rr > target and rr > 0.0:
        _apply_system(p, mass, inv_mass, ring_ptr, ring_nbr, u, a, b, ap)
        pap = _dot(p, ap)
        if not pap > 0.0:
            break
        alpha = rz / pap
        _axpy(dv, alpha, p)
        _axpy(r, -alpha, ap)
        iterations += 1
        rr = _dot(r, r)
        _precondition(r, diag, z)
        rz_new = _dot(r, z)
        _update_direction(p, z, rz_new / rz)
        rz = rz_new
    _finish_step(x, v, dv, inv_mass, h)
    return iterations, np.sqrt(rr / norm) if norm > 0.0 else 0.0


@dataclass
class SpringJacobian:
    """What implicit Euler needs of a spring-like effect: per CSR entry rest length and stiffness, kd."""

    ring_rest: np.ndarray
    ring_k: np.ndarray
    kd: float


@dataclass(frozen=True)
class ImplicitReport:
    """How the CG solve of one implicit step went."""

    iterations: int
    relative_residual: float


def implicit_euler_multi(x: np.ndarray, v: np.ndarray, f: np.ndarray, mass: np.ndarray, inv_mass: np.ndarray,
                         ring_ptr: np.ndarray, ring_nbr: np.ndarray, jacobians: list[SpringJacobian], h: float,
                         max_iterations: int = 100, tolerance: float = 1e-5) -> ImplicitReport:
    """One implicit Euler step whose K and C sum several spring sets on the same CSR one-ring."""
    check_range("h", float(h), 0.0, None, lo_open=True)
    check_range("max_iterations", int(max_iterations), 1, None)
    nnz = ring_nbr.shape[0]
    u = np.zeros((nnz, 3))
    axial = np.zeros(nnz)
    geometric = np.zeros(nnz)
    kd = 0.0
    for jac in jacobians:
        check_range("jacobian kd", float(jac.kd), 0.0, None)
        _add_spring_stiffness(x, ring_ptr, ring_nbr, jac.ring_rest, jac.ring_k, u, axial, geometric)
        kd += jac.kd
    iterations, residual = _solve_implicit(x, v, f, mass, inv_mass, ring_ptr, ring_nbr, u, axial, geometric,
                                           kd, float(h), int(max_iterations), float(tolerance))
    return ImplicitReport(int(iterations), float(residual))


def implicit_euler(x: np.ndarray, v: np.ndarray, f: np.ndarray, mass: np.ndarray, inv_mass: np.ndarray,
                   ring_ptr: np.ndarray, ring_nbr: np.ndarray, ring_rest: np.ndarray, ring_k: np.ndarray,
                   kd: float, h: float, max_iterations: int = 100, tolerance: float = 1e-5) -> ImplicitReport:
    """One Newton step of implicit Euler in place: (M - h C - h² K) Δv = h (f + h K v), x += h v.

    f is the total force at (x, v); K, C are the spring Jacobian (stiffness ring_k, rest ring_rest,
    geometric stiffness of stretched springs only, so the system is SPD) and the spring damping kd.
    """
    return implicit_euler_multi(x, v, f, mass, inv_mass, ring_ptr, ring_nbr,
                                [SpringJacobian(ring_rest, ring_k, float(kd))], h, max_iterations, tolerance)


# ---------------------------------------------------------------- one frame


@njit(cache=True, parallel=True)
def relaxed_euler(x, v, f, inv_mass, h, target, normal, quadratic, active, decay):  # pragma: no cover - numba
    """symplectic_euler after the exact air-drag relaxation (model.Relaxation) of the velocity the substep
    starts from: v ← u + R(v − u) + h f/m, x += h v. Relaxing before the kick keeps the drag's slip at the
    physical balance of drag and spring force (relaxing after would erase the kick and let the film slip)."""
    for i in prange(x.shape[0]):
        w = inv_mass[i]
        if w == 0.0:
            continue
        vx = v[i, 0]
        vy = v[i, 1]
        vz = v[i, 2]
        if active[i]:
            vx, vy, vz = relaxed_velocity(vx, vy, vz, target[i, 0], target[i, 1], target[i, 2], normal[i, 0],
                                          normal[i, 1], normal[i, 2], quadratic[i], h, decay)
        vx += h * w * f[i, 0]
        vy += h * w * f[i, 1]
        vz += h * w * f[i, 2]
        v[i, 0] = vx
        v[i, 1] = vy
        v[i, 2] = vz
        x[i, 0] += h * vx
        x[i, 1] += h * vy
        x[i, 2] += h * vz


@njit(cache=True, inline="always")
def relaxed_velocity(vx, vy, vz, tx, ty, tz, nx, ny, nz, k, h, decay):  # pragma: no cover - numba
    """One particle's velocity after the exact linear decay toward (tx, ty, tz) and the exact step of the
    normal pressure drag dw/dt = −k w|w| along (nx, ny, nz)."""
    rx = (vx - tx) * decay
    ry = (vy - ty) * decay
    rz = (vz - tz) * decay
    if k > 0.0:
        wn = rx * nx + ry * ny + rz * nz
        if wn != 0.0:
            dw = wn / (1.0 + k * abs(wn) * h) - wn
            rx += dw * nx
            ry += dw * ny
            rz += dw * nz
    return tx + rx, ty + ry, tz + rz


@njit(cache=True)
def relax_velocities(v, inv_mass, h, target, normal, quadratic, active, decay):  # pragma: no cover - numba
    """The relaxation alone (before an implicit step, whose solve does not include the drag)."""
    for i in range(v.shape[0]):
        if inv_mass[i] == 0.0 or not active[i]:
            continue
        v[i, 0], v[i, 1], v[i, 2] = relaxed_velocity(v[i, 0], v[i, 1], v[i, 2], target[i, 0], target[i, 1],
                                                     target[i, 2], normal[i, 0], normal[i, 1], normal[i, 2],
                                                     quadratic[i], h, decay)


@njit(cache=True)
def glide(x, indices, start, target, fraction):  # pragma: no cover - numba
    """x[indices] = start + fraction (target − start): kinematic particles on their way within a frame."""
    for k in range(indices.shape[0]):
        i = indices[k]
        for c in range(3):
            x[i, c] = start[k, c] + fraction * (target[k, c] - start[k, c])


def inertia(model: Model) -> np.ndarray:
    """Per-particle inertia of the implicit system matrix: 1 / inv_mass where free (water + the entrained air of
    tool.air_mass, which lives only in inv_mass), the water mass on kinematic rows (identity there anyway)."""
    free = model.inv_mass > 0.0
    out = model.mass.copy()
    out[free] = 1.0 / model.inv_mass[free]
    return out


@dataclass(frozen=True)
class FrameReport:
    """What one frame took: substeps, whether the bound was clamped, the bound, CG work."""

    substeps: int
    clamped: bool
    omega_sq: float
    damping: float
    cg_iterations: int
    required: int = 0


@dataclass(frozen=True)
class FrameOptions:
    """How advance_frame integrates (scene `integrator` section): method, bound safety, substep limits."""

    integrator: Integrator = Integrator.SEMI_IMPLICIT
    safety: float = 0.8
    max_substeps: int = DEFAULT_MAX_SUBSTEPS
    implicit_substeps: int = 1
    refine: int = 1                  # the plausibility guard's redo: refine × the bound's substeps


@dataclass(frozen=True)
class SubstepRun:
    """A frame's substeps for an effect that runs them itself (`run_substeps`), by independent parts (whole films:
    no spring joins two): part k is particles vertex_offsets[k]..[k+1]-1, springs spring_offsets[k]..[k+1]-1 and
    boundary entries boundary_offsets[k]..[k+1]-1, stepped n[k] times by h[k] with the relaxation's per-substep
    decay[k]. All with the frame-constant forces, the air drag's relaxation (None: plain semi-implicit Euler) and
    the kinematic particles gliding from boundary_start onto boundary_target. One part: the whole model."""

    n: np.ndarray                    # (P,) int64
    h: np.ndarray                    # (P,) s
    decay: np.ndarray                # (P,)
    vertex_offsets: np.ndarray       # (P+1,) int64
    spring_offsets: np.ndarray       # (P+1,) int64
    boundary_offsets: np.ndarray     # (P+1,) int64
    frame_forces: np.ndarray
    relaxation: Relaxation | None
    boundary: np.ndarray
    boundary_start: np.ndarray
    boundary_target: np.ndarray


@dataclass(frozen=True)
class PartPlan:
    """Each film's own substeps (n, h, decay per film), the offsets SubstepRun needs, and the frame's report."""

    n: np.ndarray
    h: np.ndarray
    vertex_offsets: np.ndarray
    spring_offsets: np.ndarray
    boundary_offsets: np.ndarray
    report: FrameReport


def film_parts_plan(model: Model, state: State, effect: Any, frame_dt: float, options: FrameOptions,
                    boundary_used: bool) -> PartPlan | None:
    """One substep plan per film when the only per-substep effect bounds each film (`film_bounds`): a film needs
    no smaller step than its own stiffness asks for (a fresh film next to a bubble with a thick seam, a bursting
    remnant). None when it cannot: one film, springs not in film order, or the wire's particles in two films."""
    if model.n_films < 2:
        return None
    bounds = effect.film_bounds(model, state)
    if bounds is None:
        return None
    si = model.spring_i
    if si.shape[0] > 1 and np.any(si[1:] < si[:-1]):
        return None
    offsets = model.film_offsets.astype(np.int64)
    films_b = model.film_of_vertex[model.boundary] if boundary_used else np.zeros(0, np.int64)
    if films_b.shape[0] > 1 and np.any(films_b[1:] < films_b[:-1]):
        return None
    omega_sq, damping = bounds
    n = np.zeros(model.n_films, np.int64)
    h = np.zeros(model.n_films)
    required, clamped = 0, False
    for k in range(model.n_films):
        n[k], h[k], plan = refined_plan(frame_dt, float(omega_sq[k]), float(damping[k]), options)
        required, clamped = max(required, plan.required), clamped or plan.clamped
    report = FrameReport(int(n.max()), clamped, float(omega_sq.max()), float(damping.max()), 0, required)
    return PartPlan(n, h, offsets, np.searchsorted(si, offsets).astype(np.int64),
                    np.searchsorted(films_b, np.arange(model.n_films + 1)).astype(np.int64), report)


def _timed(timings: dict[str, float] | None, key: str, t0: float) -> float:
    t1 = time.perf_counter()
    if timings is not None:
        timings[key] = timings.get(key, 0.0) + (t1 - t0)
    return t1


def frame_work(model: Model, state: State, control: Control, effects: Sequence[Any], frame_dt: float,
               forces: np.ndarray, timings: dict[str, float] | None = None) -> None:
    """Every effect's once-per-frame work, in scene order, after the air velocity is reset; `forces` (zeroed
    here) collects the frame-constant forces."""
    state.air_velocity = np.zeros((model.n_particles, 3))
    forces[:] = 0.0
    for e in effects:
        t0 = time.perf_counter()
        e.frame(model, state, control, forces, frame_dt)
        _timed(timings, e.name, t0)


def frame_plan(model: Model, state: State, effects: Sequence[Any], frame_dt: float,
               options: FrameOptions) -> tuple[int, float, SubstepPlan, float, float]:
    """(n, h, plan, ω², c) of this frame: the per-substep effects' summed bound, × refine for the guard."""
    refine = max(int(options.refine), 1)
    if options.integrator is Integrator.IMPLICIT:
        n = max(int(options.implicit_substeps), 1) * refine
        return n, frame_dt / n, SubstepPlan(n, n, False, frame_dt / n), 0.0, 0.0
    stiff = [e for e in effects if e.per_substep]
    omega_sq = float(sum(e.omega_sq_bound(model, state) for e in stiff))
    damping = float(sum(e.damping_rate(model, state) for e in stiff))
    n, h, plan = refined_plan(frame_dt, omega_sq, damping, options)
    return n, h, plan, omega_sq, damping


def refined_plan(frame_dt: float, omega_sq: float, damping: float,
                 options: FrameOptions) -> tuple[int, float, SubstepPlan]:
    """(n, h, plan) for one bound: the plan × refine (the guard's redo). When the bound asks for more than
    max_substeps, the stable step is kept and the film lags this frame (n·h < frame_dt of film time; kinematic
    particles still reach their target)."""
    refine = max(int(options.refine), 1)
    plan = substep_plan(frame_dt, omega_sq, damping, options.safety, options.max_substeps * refine)
    n, h = max(int(plan.n), 1) * refine, float(plan.h) / refine
    if plan.clamped:
        h = min(h, max_stable_step(omega_sq, damping, options.safety))
    return n, h, plan


def advance_frame(model: Model, state: State, control: Control, effects: Sequence[Any], frame_dt: float,
                  integrator: Integrator = Integrator.SEMI_IMPLICIT, safety: float = 0.8,
                  max_substeps: int = DEFAULT_MAX_SUBSTEPS, forces: np.ndarray | None = None, *,
                  implicit_substeps: int = 1, refine: int = 1, kinematic_target: np.ndarray | None = None,
                  frame_forces: np.ndarray | None = None, timings: dict[str, float] | None = None) -> FrameReport:
    """Advance one frame: the effects' per-frame work, then substeps of the per-substep effects' forces plus the
    frame-constant forces, integrated semi-implicitly (step from the bound) or implicitly (Newton + PCG, a
    fixed count), with the air drag's exact relaxation. Kinematic boundary particles glide onto
    `kinematic_target` (model.boundary order) over the substeps. The one loop the simulator runs."""
    options = FrameOptions(integrator, safety, max_substeps, implicit_substeps, refine)
    n_particles = model.n_particles
    if n_particles == 0:
        for e in effects:
            e.idle(state, frame_dt)
        state.time += frame_dt
        return FrameReport(0, False, 0.0, 0.0, 0)
    f = np.zeros_like(state.x) if forces is None else forces
    g = np.zeros_like(state.x) if frame_forces is None else frame_forces
    frame_work(model, state, control, effects, frame_dt, g, timings)
    stiff = [e for e in effects if e.per_substep]
    implicit = integrator is Integrator.IMPLICIT
    b = model.boundary
    gliding = kinematic_target is not None and b.shape[0] > 0
    b_start = state.x[b] if gliding else None
    relax = next((r for r in (e.relaxation() for e in effects) if r is not None), None)
    t_start = state.time
    if not implicit and len(stiff) == 1:        # one stiff effect may run the whole loop in one kernel call
        t0 = time.perf_counter()
        parts = film_parts_plan(model, state, stiff[0], frame_dt, options, gliding)
        if parts is None:
            n, h, plan, omega_sq, damping = frame_plan(model, state, effects, frame_dt, options)
            parts = PartPlan(np.array([n], np.int64), np.array([h]), np.array([0, n_particles], np.int64),
                             np.array([0, model.n_springs], np.int64), np.array([0, b.shape[0] if gliding else 0],
                                                                                 np.int64),
                             FrameReport(n, plan.clamped, omega_sq, damping, 0, plan.required))
        empty = np.zeros((0, 3))
        decay = np.array([math.exp(-relax.rate * hk) if relax is not None else 1.0 for hk in parts.h])
        run = SubstepRun(parts.n, parts.h, decay, parts.vertex_offsets, parts.spring_offsets, parts.boundary_offsets,
                         g, relax, b if gliding else np.zeros(0, b.dtype), b_start if b_start is not None else empty,
                         kinematic_target if gliding and kinematic_target is not None else empty)
        if stiff[0].run_substeps(model, state, run):
            _timed(timings, stiff[0].name, t0)
            state.time = t_start + frame_dt
            return parts.report
    n, h, plan, omega_sq, damping = frame_plan(model, state, effects, frame_dt, options)
    mass = inertia(model) if implicit else model.mass       # fixed within the frame
    decay_h = math.exp(-relax.rate * h) if relax is not None else 1.0
    cg = 0
    for step in range(1, n + 1):
        f[:] = g
        for e in stiff:
            t0 = time.perf_counter()
            e.apply(model, state, control, f, h)
            _timed(timings, e.name, t0)
        t0 = time.perf_counter()
        if implicit:
            if relax is not None:
                relax_velocities(state.v, model.inv_mass, h, relax.target, relax.normal, relax.quadratic,
                                 relax.active, decay_h)
            jacobians = [j for j in (e.jacobian(model, state) for e in stiff) if j is not None]
            if not jacobians:
                raise FilmError("the implicit integrator needs an effect with a spring Jacobian (surface_tension)")
            cg += implicit_euler_multi(state.x, state.v, f, mass, model.inv_mass, model.ring_ptr,
                                       model.ring_nbr, jacobians, h).iterations
        elif relax is None:
            symplectic_euler(state.x, state.v, f, model.inv_mass, h)
        else:
            relaxed_euler(state.x, state.v, f, model.inv_mass, h, relax.target, relax.normal, relax.quadratic,
                          relax.active, decay_h)
        if gliding:      # kinematic wire particles glide onto the wire, whatever the integrator does
            glide(state.x, b, b_start, kinematic_target, step / n)
        state.time += h
        _timed(timings, "integrate", t0)
    state.time = t_start + frame_dt
    return FrameReport(n, plan.clamped, omega_sq, damping, cg, plan.required)
