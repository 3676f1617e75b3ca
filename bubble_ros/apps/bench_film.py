"""Film-core speed benchmark: time per substep per effect, springs/s, and side-by-side peers.

Per particle count it times, interleaved in the same run (medians of repeats): the shipped numba
kernels (`surface_tension.spring_forces` + `integrate.symplectic_euler`), the numpy oracle, the
Warp CPU peer, fused numba variants, and the bandwidth floor of the step; then every other effect
module present through its `apply`, and every shipped scene's substeps and real-time factor.
Run: `bench_film [--quick] [--sizes 1000,10000,26000,100000] [--repeats 9] [--write-doc]`.
"""
from __future__ import annotations

import argparse
import functools
import importlib
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numba
import numpy as np
from numba import njit, prange

from bubble_ros.apps import bench_warp_peer, membw
from bubble_ros.apps.doc_blocks import SPEED_DOC, replace_block
from bubble_ros.core import oracle
from bubble_ros.core.model import Control

# Film-like parameters: E in N/m per spring, particle mass in kg, spring damping kd in kg/s.
E_MEAN = 0.06
MASS = 1.0e-6
KD = 1.0e-6
H = 5.0e-4
CHECK_RTOL = 1e-10


# ---------------------------------------------------------------- numba variants (proposals for B)
# All use one reciprocal per CSR entry: E(L - l) u + kd (dv.u) u == [E(L - l) r + kd (dv.d) r^2] d, r = 1/L.
@njit(cache=True, parallel=True)
def fused_step_f64(x, v, ring_ptr, ring_nbr, ring_rest, E, kd, inv_mass, h, x_out, v_out):  # noqa: ANN001
    """Springs + damping + semi-implicit Euler in one prange pass; reads x, v, writes x_out, v_out."""
    for i in prange(x.shape[0]):
        xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
        vi0, vi1, vi2 = v[i, 0], v[i, 1], v[i, 2]
        ei = E[i]
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        for k in range(ring_ptr[i], ring_ptr[i + 1]):
            j = ring_nbr[k]
            d0 = x[j, 0] - xi0
            d1 = x[j, 1] - xi1
            d2 = x[j, 2] - xi2
            length = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            r = 1.0 / length
            c = ei * (length - ring_rest[k]) * r + kd * (
                (v[j, 0] - vi0) * d0 + (v[j, 1] - vi1) * d1 + (v[j, 2] - vi2) * d2) * (r * r)
            a0 += c * d0
            a1 += c * d1
            a2 += c * d2
        w = inv_mass[i]
        hx = h if w != 0.0 else 0.0
        s = h * w
        w0 = vi0 + s * a0
        w1 = vi1 + s * a1
        w2 = vi2 + s * a2
        v_out[i, 0] = w0
        v_out[i, 1] = w1
        v_out[i, 2] = w2
        x_out[i, 0] = xi0 + hx * w0
        x_out[i, 1] = xi1 + hx * w1
        x_out[i, 2] = xi2 + hx * w2


# Same loop on one thread; not cached, since a cached copy would share (and load) the prange entry.
fused_step_f64_serial = njit(cache=False)(fused_step_f64.py_func)


@njit(cache=True, parallel=True)
def fused_step_f32(x, v, ring_ptr, ring_nbr, ring_rest, E, kd, inv_mass, h, x_out, v_out):  # noqa: ANN001
    """As fused_step_f64 with float32 x, v, ring_rest, E, inv_mass (arithmetic in float32)."""
    for i in prange(x.shape[0]):
        xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
        vi0, vi1, vi2 = v[i, 0], v[i, 1], v[i, 2]
        ei = E[i]
        a0 = np.float32(0.0)
        a1 = np.float32(0.0)
        a2 = np.float32(0.0)
        for k in range(ring_ptr[i], ring_ptr[i + 1]):
            j = ring_nbr[k]
            d0 = x[j, 0] - xi0
            d1 = x[j, 1] - xi1
            d2 = x[j, 2] - xi2
            length = np.float32(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2))
            r = np.float32(1.0) / length
            c = ei * (length - ring_rest[k]) * r + kd * (
                (v[j, 0] - vi0) * d0 + (v[j, 1] - vi1) * d1 + (v[j, 2] - vi2) * d2) * (r * r)
            a0 += c * d0
            a1 += c * d1
            a2 += c * d2
        w = inv_mass[i]
        hx = h if w != np.float32(0.0) else np.float32(0.0)
        s = h * w
        w0 = vi0 + s * a0
        w1 = vi1 + s * a1
        w2 = vi2 + s * a2
        v_out[i, 0] = w0
        v_out[i, 1] = w1
        v_out[i, 2] = w2
        x_out[i, 0] = xi0 + hx * w0
        x_out[i, 1] = xi1 + hx * w1
        x_out[i, 2] = xi2 + hx * w2


