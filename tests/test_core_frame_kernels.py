"""The once-per-frame kernels (geometry, air inflow/transfer, drainage, the plausibility check, drag targets,
gravity) written as parallel gathers give the bits of the serial loops they replace, on one and two threads."""
from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import numba
import numpy as np
import pytest
from numba import njit
from scipy.spatial import ConvexHull, Delaunay

from bubble_ros.core.effects import air_drag, air_inflow, air_transfer, drainage, gravity
from bubble_ros.core.geometry import MeshGeometry, film_volumes, vertex_normals, voronoi_areas
from bubble_ros.core.model import Model
from bubble_ros.core.plausibility import CHECK_CHUNK, frame_extremes
from bubble_ros.core.topology import edges_of, make_model


# ------------------------------------------------------------------ the serial loops before (references)
@njit(cache=True)
def _old_voronoi_areas(x, triangles, vt_ptr, vt_tri):  # pragma: no cover - numba
    n = vt_ptr.shape[0] - 1
    out = np.zeros(n)
    for i in range(n):
        acc = 0.0
        for e in range(vt_ptr[i], vt_ptr[i + 1]):
            t = vt_tri[e]
            a, b, c = triangles[t, 0], triangles[t, 1], triangles[t, 2]
            if a == i:
                j, k = b, c
            elif b == i:
                j, k = c, a
            else:
                j, k = a, b
            pq0 = x[j, 0] - x[i, 0]
            pq1 = x[j, 1] - x[i, 1]
            pq2 = x[j, 2] - x[i, 2]
            pr0 = x[k, 0] - x[i, 0]
            pr1 = x[k, 1] - x[i, 1]
            pr2 = x[k, 2] - x[i, 2]
            qr0 = x[k, 0] - x[j, 0]
            qr1 = x[k, 1] - x[j, 1]
            qr2 = x[k, 2] - x[j, 2]
            c0 = pq1 * pr2 - pq2 * pr1
            c1 = pq2 * pr0 - pq0 * pr2
            c2 = pq0 * pr1 - pq1 * pr0
            cross = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
            if cross <= 0.0:
                continue
            area = 0.5 * cross
            dot_p = pq0 * pr0 + pq1 * pr1 + pq2 * pr2
            dot_q = -(pq0 * qr0 + pq1 * qr1 + pq2 * qr2)
            dot_r = pr0 * qr0 + pr1 * qr1 + pr2 * qr2
            if dot_p < 0.0:
                acc += 0.5 * area
            elif dot_q < 0.0 or dot_r < 0.0:
                acc += 0.25 * area
            else:
                lpq = pq0 * pq0 + pq1 * pq1 + pq2 * pq2
                lpr = pr0 * pr0 + pr1 * pr1 + pr2 * pr2
                acc += (lpr * dot_q / cross + lpq * dot_r / cross) / 8.0
        out[i] = acc
    return out


@njit(cache=True)
def _old_vertex_normals(x, triangles, vt_ptr, vt_tri):  # pragma: no cover - numba
    n = vt_ptr.shape[0] - 1
    out = np.zeros((n, 3))
    for i in range(n):
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for e in range(vt_ptr[i], vt_ptr[i + 1]):
            t = vt_tri[e]
            a, b, c = triangles[t, 0], triangles[t, 1], triangles[t, 2]
            u0 = x[b, 0] - x[a, 0]
            u1 = x[b, 1] - x[a, 1]
            u2 = x[b, 2] - x[a, 2]
            w0 = x[c, 0] - x[a, 0]
            w1 = x[c, 1] - x[a, 1]
            w2 = x[c, 2] - x[a, 2]
            s0 += u1 * w2 - u2 * w1
            s1 += u2 * w0 - u0 * w2
            s2 += u0 * w1 - u1 * w0
        norm = np.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
        if norm > 0.0:
            out[i, 0] = s0 / norm
            out[i, 1] = s1 / norm
            out[i, 2] = s2 / norm
    return out


@njit(cache=True)
def _old_inflow_air(x, indices, left, right, vl, vr, scale, cap, out):  # pragma: no cover - numba
    for k in range(indices.shape[0]):
        i = indices[k]
        dl = math.sqrt((x[i, 0] - left[0]) ** 2 + (x[i, 1] - left[1]) ** 2 + (x[i, 2] - left[2]) ** 2)
        dr = math.sqrt((x[i, 0] - right[0]) ** 2 + (x[i, 1] - right[1]) ** 2 + (x[i, 2] - right[2]) ** 2)
        wl = scale / (dl + 1.0)
        wr = scale / (dr + 1.0)
        for d in range(3):
            out[k, d] = wl * vl[d] + wr * vr[d]
        speed = math.sqrt(out[k, 0] ** 2 + out[k, 1] ** 2 + out[k, 2] ** 2)
        if speed > cap:
            for d in range(3):
                out[k, d] *= cap / speed


@njit(cache=True)
def _old_transfer_air(x, air, ring_ptr, ring_nbr, alive, lambda_air, decay, out):  # pragma: no cover - numba
    for j in range(x.shape[0]):
        sx = 0.0
        sy = 0.0
        sz = 0.0
        wsum = 0.0
        if alive[j]:
            for k in range(ring_ptr[j], ring_ptr[j + 1]):
                i = ring_nbr[k]
                if not alive[i]:
                    continue
                ax = air[i, 0]
                ay = air[i, 1]
                az = air[i, 2]
                an = math.sqrt(ax * ax + ay * ay + az * az)
                if an == 0.0:
                    continue
                dx = x[j, 0] - x[i, 0]
                dy = x[j, 1] - x[i, 1]
                dz = x[j, 2] - x[i, 2]
                dn = math.sqrt(dx * dx + dy * dy + dz * dz)
                if dn == 0.0:
                    continue
                a_dir = (dx * ax + dy * ay + dz * az) / (dn * an)
                if a_dir > lambda_air:
                    sx += a_dir * ax
                    sy += a_dir * ay
                    sz += a_dir * az
                    wsum += a_dir
        if wsum > 0.0:
            out[j, 0] = decay * (sx / wsum)
            out[j, 1] = decay * (sy / wsum)
            out[j, 2] = decay * (sz / wsum)
        else:
            out[j, 0] = 0.0
            out[j, 1] = 0.0
            out[j, 2] = 0.0


@njit(cache=True)
def _old_choose_outflow(x, water, thickness, ring_ptr, ring_nbr, alive, g, law_lubrication, paper_rate, lub_coeff,
                        h, target, out):  # pragma: no cover - numba
    gn = math.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
    for i in range(x.shape[0]):
        target[i] = -1
        out[i] = 0.0
        if not alive[i] or water[i] <= 0.0 or thickness[i] <= 0.0:
            continue
        best = 0.0
        best_len = 1.0
        for k in range(ring_ptr[i], ring_ptr[i + 1]):
            j = ring_nbr[k]
            if not alive[j]:
                continue
            dx = x[j, 0] - x[i, 0]
            dy = x[j, 1] - x[i, 1]
            dz = x[j, 2] - x[i, 2]
            length = math.sqrt(dx * dx + dy * dy + dz * dz)
            if length <= 0.0:
                continue
            d = (dx * g[0] + dy * g[1] + dz * g[2]) / (length * gn)
            if d > best:
                best = d
                best_len = length
                target[i] = j
        if target[i] < 0:
            continue
        e = thickness[i]
        if law_lubrication:
            rate = lub_coeff * best * e * e / best_len
        else:
            rate = paper_rate * best / e
        out[i] = water[i] * (1.0 - math.exp(-rate * h))


@njit(cache=True)
def _old_gather_water(water, thickness, ring_ptr, ring_nbr, target, out, new_water, new_thickness):  # pragma: no cover
    for j in range(water.shape[0]):
        w = water[j] - out[j]
        for k in range(ring_ptr[j], ring_ptr[j + 1]):
            i = ring_nbr[k]
            if target[i] == j:
                w += out[i]
        new_water[j] = w
        if water[j] > 0.0:
            new_thickness[j] = thickness[j] * (w / water[j])
        else:
            new_thickness[j] = thickness[j]