@njit(cache=True, parallel=True)
def spring_forces_recip(x, v, ring_ptr, ring_nbr, ring_rest, E, kd, f):  # noqa: ANN001
    """B's spring_forces signature and loop with one reciprocal instead of three divisions."""
    for i in prange(x.shape[0]):
        xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
        vi0, vi1, vi2 = v[i, 0], v[i, 1], v[i, 2]
        ei = E[i]
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        for k in range(ring_ptr[i], ring_ptr[i + 1]):
            j = ring_nbr[k]
            d0 = x[j, 0] - xi0
            d1 = x[j, 1] - xi1
            d2 = x[j, 2] - xi2
            length = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            r = 1.0 / length
            c = ei * (length - ring_rest[k]) * r + kd * (
                (v[j, 0] - vi0) * d0 + (v[j, 1] - vi1) * d1 + (v[j, 2] - vi2) * d2) * (r * r)
            a0 += c * d0
            a1 += c * d1
            a2 += c * d2
        f[i, 0] += a0
        f[i, 1] += a1
        f[i, 2] += a2


@njit(cache=True, parallel=True)
def split_spring_pass(x, v, spring_i, spring_j, rest, g):  # noqa: ANN001
    """Per undirected spring (once, not twice): g = (L - l, (v_j - v_i).u, u) as (S,5)."""
    for s in prange(spring_i.shape[0]):
        a = spring_i[s]
        b = spring_j[s]
        d0 = x[b, 0] - x[a, 0]
        d1 = x[b, 1] - x[a, 1]
        d2 = x[b, 2] - x[a, 2]
        length = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        r = 1.0 / length
        u0, u1, u2 = d0 * r, d1 * r, d2 * r
        g[s, 0] = length - rest[s]
        g[s, 1] = (v[b, 0] - v[a, 0]) * u0 + (v[b, 1] - v[a, 1]) * u1 + (v[b, 2] - v[a, 2]) * u2
        g[s, 2] = u0
        g[s, 3] = u1
        g[s, 4] = u2


@njit(cache=True, parallel=True)
def split_vertex_pass(x, v, ring_ptr, ring_nbr, ring_spring, g, E, kd, inv_mass, h, x_out, v_out):  # noqa: ANN001
    """Per-vertex gather of the per-spring terms (sign by direction) fused with semi-implicit Euler."""
    for i in prange(x.shape[0]):
        ei = E[i]
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        for k in range(ring_ptr[i], ring_ptr[i + 1]):
            s = ring_spring[k]
            c = ei * g[s, 0] + kd * g[s, 1]
            if ring_nbr[k] < i:
                c = -c
            a0 += c * g[s, 2]
            a1 += c * g[s, 3]
            a2 += c * g[s, 4]
        w = inv_mass[i]
        hx = h if w != 0.0 else 0.0
        sc = h * w
        w0 = v[i, 0] + sc * a0
        w1 = v[i, 1] + sc * a1
        w2 = v[i, 2] + sc * a2
        v_out[i, 0] = w0
        v_out[i, 1] = w1
        v_out[i, 2] = w2
        x_out[i, 0] = x[i, 0] + hx * w0
        x_out[i, 1] = x[i, 1] + hx * w1
        x_out[i, 2] = x[i, 2] + hx * w2


# ---------------------------------------------------------------- problem set-up
@dataclass
class Problem:
    """One perturbed disc film with its CSR, film-like E_i, kinematic rim and initial state."""

    mesh: oracle.DiscMesh
    x0: np.ndarray
    v0: np.ndarray
    E: np.ndarray
    inv_mass: np.ndarray
    rows: np.ndarray

    @property
    def n(self) -> int:
        return int(self.x0.shape[0])

    @property
    def nnz(self) -> int:
        return int(self.mesh.ring_nbr.shape[0])

    @property
    def springs(self) -> int:
        return self.mesh.n_springs


def make_problem(n_target: int, seed: int = 0) -> Problem:
    """Disc of about n_target particles, z-perturbed by 1% of the spacing, small random velocities."""
    mesh = oracle.disc_mesh(n_target)
    rng = np.random.default_rng(seed)
    n = mesh.x.shape[0]
    spacing = float(mesh.ring_rest.min())
    x0 = mesh.x.copy()
    x0 += 0.01 * spacing * rng.standard_normal((n, 3))
    v0 = 1e-3 * rng.standard_normal((n, 3))
    E = np.asarray(E_MEAN * (1.0 + 0.2 * rng.random(n)), dtype=np.float64)
    inv_mass = np.full(n, 1.0 / MASS)
    inv_mass[mesh.boundary] = 0.0
    return Problem(mesh, x0, v0, E, inv_mass, oracle.csr_rows(mesh.ring_ptr))


def step_bytes(n: int, nnz: int, with_f: bool = True) -> int:
    """Compulsory bytes of one substep: x, v read+write, f write+read, CSR, E, inv_mass (float64/int32)."""
    xv = 2 * 2 * 24 * n
    f = 2 * 24 * n if with_f else 0
    csr = 4 * (n + 1) + 4 * nnz + 8 * nnz
    return xv + f + csr + 8 * n + 8 * n