@njit(cache=True)
def _old_frame_extremes(x, v, inv_mass, alive, ring_ptr, ring_nbr, ring_rest):  # pragma: no cover - numba
    finite = True
    vmax = 0.0
    smax = 0.0
    for i in range(x.shape[0]):
        for c in range(3):
            if not (math.isfinite(x[i, c]) and math.isfinite(v[i, c])):
                finite = False
        if not alive[i]:
            continue
        if inv_mass[i] > 0.0:
            s = math.sqrt(v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1] + v[i, 2] * v[i, 2])
            if s > vmax or not math.isfinite(s):
                vmax = s if math.isfinite(s) else math.inf
        for p in range(ring_ptr[i], ring_ptr[i + 1]):
            j = ring_nbr[p]
            if not alive[j] or ring_rest[p] <= 0.0:
                continue
            dx = x[j, 0] - x[i, 0]
            dy = x[j, 1] - x[i, 1]
            dz = x[j, 2] - x[i, 2]
            r = math.sqrt(dx * dx + dy * dy + dz * dz) / ring_rest[p]
            if r > smax or not math.isfinite(r):
                smax = r if math.isfinite(r) else math.inf
    return vmax, smax, finite


# ------------------------------------------------------------------ a two-film mesh with every special case
def _two_films(seed: int = 5) -> tuple[Model, np.ndarray, np.random.Generator]:
    """A lifted Delaunay sheet (obtuse triangles, film 0, border kinematic) and a Fibonacci sphere (film 1) with
    a zero-area triangle and a vertex in no triangle: more vertices than a plausibility chunk."""
    rng = np.random.default_rng(seed)
    p = rng.random((2600, 2))
    sheet = Delaunay(p).simplices.astype(np.int32)
    xs = np.column_stack([p, 0.05 * np.sin(6.0 * p[:, 0]) * np.cos(5.0 * p[:, 1])])
    k = np.arange(500) + 0.5
    phi, z = np.pi * (1 + 5 ** 0.5) * k, 1 - 2 * k / 500
    r = np.sqrt(1 - z * z)
    xb = 0.2 * np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1) + np.array([2.0, 0.0, 0.5])
    ball = ConvexHull(xb).simplices.astype(np.int32)
    centre = xb[ball].mean(axis=1) - np.array([2.0, 0.0, 0.5])
    outward = np.cross(xb[ball[:, 1]] - xb[ball[:, 0]], xb[ball[:, 2]] - xb[ball[:, 0]])
    flip = np.einsum("ij,ij->i", outward, centre) < 0
    ball[flip] = ball[flip][:, [0, 2, 1]]
    line = np.array([[3.0, 0.0, 0.0], [3.1, 0.0, 0.0], [3.2, 0.0, 0.0], [4.0, 4.0, 4.0]])   # collinear + isolated
    n0, n1 = xs.shape[0], xb.shape[0]
    x = np.ascontiguousarray(np.concatenate([xs, xb, line]))
    tri = np.concatenate([sheet, ball + n0, np.array([[n0 + n1, n0 + n1 + 1, n0 + n1 + 2]], np.int32)])
    si, sj = edges_of(tri)
    rest = np.linalg.norm(x[sj] - x[si], axis=1) * rng.uniform(0.8, 1.2, si.shape[0])
    n = x.shape[0]
    border = np.flatnonzero((p.min(axis=1) < 0.02) | (p.max(axis=1) > 0.98)).astype(np.int32)
    inv_mass = np.ones(n)
    inv_mass[border] = 0.0
    film = np.concatenate([np.zeros(n0, np.int32), np.ones(n - n0, np.int32)])
    model = make_model(0, tri, si, sj, rest, np.full(n, 1e-6), inv_mass, border, np.linspace(0, 1, border.shape[0],
                       endpoint=False), film, 2)
    return model, x, rng


@pytest.fixture(scope="module")
def mesh() -> tuple[Model, np.ndarray, np.random.Generator]:
    return _two_films()


def _thread_counts() -> list[int]:
    return [1, 2] if numba.config.NUMBA_NUM_THREADS >= 2 else [1]


@pytest.fixture(params=_thread_counts())
def threads(request: pytest.FixtureRequest) -> Iterator[int]:
    """Each test on one and (if numba has them) two threads."""
    old = numba.get_num_threads()
    numba.set_num_threads(request.param)
    yield request.param
    numba.set_num_threads(old)