# ---------------------------------------------------------------- timing harness
@dataclass
class Timer:
    """Interleaved timing: each repeat runs every registered candidate once (inner calls each)."""

    inner: int
    samples: dict[str, list[float]] = field(default_factory=dict)
    fns: dict[str, Callable[[], object]] = field(default_factory=dict)
    inners: dict[str, int] = field(default_factory=dict)

    def add(self, name: str, fn: Callable[[], object], inner: int | None = None) -> None:
        fn()  # warm-up / JIT
        self.fns[name] = fn
        self.inners[name] = inner or self.inner
        self.samples[name] = []

    def run(self, repeats: int) -> None:
        for _ in range(repeats):
            for name, fn in self.fns.items():
                k = self.inners[name]
                t0 = time.perf_counter()
                for _ in range(k):
                    fn()
                self.samples[name].append((time.perf_counter() - t0) / k)

    def median(self, name: str) -> float:
        return float(np.median(self.samples[name]))

    def best(self, name: str) -> float:
        return float(np.min(self.samples[name]))

    def ratio(self, a: str, b: str) -> float:
        """Median over repeats of the paired ratio t_a / t_b (both timed in the same repeat)."""
        return float(np.median(np.asarray(self.samples[a]) / np.asarray(self.samples[b])))


def _load_b() -> tuple[Callable | None, Callable | None, str]:
    """B's shipped kernels, or (None, None, why)."""
    try:
        st = importlib.import_module("bubble_ros.core.effects.surface_tension")
        ig = importlib.import_module("bubble_ros.core.integrate")
        return st.spring_forces, ig.symplectic_euler, ""
    except Exception as exc:  # noqa: BLE001 - report any import failure as "not available"
        return None, None, f"{type(exc).__name__}: {exc}"


def _rel_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def check_against_oracle(p: Problem, stepper: Callable[[np.ndarray, np.ndarray, int], tuple[np.ndarray, np.ndarray]],
                         steps: int = 20) -> float:
    """Max relative error of x and v - x0, v after `steps` substeps against the numpy oracle."""
    xo, vo, f = p.x0.copy(), p.v0.copy(), np.zeros_like(p.x0)
    for _ in range(steps):
        oracle.step(xo, vo, p.mesh.ring_ptr, p.mesh.ring_nbr, p.mesh.ring_rest, p.E, KD, p.inv_mass, H, f, p.rows)
    xs, vs = stepper(p.x0.copy(), p.v0.copy(), steps)
    return max(_rel_err(xs - p.x0, xo - p.x0), _rel_err(vs, vo))


@dataclass
class Row:
    """Figures for one particle count (seconds per substep, medians)."""

    n: int
    springs: int
    nnz: int
    t: dict[str, float]
    err: dict[str, float]
    notes: list[str]
    ratio: dict[str, float] = field(default_factory=dict)   # "a/b": paired median ratio
    best: dict[str, float] = field(default_factory=dict)    # fastest repeat per candidate