def _same(*pairs: tuple[np.ndarray, np.ndarray]) -> None:
    for new, old in pairs:
        new, old = np.asarray(new), np.asarray(old)
        assert new.shape == old.shape and new.dtype == old.dtype
        assert new.tobytes() == old.tobytes()


def _alive(n: int, rng: np.random.Generator) -> np.ndarray:
    """About 5 % dead particles."""
    return rng.random(n) > 0.05


# ------------------------------------------------------------------ tests
def test_one_pass_geometry_gives_the_bits_of_the_per_vertex_loops(mesh, threads):
    model, x, rng = mesh
    xj = x.copy()
    xj[:-4] += rng.normal(0.0, 1e-3, (x.shape[0] - 4, 3))          # the collinear and isolated ones stay
    geometry = MeshGeometry(model.triangles, model.vt_ptr, model.vt_tri, model.film_of_vertex, model.n_films)
    area, normal, volume = geometry.compute(xj)
    old_area = _old_voronoi_areas(xj, model.triangles, model.vt_ptr, model.vt_tri)
    _same((area, old_area), (normal, _old_vertex_normals(xj, model.triangles, model.vt_ptr, model.vt_tri)),
          (volume, film_volumes(xj, model.triangles, model.film_of_vertex, model.n_films)),
          (voronoi_areas(xj, model.triangles, model.vt_ptr, model.vt_tri), old_area),
          (vertex_normals(xj, model.triangles, model.vt_ptr, model.vt_tri), normal))
    assert area[-1] == 0.0 and np.all(normal[-1] == 0.0)          # the vertex in no triangle
    assert np.all(area[-4:-1] == 0.0)                             # the zero-area triangle adds nothing
    assert volume[1] == pytest.approx(4.0 / 3.0 * np.pi * 0.2 ** 3, rel=0.02)


def _sparse_air(n: int, rng: np.random.Generator) -> np.ndarray:
    air = rng.normal(0.0, 0.3, (n, 3))
    air[rng.random(n) > 0.3] = 0.0
    return air


def test_inflow_kernel_gives_the_bits_of_the_serial_loop_and_masked_add(mesh, threads):
    model, x, rng = mesh
    alive = _alive(model.n_particles, rng)
    target = air_inflow.end_particles(model) | (rng.random(model.n_particles) > 0.5)
    attached = np.array([True, False])
    left, right = np.array([0.1, 0.2, 0.3]), np.array([0.9, 0.2, 0.3])
    vl, vr = np.array([0.0, 1.0, 0.2]), np.array([0.1, 0.8, 0.0])
    for scale, cap in ((-0.2, 1.0), (-50.0, 0.5)):                # uncapped and capped
        base = rng.normal(0.0, 0.1, (model.n_particles, 3))
        ref_air = np.zeros((model.n_particles, 3))
        _old_inflow_air(x, np.arange(model.n_particles), left, right, vl, vr, scale, cap, ref_air)
        ref = base.copy()
        mask = target & attached[model.film_of_vertex] & alive
        ref[mask] += ref_air[mask]
        air, out = np.zeros_like(ref_air), base.copy()
        air_inflow.add_inflow_air(x, target, model.film_of_vertex, attached, alive, left, right, vl, vr, scale, cap,
                                  air, out)
        _same((air, ref_air), (out, ref))
        ends = np.asarray(model.boundary, np.int64)
        seed = np.zeros((ends.shape[0], 3))
        air_inflow.inflow_air(x, ends, left, right, vl, vr, scale, cap, seed)
        _same((seed, ref_air[ends]))


def test_transfer_kernels_give_the_bits_of_the_serial_gather_and_masked_add(mesh, threads):
    model, x, rng = mesh
    alive = _alive(model.n_particles, rng)
    air = _sparse_air(model.n_particles, rng)
    feels = model.inv_mass > 0.0
    attached = np.array([True, False])
    ref = np.empty_like(air)
    _old_transfer_air(x, air, model.ring_ptr, model.ring_nbr, alive, 0.3, 0.97, ref)
    out = np.empty_like(air)
    air_transfer.transfer_air(x, air, model.ring_ptr, model.ring_nbr, alive, 0.3, 0.97, out)
    _same((out, ref))
    base = rng.normal(0.0, 0.1, air.shape)
    ref_velocity = base.copy()
    mask = feels & attached[model.film_of_vertex] & alive
    ref_velocity[mask] += 1.7 * ref[mask]
    velocity, out = base.copy(), np.empty_like(air)
    air_transfer.transfer_and_add_air(x, air, model.ring_ptr, model.ring_nbr, alive, 0.3, 0.97, 1.7, feels,
                                      model.film_of_vertex, attached, out, velocity)
    _same((out, ref), (velocity, ref_velocity))
    assert np.count_nonzero(out) > 0 and np.count_nonzero(velocity != base) > 0


@pytest.mark.parametrize("lubrication", [False, True])
def test_drainage_kernels_give_the_bits_of_the_serial_passes(mesh, threads, lubrication):
    model, x, rng = mesh
    n = model.n_particles
    alive = _alive(n, rng)
    water = rng.uniform(1e-12, 1e-10, n)
    water[rng.random(n) < 0.2] = 0.0                              # dry particles, some of which receive water
    thickness = np.where(water > 0.0, rng.uniform(1e-7, 2e-6, n), 0.0)
    g = np.array([0.0, -3.0, -9.0])
    args = (x, water, thickness, model.ring_ptr, model.ring_nbr, alive, g, lubrication, 2e-6, 3e6, 0.02)
    ref_target, ref_out = np.empty(n, np.int32), np.empty(n)
    _old_choose_outflow(*args, ref_target, ref_out)
    target, out = np.empty(n, np.int32), np.empty(n)
    drainage.choose_outflow(*args, target, out)
    _same((target, ref_target), (out, ref_out))
    ref_water, ref_thickness = np.empty(n), np.empty(n)
    _old_gather_water(water, thickness, model.ring_ptr, model.ring_nbr, target, out, ref_water, ref_thickness)
    ref_received = (water <= 0.0) & (ref_water > 0.0)
    new_water, new_thickness, received = np.empty(n), np.empty(n), np.empty(n, np.bool_)
    count = drainage.gather_water(water, thickness, model.ring_ptr, model.ring_nbr, target, out, new_water,
                                  new_thickness, received)
    _same((new_water, ref_water), (new_thickness, ref_thickness), (received, ref_received))
    w, th = water.copy(), thickness.copy()                        # in place, as the effect runs it
    assert drainage.gather_water(w, th, model.ring_ptr, model.ring_nbr, target, out, w, th, received) == count
    _same((w, ref_water), (th, ref_thickness), (received, ref_received))
    assert count == int(ref_received.sum()) > 0


def test_frame_check_gives_the_extremes_of_the_serial_loop_in_any_chunk(mesh, threads):
    model, x, rng = mesh
    assert model.n_particles > 2 * CHECK_CHUNK
    alive = _alive(model.n_particles, rng)
    xs, v = x + rng.normal(0.0, 2e-3, x.shape), rng.normal(0.0, 0.5, x.shape)
    args = (model.inv_mass, alive, model.ring_ptr, model.ring_nbr, model.ring_rest)
    cases: list[Callable[[np.ndarray, np.ndarray], None]] = [
        lambda xc, vc: None,
        lambda xc, vc: vc.__setitem__((CHECK_CHUNK + 7, 1), np.inf),       # an infinite speed in chunk 2
        lambda xc, vc: xc.__setitem__((2 * CHECK_CHUNK - 1, 0), np.nan),   # a NaN position at a chunk's end
        lambda xc, vc: xc.__setitem__((5, 2), 1e3),                         # one edge stretched a lot
    ]
    for change in cases:
        xc, vc = xs.copy(), v.copy()
        change(xc, vc)
        new = frame_extremes(xc, vc, *args)
        old = _old_frame_extremes(xc, vc, *args)
        assert new[2] == old[2]
        _same((np.array(new[:2]), np.array(old[:2])))