def bench_size(n_target: int, repeats: int, quick: bool) -> Row:
    """Time every candidate for one particle count, interleaved."""
    p = make_problem(n_target)
    m = p.mesh
    target = 2e-3 if quick else 1e-2
    inner = max(1, int(target / max(p.n * 1e-8, 1e-7)))
    timer = Timer(inner=inner)
    notes: list[str] = []
    err: dict[str, float] = {}

    spring_b, euler_b, why = _load_b()
    if spring_b is not None and euler_b is not None:
        spring_k: Callable[..., None] = spring_b     # non-optional names for the closures below
        euler_k: Callable[..., None] = euler_b
        xb, vb, fb = p.x0.copy(), p.v0.copy(), np.zeros_like(p.x0)
        # The kernels timed one by one get their own arrays, so they never disturb the stepped film:
        # spring_forces accumulates into fc (finite), symplectic_euler integrates a zero force.
        xc, vc, fc, f0 = p.x0.copy(), p.v0.copy(), np.zeros_like(p.x0), np.zeros_like(p.x0)
        fz = np.zeros_like(p.x0)

        def b_zero() -> None:
            fz[:] = 0.0

        def b_spring() -> None:
            spring_k(p.x0, p.v0, m.ring_ptr, m.ring_nbr, m.ring_rest, p.E, KD, fc)

        def b_euler() -> None:
            euler_k(xc, vc, f0, p.inv_mass, H)

        def b_step() -> None:
            fb[:] = 0.0
            spring_k(xb, vb, m.ring_ptr, m.ring_nbr, m.ring_rest, p.E, KD, fb)
            euler_k(xb, vb, fb, p.inv_mass, H)

        def b_run(x: np.ndarray, v: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
            f = np.zeros_like(x)
            for _ in range(k):
                f[:] = 0.0
                spring_k(x, v, m.ring_ptr, m.ring_nbr, m.ring_rest, p.E, KD, f)
                euler_k(x, v, f, p.inv_mass, H)
            return x, v

        err["numba"] = check_against_oracle(p, b_run)
        timer.add("numba", b_step)
        timer.add("numba: zero f", b_zero)
        timer.add("numba: spring_forces", b_spring)
        timer.add("numba: symplectic_euler", b_euler)
    else:
        notes.append(f"B's kernels not importable ({why})")

    xo, vo, fo = p.x0.copy(), p.v0.copy(), np.zeros_like(p.x0)

    def np_step() -> None:
        oracle.step(xo, vo, m.ring_ptr, m.ring_nbr, m.ring_rest, p.E, KD, p.inv_mass, H, fo, p.rows)

    timer.add("numpy", np_step, inner=max(1, inner // 20))

    peer = bench_warp_peer.load(p.x0, p.v0, m.ring_ptr, m.ring_nbr, m.ring_rest, p.E, KD, p.inv_mass, H)
    if peer is not None:
        def warp_run(x: np.ndarray, v: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
            q = bench_warp_peer.load(x, v, m.ring_ptr, m.ring_nbr, m.ring_rest, p.E, KD, p.inv_mass, H)
            assert q is not None
            q.run(k)
            return q.positions(), q.velocities()

        err["warp"] = check_against_oracle(p, warp_run)
        timer.add("warp", lambda: peer.run(1))
    else:
        notes.append(f"Warp CPU {bench_warp_peer.SKIPPED}")

    # Proposals: fused double-buffered pass (float64, float32), B's two passes with one reciprocal,
    # and a split per-spring / per-vertex pass that computes each spring's length once.
    csr = (m.ring_ptr, m.ring_nbr)

    def add_double_buffered(name: str, kernel: Callable, x0: np.ndarray, v0: np.ndarray, extra: tuple,
                            tail: tuple) -> None:
        buf = [x0.copy(), x0.copy(), v0.copy(), v0.copy()]

        def step() -> None:
            kernel(buf[0], buf[2], *extra, *tail, buf[1], buf[3])
            buf[0], buf[1], buf[2], buf[3] = buf[1], buf[0], buf[3], buf[2]

        def run(x: np.ndarray, v: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
            x, v = x.astype(x0.dtype), v.astype(v0.dtype)
            xo_, vo_ = np.empty_like(x), np.empty_like(v)
            for _ in range(k):
                kernel(x, v, *extra, *tail, xo_, vo_)
                x, v, xo_, vo_ = xo_, vo_, x, v
            return x.astype(np.float64), v.astype(np.float64)

        err[name] = check_against_oracle(p, run)
        timer.add(name, step)

    add_double_buffered("fused f64", fused_step_f64, p.x0, p.v0, (*csr, m.ring_rest, p.E),
                        (KD, p.inv_mass, H))
    add_double_buffered("fused f64 1 thread", fused_step_f64_serial, p.x0, p.v0, (*csr, m.ring_rest, p.E),
                        (KD, p.inv_mass, H))
    add_double_buffered("fused f32", fused_step_f32, p.x0.astype(np.float32), p.v0.astype(np.float32),
                        (*csr, m.ring_rest.astype(np.float32), p.E.astype(np.float32)),
                        (np.float32(KD), p.inv_mass.astype(np.float32), np.float32(H)))

    model, disc_state = disc_model_state(p)
    g = np.empty((model.n_springs, 5))
    if spring_b is not None:
        st = importlib.import_module("bubble_ros.core.effects.surface_tension")
        terms, f_film = np.zeros((model.n_springs, st.SPRING_TERMS)), np.zeros_like(p.x0)

        def b_film() -> None:       # the shipped film pass: each spring's root once, then the per-vertex gather
            st.film_spring_forces(p.x0, p.v0, model, model.rest_length, disc_state.thickness, disc_state.film_age,
                                  12.3, 10.0, KD, terms, f_film)

        timer.add("numba: film_spring_forces", b_film)

    def split_kernel(x, v, *rest):  # noqa: ANN001, ANN002
        split_spring_pass(x, v, model.spring_i, model.spring_j, model.rest_length, g)
        split_vertex_pass(x, v, *rest)

    add_double_buffered("split f64", split_kernel, p.x0, p.v0, (*csr, model.ring_spring, g, p.E),
                        (KD, p.inv_mass, H))

    if euler_b is not None:
        x2, v2, f2 = p.x0.copy(), p.v0.copy(), np.zeros_like(p.x0)

        def two_pass() -> None:
            f2[:] = 0.0
            spring_forces_recip(x2, v2, m.ring_ptr, m.ring_nbr, m.ring_rest, p.E, KD, f2)
            euler_b(x2, v2, f2, p.inv_mass, H)

        def two_pass_run(x: np.ndarray, v: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
            f = np.zeros_like(x)
            for _ in range(k):
                f[:] = 0.0
                spring_forces_recip(x, v, m.ring_ptr, m.ring_nbr, m.ring_rest, p.E, KD, f)
                euler_b(x, v, f, p.inv_mass, H)
            return x, v

        err["B + recip spring"] = check_against_oracle(p, two_pass_run)
        timer.add("B + recip spring", two_pass)

    timer.run(repeats)
    stepped = {"numpy": xo} | ({"numba": xb} if spring_b is not None else {})
    notes += [f"{k}: film became non-finite while timing" for k, a in stepped.items() if not np.isfinite(a).all()]
    ratios = {}
    if "numba" in timer.fns:
        ratios = {f"{k}/numba": timer.ratio(k, "numba") for k in timer.fns if k != "numba"}
    return Row(p.n, p.springs, p.nnz, {k: timer.median(k) for k in timer.fns}, err, notes, ratios,
               {k: timer.best(k) for k in timer.fns})


# ---------------------------------------------------------------- other effects through apply()
def disc_model_state(p: Problem):  # noqa: ANN201 - (Model, State)
    """Model/State of the benchmark disc (one attached film, rim kinematic), for effect apply()."""
    from bubble_ros.core.model import FilmState, Model, State

    m = p.mesh
    n = p.n
    src = p.rows
    dst = m.ring_nbr
    lower = src < dst
    si, sj = src[lower].astype(np.int32), dst[lower].astype(np.int32)
    key = si.astype(np.int64) * n + sj
    lo = np.minimum(src, dst).astype(np.int64) * n + np.maximum(src, dst)
    ring_spring = np.searchsorted(key, lo).astype(np.int32)
    tri = m.triangles
    vt_v = tri.ravel()
    order = np.argsort(vt_v, kind="stable")
    vt_tri = (order // 3).astype(np.int32)
    vt_ptr = np.zeros(n + 1, dtype=np.int32)
    vt_ptr[1:] = np.cumsum(np.bincount(vt_v, minlength=n))
    mass = np.full(n, MASS)
    model = Model(
        generation=0, triangles=tri, spring_i=si, spring_j=sj, rest_length=m.ring_rest[lower].copy(),
        ring_ptr=m.ring_ptr, ring_nbr=m.ring_nbr, ring_rest=m.ring_rest, ring_spring=ring_spring,
        vt_ptr=vt_ptr, vt_tri=vt_tri, mass=mass, inv_mass=p.inv_mass.copy(), boundary=m.boundary,
        boundary_wire=np.linspace(0.0, 1.0, m.boundary.shape[0], endpoint=False),
        film_offsets=np.array([0, n], dtype=np.int32), film_of_vertex=np.zeros(n, dtype=np.int32),
    )
    thickness = np.full(n, 1e-6)
    state = State(
        x=p.x0.copy(), v=p.v0.copy(), water=np.full(n, 1e-6 * 1e-5), thickness=thickness,
        air=np.zeros((n, 3)), alive=np.ones(n, dtype=bool),
        film_state=np.array([FilmState.ATTACHED], dtype=np.uint8), film_age=np.zeros(1),
        film_volume0=np.zeros(1),
    )
    return model, state



def _frame_and_substep(effect, model, state, ctl, forces) -> None:
    """One call of an effect's per-frame work plus, if it has one, its per-substep force."""
    effect.frame(model, state, ctl, forces, H)
    if effect.per_substep:
        effect.apply(model, state, ctl, forces, H)

def bench_effects(n_target: int, repeats: int, quick: bool) -> tuple[dict[str, float], list[str]]:
    """Median seconds per apply() of every effect module present, on the benchmark disc."""
    from bubble_ros.core.effects.base import EFFECT_MODULES, build_effect
    from bubble_ros.core.model import Control

    p = make_problem(n_target)
    model, state = disc_model_state(p)
    ctl = Control()
    forces = np.zeros_like(state.x)
    timer = Timer(inner=max(1, int((2e-3 if quick else 1e-2) / max(p.n * 2e-8, 1e-7))))
    notes: list[str] = []
    eff_dir = Path(__file__).resolve().parents[1] / "core" / "effects"
    for name, mod in EFFECT_MODULES.items():
        if not (eff_dir / f"{mod}.py").exists():
            continue
        try:
            eff = build_effect(name, {}, model)
            _frame_and_substep(eff, model, state, ctl, forces)
            timer.add(name, functools.partial(_frame_and_substep, eff, model, state, ctl, forces))
        except Exception as exc:  # noqa: BLE001 - a benchmark reports, it does not stop
            notes.append(f"{name}: {type(exc).__name__}: {exc}".splitlines()[0][:160])
    timer.run(repeats)
    notes += [f"median > 1.5 × best repeat (contention?): {k}" for k in timer.fns
              if timer.median(k) > 1.5 * timer.best(k)]
    return {k: timer.median(k) for k in timer.fns}, notes


# ---------------------------------------------------------------- scenes
def scene_control(scene: object, t: float) -> Control:
    """A blowing stroke: both wands sweep ±0.2 m forward (y) at 0.5 Hz from the tool's start tips."""
    from bubble_ros.core.model import Control

    tool = getattr(scene, "tool", None)
    left0 = np.asarray(getattr(tool, "left0", (-0.35, 0.0, 1.3)), dtype=np.float64)
    right0 = np.asarray(getattr(tool, "right0", (0.35, 0.0, 1.3)), dtype=np.float64)
    w = 2.0 * np.pi * 0.5
    dy = np.array([0.0, 0.2 * np.sin(w * t), 0.0])
    vy = np.array([0.0, 0.2 * w * np.cos(w * t), 0.0])
    return Control(left=left0 + dy, right=right0 + dy, left_velocity=vy, right_velocity=vy.copy())


def bench_spawn(only: set[str] | None = None, repeats: int = 3) -> list[str]:
    """Seconds to mesh each scene's first film at its Table 1 count (`tools.film_mesh`, what every respawn
    runs), as shipped (`tools._locate`) and with scipy's directed walk (`find_simplex`) for all the lifted points,
    the step that froze the simulator for seconds at new films in a profile (its cost varies by orders of
    magnitude between runs on the same points). Median of `repeats`."""
    from bubble_ros.core import tools
    from bubble_ros.core.scene import available_scenes, load_scene

    shipped = tools._locate

    def walk(tri, query):  # noqa: ANN001, ANN202 - the code before: scipy's walk for every point
        return tri.find_simplex(query)

    def timed(wire: np.ndarray, n: int, locate: Callable) -> float:
        tools._locate = locate
        try:
            samples = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                tools.film_mesh(wire, n)
                samples.append(time.perf_counter() - t0)
            return float(np.median(samples))
        finally:
            tools._locate = shipped

    out = ["| scene | wire | particles | mesh a new film (shipped) | with the directed walk | × faster |",
           "|---|---|---:|---:|---:|---:|"]
    for name in available_scenes():
        if only and name not in only:
            continue
        scene = load_scene(name)
        n = int(scene.tool.particles)
        wires = [("start", np.ascontiguousarray(tools.make_wire(scene.tool).points))]
        respawn = _respawn_wire(scene) if name == "default" else None
        if respawn is not None:
            wires.append(("first respawn", respawn))
        for label, wire in wires:
            a, b = timed(wire, n, shipped), timed(wire, n, walk)
            out.append(f"| {name} | {label} | {n} | {a * 1e3:.0f} ms | {b * 1e3:.0f} ms | {b / a:.0f}× |")
    return out


def _respawn_wire(scene: object) -> np.ndarray | None:
    """The wire the scene's own visitor has when its second film is meshed (after the first pinch-off)."""
    from bubble_ros.apps.render_scenes import wand_controls
    from bubble_ros.core import simulation, tools
    from bubble_ros.core.driver import SimulationDriver

    wires: list[np.ndarray] = []
    meshed = tools.film_mesh

    def recording(wire: np.ndarray, n_target: int) -> tools.FilmMesh:
        wires.append(np.array(wire))
        return meshed(wire, n_target)

    tools.film_mesh = recording      # build_film_model looks it up at call time
    try:
        sim = simulation.Simulation(scene)  # type: ignore[arg-type]
        driver = SimulationDriver(sim)
        for stamp, ctl, _ in wand_controls(scene):  # type: ignore[arg-type]
            driver.on_control(stamp, ctl)
            if len(wires) >= 2:
                return wires[1]
    finally:
        tools.film_mesh = meshed
    return None


def bench_scenes(frames: int, only: set[str] | None = None) -> tuple[list[str], list[str]]:
    """Per shipped scene: particles, substeps per frame, real-time factor with all its effects on."""
    try:
        from bubble_ros.core.scene import load_scene
        from bubble_ros.core.simulation import Simulation
    except Exception as exc:  # noqa: BLE001
        return [], [f"scenes skipped: core.scene/core.simulation not importable ({type(exc).__name__}: {exc})"]
    root = Path(__file__).resolve().parents[2] / "config" / "scenes"
    paths = [q for q in sorted(root.glob("*.yaml")) if not only or q.stem in only]
    if not paths:
        return [], [f"scenes skipped: no YAML under {root}"]
    lines = ["| scene | particles | springs | effects | substeps/frame | ms/frame | best ms/frame | real-time factor "
             "| RTF of best frame | costliest stages (mean ms/frame) |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    notes: list[str] = []
    for path in paths:
        try:
            scene = load_scene(str(path))
            sim = Simulation(scene)
            frame_dt = float(getattr(scene, "frame_dt", 0.02))
            sim.step(scene_control(scene, 0.0))  # JIT / first-frame set-up, not timed
            walls: list[float] = []
            subs: list[int] = []
            timings: dict[str, float] = {}
            for k in range(frames):
                ctl = scene_control(scene, (k + 1) * frame_dt)
                t0 = time.perf_counter()
                sim.step(ctl)
                walls.append(time.perf_counter() - t0)
                subs.append(_substeps_of(sim) or 0)
                for key, val in getattr(sim, "timings", {}).items():
                    if key != "total":
                        timings[key] = timings.get(key, 0.0) + val / frames
            wall = float(np.median(walls))
            model = getattr(sim, "model", None)
            n = model.n_particles if model is not None else -1
            s = model.n_springs if model is not None else -1
            top = ", ".join(f"{k} {v * 1e3:.1f}" for k, v in sorted(timings.items(), key=lambda kv: -kv[1])[:4])
            known = [q for q in subs if q is not None]
            sub = f"{int(np.median(known))} (max {max(known)})" if known else "?"
            n_eff = len(getattr(sim, "effects", []))
            lines.append(f"| {path.stem} | {n} | {s} | {n_eff} | {sub} | {wall * 1e3:.1f} | {min(walls) * 1e3:.1f} | "
                         f"{frame_dt / wall:.2f}× | {frame_dt / min(walls):.2f}× | {top} |")
        except Exception as exc:  # noqa: BLE001
            notes.append(f"{path.stem}: {type(exc).__name__}: {exc}".splitlines()[0][:200])
    return lines, notes


def _substeps_of(sim: object) -> int | None:
    """Substeps the simulator used in its last frame, if it exposes them."""
    for attr in ("substeps", "last_substeps", "n_substeps"):
        val = getattr(sim, attr, None)
        if isinstance(val, (int, np.integer)):
            return int(val)
    diag = getattr(sim, "diagnostics", None)
    if isinstance(diag, dict) and "substeps" in diag:
        return int(diag["substeps"])
    return None


# ---------------------------------------------------------------- report
def _fmt_t(t: float) -> str:
    return f"{t * 1e6:.0f} µs" if t >= 1e-5 else f"{t * 1e6:.1f} µs"


def format_tables(rows: list[Row], bw_dram: float, bw_ws: dict[int, float]) -> list[str]:
    """The main table (one row per size) and the variants table."""
    out = [
        "| particles | springs | numba step | best repeat | M springs/s | M CSR entries/s | numpy oracle "
        "| numba × numpy "
        "| Warp CPU | Warp ÷ numba | floor DRAM | numba ÷ floor | floor in-cache | numba ÷ floor in-cache "
        "| numba err vs oracle |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        p_bytes = step_bytes(r.n, r.nnz)
        floor, floor_ws = p_bytes / (bw_dram * 1e9), p_bytes / (bw_ws[r.n] * 1e9)
        t_nb = r.t.get("numba")
        t_np, t_wp, e_nb = r.t["numpy"], r.t.get("warp"), r.err.get("numba")
        if t_nb is None:
            nb = ["n/a"] * 4
            sp, wr, fr, fwr = "n/a", "n/a", "n/a", "n/a"
        else:
            nb = [_fmt_t(t_nb), _fmt_t(r.best["numba"]), f"{r.springs / t_nb / 1e6:.0f}", f"{r.nnz / t_nb / 1e6:.0f}"]
            sp = f"{r.ratio['numpy/numba']:.1f}×"
            wr = "n/a" if t_wp is None else f"{r.ratio['warp/numba']:.2f}"
            fr, fwr = f"{t_nb / floor:.1f}×", f"{t_nb / floor_ws:.1f}×"
        out.append(
            f"| {r.n} | {r.springs} | {nb[0]} | {nb[1]} | {nb[2]} | {nb[3]} | {_fmt_t(t_np)} | {sp} | "
            f"{'n/a' if t_wp is None else _fmt_t(t_wp)} | {wr} | {_fmt_t(floor)} | {fr} | {_fmt_t(floor_ws)} | {fwr} "
            f"| {f'{e_nb:.0e}' if e_nb is not None else 'n/a'} |"
        )
    out.append("")
    names = ["numba: zero f", "numba: spring_forces", "numba: film_spring_forces", "numba: symplectic_euler", "warp",
             "B + recip spring",
             "fused f64", "fused f64 1 thread", "split f64", "fused f32"]
    out.append("| particles | " + " | ".join(names) + " |")
    out.append("|---:|" + "---:|" * len(names))
    for r in rows:
        cells = []
        for k in names:
            if k not in r.t:
                cells.append("n/a")
                continue
            if k.startswith("numba:"):
                cells.append(_fmt_t(r.t[k]))
                continue
            rel = r.ratio.get(f"{k}/numba")
            gain = f", {1.0 / rel:.2f}× numba" if rel else ""
            e = r.err.get(k)
            es = f", err {e:.0e}" if e is not None else ""
            cells.append(f"{_fmt_t(r.t[k])} ({r.springs / r.t[k] / 1e6:.0f} M/s{gain}{es})")
        out.append(f"| {r.n} | " + " | ".join(cells) + " |")
    return out


def _loadavg() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "n/a"


def section_sizes(sizes: list[int], repeats: int, quick: bool, say: Callable[[str], None]) -> None:
    """Main and variants tables, with the DRAM bandwidth measured before and after."""
    dram = 128 * 2**20 if quick else 384 * 2**20
    bw = membw.measure(dram, repeats=3 if quick else 7)
    say(f"bandwidth (DRAM, {bw.footprint_bytes / 2**20:.0f} MiB): numpy copy {bw.numpy_copy:.1f}, numpy triad "
        f"{bw.numpy_triad:.1f}, numba triad 1 thread {bw.numba_triad_serial:.1f}, "
        f"{numba.get_num_threads()} threads {bw.numba_triad_parallel:.1f} GB/s (best {bw.best:.1f})")
    rows: list[Row] = []
    bw_ws: dict[int, float] = {}
    for n in sizes:
        row = bench_size(n, repeats, quick)
        rows.append(row)
        bw_ws[row.n] = membw.measure(step_bytes(row.n, row.nnz), repeats=5).best
        for note in row.notes:
            say(f"note ({row.n}): {note}")
        slow = [k for k in row.t if row.t[k] > 1.5 * row.best[k]]
        if slow:
            say(f"note ({row.n}): median > 1.5 × best repeat (contention from other processes?): {', '.join(slow)}")
        bad = {k: e for k, e in row.err.items() if not k.startswith("fused f32") and not e <= CHECK_RTOL}
        if bad:
            say(f"WARNING ({row.n}): disagrees with the numpy oracle: {bad}")
    bw_end = membw.measure(dram, repeats=3 if quick else 7)
    bw_best = max(bw.best, bw_end.best)
    say(f"bandwidth (DRAM) again after the sizes: best {bw_end.best:.1f} GB/s; the floor uses {bw_best:.1f} GB/s")
    say("in-cache bandwidth (triad at the step's footprint): "
        + ", ".join(f"{n}: {b:.0f} GB/s" for n, b in bw_ws.items()))
    say("")
    for line in format_tables(rows, bw_best, bw_ws):
        say(line)


def section_effects(sizes: list[int], repeats: int, quick: bool, say: Callable[[str], None]) -> None:
    """Per effect module present: seconds per apply() (one substep) on the benchmark disc."""
    say("Per effect, time per apply() (= per substep) on the benchmark disc, default parameters:")
    eff_rows: list[tuple[int, dict[str, float]]] = []
    eff_notes: list[str] = []
    for n in sizes:
        t, notes = bench_effects(n, repeats, quick)
        eff_rows.append((make_problem(n).n, t))
        eff_notes += [f"{n}: {x}" for x in notes]
    names = sorted({k for _, t in eff_rows for k in t})
    if names:
        say("| particles | " + " | ".join(names) + " |")
        say("|---:|" + "---:|" * len(names))
        for n, t in eff_rows:
            say(f"| {n} | " + " | ".join(_fmt_t(t[k]) if k in t else "n/a" for k in names) + " |")
    else:
        say("(no effect module builds with default parameters yet)")
    for note in sorted(set(eff_notes)):
        say(f"note: {note}")


def main(argv: list[str] | None = None) -> None:
    """Print the film-core speed tables (and optionally write them into docs/speed.md)."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="1000,10000,26000,100000")
    ap.add_argument("--quick", action="store_true", help="fewer, shorter repeats (noisy)")
    ap.add_argument("--repeats", type=int, default=None, help="interleaved repeats per size (default 9, quick 3)")
    ap.add_argument("--scene-frames", type=int, default=None, help="frames per scene (default 25, quick 5)")
    ap.add_argument("--sections", default="sizes,effects",
                    help="which tables to print (sizes,effects; 'scenes' and 'spawn' (new-film meshing) too on "
                         "request: bubble_scene_survey is the scene benchmark)")
    ap.add_argument("--scenes", default="", help="comma-separated scene names (default: all shipped)")
    ap.add_argument("--threads", type=int, default=None, help="numba threads (default: all cores)")
    ap.add_argument("--write-doc", action="store_true", help="replace the generated block of docs/speed.md")
    ap.add_argument("--doc-block", default="", help="name of the docs/speed.md block to replace (default: main)")
    args = ap.parse_args(argv)
    if args.threads:
        numba.set_num_threads(args.threads)
    repeats = args.repeats or (3 if args.quick else 9)
    frames = args.scene_frames or (5 if args.quick else 25)
    sizes = [int(q) for q in args.sizes.split(",") if q]
    sections = set(args.sections.split(","))
    lines: list[str] = []

    def say(text: str = "") -> None:
        print(text, flush=True)
        lines.append(text)

    say(f"numba {numba.__version__}, {numba.get_num_threads()} threads ({numba.threading_layer()}), "
        f"numpy {np.__version__}, warp-lang {bench_warp_peer.version() or 'not installed'}, "
        f"repeats {repeats}{' (quick)' if args.quick else ''}; load average at start {_loadavg()}")
    if "sizes" in sections:
        section_sizes(sizes, repeats, args.quick, say)
        say("")
    if "effects" in sections:
        section_effects(sizes, repeats, args.quick, say)
        say("")
    if "spawn" in sections:
        say("Meshing a new film (tools.film_mesh on each scene's starting wire, median of 3):")
        for line in bench_spawn(set(filter(None, args.scenes.split(",")))):
            say(line)
        say("")
    if "scenes" in sections:
        say(f"Shipped scenes, {frames} frames each, blowing stroke (both wands ±0.2 m in y at 0.5 Hz), "
            "medians per frame:")
        scene_lines, scene_notes = bench_scenes(frames, set(filter(None, args.scenes.split(","))))
        for line in scene_lines:
            say(line)
        for line in scene_notes:
            say(f"note: {line}")
        say("")
    say(f"load average at end {_loadavg()}")
    if args.write_doc:
        cmd = "bench_film " + " ".join(argv if argv is not None else sys.argv[1:])
        write_doc([f"`{cmd}`", "", *lines], args.doc_block)


def write_doc(lines: list[str], block: str = "", tool: str = "bench_film") -> None:
    """Replace this tool's (and block's) generated block of docs/speed.md."""
    replace_block(SPEED_DOC, lines, tool, block)

if __name__ == "__main__":
    main()