def test_drag_targets_and_gravity_are_the_same_on_one_and_two_threads(mesh):
    model, x, rng = mesh
    n = model.n_particles
    alive = _alive(n, rng)
    area = rng.uniform(1e-6, 1e-4, n)
    air = rng.normal(0.0, 1.0, (n, 3))

    def drag() -> np.ndarray:
        target, quadratic, active = np.empty((n, 3)), np.empty(n), np.empty(n, np.bool_)
        air_drag.drag_targets(alive, model.inv_mass, area, air, model.film_of_vertex, np.array([True, False]), 0.7,
                              np.array([0.1, 0.0, 0.0]), 0.72, target, quadratic, active)
        return np.concatenate([target.ravel(), quadratic, active.astype(float)])

    def weight() -> np.ndarray:
        f = np.full((n, 3), 0.5)
        gravity.gravity_forces(model.mass, model.inv_mass, np.array([0.0, 0.0, -9.81]), f)
        return f

    old = numba.get_num_threads()
    try:
        for fn in (drag, weight):
            numba.set_num_threads(1)
            one = fn()
            numba.set_num_threads(max(_thread_counts()))
            _same((fn(), one))
    finally:
        numba.set_num_threads(old)


def _numpy_slerp_on_loop(wire: np.ndarray, u: np.ndarray) -> np.ndarray:
    """tools.slerp_on_loop as it was written in numpy (the reference of its numba loop)."""
    w = wire.shape[0]
    c = wire.mean(axis=0)
    s = np.mod(u, 1.0) * w
    i = np.minimum(np.floor(s).astype(np.int64), w - 1)
    t = (s - i)[:, None]
    a, b = wire[i] - c, wire[(i + 1) % w] - c
    ra, rb = np.linalg.norm(a, axis=1, keepdims=True), np.linalg.norm(b, axis=1, keepdims=True)
    ok = (ra[:, 0] > 1e-12) & (rb[:, 0] > 1e-12)
    ua, ub = a / np.where(ok[:, None], ra, 1.0), b / np.where(ok[:, None], rb, 1.0)
    omega = np.arccos(np.clip(np.sum(ua * ub, axis=1, keepdims=True), -1.0, 1.0))
    sin_o = np.sin(omega)
    small = (sin_o[:, 0] < 1e-6) | ~ok
    sin_safe = np.where(small[:, None], 1.0, sin_o)
    direction = (np.sin((1.0 - t) * omega) * ua + np.sin(t * omega) * ub) / sin_safe
    slerped = c + direction * ((1.0 - t) * ra + t * rb)
    return np.where(small[:, None], c + (1.0 - t) * a + t * b, slerped)


@pytest.mark.parametrize("seed", range(6))
def test_boundary_slerp_gives_the_bits_of_its_numpy_form(seed):
    from bubble_ros.core.errors import FilmError
    from bubble_ros.core.tools import slerp_on_loop

    rng = np.random.default_rng(seed)
    for trial in range(60):
        w = int(rng.integers(3, 300))
        th = np.sort(rng.uniform(0.0, 2.0 * np.pi, w)) if trial % 3 else np.linspace(0.0, 2.0 * np.pi, w,
                                                                                      endpoint=False)
        r = rng.uniform(0.1, 1.0) * (1.0 + 0.3 * rng.standard_normal(w) * (trial % 2))
        wire = np.stack([r * np.cos(th), r * np.sin(th), 0.1 * rng.standard_normal(w)], 1) + rng.normal(0, 1, 3)
        if trial % 7 == 0:
            wire[: w // 2] = wire[0]                 # repeated points: straight pieces and zero-length segments
        if trial % 11 == 0:
            wire[w // 3] = wire.mean(axis=0)         # a wire point on the centroid (the lerp branch)
        u = rng.uniform(-0.1, 1.1, int(rng.integers(1, 500)))
        u[: u.shape[0] // 3] = np.arange(u.shape[0] // 3) / w        # exactly on wire points
        _same((slerp_on_loop(wire, u), _numpy_slerp_on_loop(wire, u)))
    assert slerp_on_loop(np.zeros((0, 3)), np.zeros(0)).shape == (0, 3)
    with pytest.raises(FilmError):
        slerp_on_loop(np.zeros((0, 3)), np.zeros(2))
