"""Topology in one place: springs from triangles, CSR one-rings, films concatenated, compaction, pinch-off
(zipping a film into a bubble, filling its seam).

All vectorised numpy (sort/unique/bincount), no per-vertex Python loops, so 100k particles build fast.
Every function returns a new Model (generation bumped by the caller's argument) and a matching State.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from bubble_ros.core.errors import FilmError
from bubble_ros.core.geometry import film_volumes, update_thickness, voronoi_areas
from bubble_ros.core.model import FilmState, Model, State


def edges_of(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges (spring_i < spring_j, int32) of a triangle list, sorted by (i, j)."""
    if triangles.shape[0] == 0:
        return np.zeros(0, np.int32), np.zeros(0, np.int32)
    t = triangles.astype(np.int64)
    a = np.concatenate([t[:, 0], t[:, 1], t[:, 2]])
    b = np.concatenate([t[:, 1], t[:, 2], t[:, 0]])
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = np.unique(lo * (1 << 32) + hi)
    return (key >> 32).astype(np.int32), (key & 0xFFFFFFFF).astype(np.int32)


def ring_csr(n: int, spring_i: np.ndarray, spring_j: np.ndarray, rest: np.ndarray):
    """CSR one-ring (ring_ptr, ring_nbr, ring_rest, ring_spring) of n vertices, neighbours sorted per row."""
    s = np.arange(spring_i.shape[0], dtype=np.int64)
    src = np.concatenate([spring_i, spring_j]).astype(np.int64)
    dst = np.concatenate([spring_j, spring_i]).astype(np.int64)
    sid = np.concatenate([s, s])
    order = np.lexsort((dst, src))
    counts = np.bincount(src, minlength=n)
    ring_ptr = np.zeros(n + 1, np.int32)
    np.cumsum(counts, out=ring_ptr[1:])
    ring_spring = sid[order].astype(np.int32)
    return ring_ptr, dst[order].astype(np.int32), np.ascontiguousarray(rest[ring_spring], np.float64), ring_spring


def vertex_triangle_csr(n: int, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertex→triangle CSR (vt_ptr, vt_tri), triangles ascending within each vertex."""
    flat = triangles.reshape(-1).astype(np.int64)
    order = np.argsort(flat, kind="stable")
    vt_ptr = np.zeros(n + 1, np.int32)
    np.cumsum(np.bincount(flat, minlength=n), out=vt_ptr[1:])
    return vt_ptr, (order // 3).astype(np.int32)


def make_model(
    generation: int,
    triangles: np.ndarray,
    spring_i: np.ndarray,
    spring_j: np.ndarray,
    rest_length: np.ndarray,
    mass: np.ndarray,
    inv_mass: np.ndarray,
    boundary: np.ndarray,
    boundary_wire: np.ndarray,
    film_of_vertex: np.ndarray,
    n_films: int,
) -> Model:
    """Assemble a Model (CSR rings and film offsets derived); films must be consecutive vertex ranges."""
    n = int(mass.shape[0])
    if n and np.any(np.diff(film_of_vertex) < 0):
        raise FilmError("film_of_vertex must be non-decreasing (films are consecutive vertex ranges)")
    triangles = np.ascontiguousarray(triangles, np.int32).reshape(-1, 3)
    ring_ptr, ring_nbr, ring_rest, ring_spring = ring_csr(n, spring_i, spring_j, rest_length)
    vt_ptr, vt_tri = vertex_triangle_csr(n, triangles)
    film_offsets = np.zeros(n_films + 1, np.int32)
    np.cumsum(np.bincount(film_of_vertex, minlength=n_films)[:n_films], out=film_offsets[1:])
    return Model(
        generation=generation,
        triangles=triangles,
        spring_i=np.ascontiguousarray(spring_i, np.int32),
        spring_j=np.ascontiguousarray(spring_j, np.int32),
        rest_length=np.ascontiguousarray(rest_length, np.float64),
        ring_ptr=ring_ptr, ring_nbr=ring_nbr, ring_rest=ring_rest, ring_spring=ring_spring,
        vt_ptr=vt_ptr, vt_tri=vt_tri,
        mass=np.ascontiguousarray(mass, np.float64),
        inv_mass=np.ascontiguousarray(inv_mass, np.float64),
        boundary=np.ascontiguousarray(boundary, np.int32),
        boundary_wire=np.ascontiguousarray(boundary_wire, np.float64),
        film_offsets=film_offsets,
        film_of_vertex=np.ascontiguousarray(film_of_vertex, np.int32),
    )


def empty_model_state() -> tuple[Model, State]:
    """A Model/State with no particles and no films."""
    z_i = np.zeros(0, np.int32)
    z_f = np.zeros(0)
    model = make_model(0, np.zeros((0, 3), np.int32), z_i, z_i, z_f, z_f, z_f, z_i, z_f, z_i, 0)
    state = State(x=np.zeros((0, 3)), v=np.zeros((0, 3)), water=z_f.copy(), thickness=z_f.copy(),
                  air=np.zeros((0, 3)), alive=np.zeros(0, bool), film_state=np.zeros(0, np.uint8),
                  film_age=z_f.copy(), film_volume0=z_f.copy())
    state.area = z_f.copy()
    state.film_volume = z_f.copy()
    return model, state


def append_film(
    model: Model, state: State, generation: int, x: np.ndarray, triangles: np.ndarray, rest_length: np.ndarray,
    mass: np.ndarray, inv_mass: np.ndarray, water: np.ndarray, boundary: np.ndarray, boundary_wire: np.ndarray,
    spring_i: np.ndarray, spring_j: np.ndarray,
) -> tuple[Model, State]:
    """Append one new ATTACHED film (local vertex indices) after the existing films; the new film owns the wire."""
    off = model.n_particles
    n_new = x.shape[0]
    k = model.n_films
    new_model = make_model(
        generation,
        np.concatenate([model.triangles, triangles.astype(np.int32) + off]),
        np.concatenate([model.spring_i, spring_i + off]),
        np.concatenate([model.spring_j, spring_j + off]),
        np.concatenate([model.rest_length, rest_length]),
        np.concatenate([model.mass, mass]),
        np.concatenate([model.inv_mass, inv_mass]),
        boundary.astype(np.int32) + off,
        boundary_wire,
        np.concatenate([model.film_of_vertex, np.full(n_new, k, np.int32)]),
        k + 1,
    )
    new_state = state.appended(n_new, 1, x=x, water=water, film_state=np.array([FilmState.ATTACHED], np.uint8))
    return new_model, new_state


def compact(model: Model, state: State, generation: int,
            remap: np.ndarray | None = None) -> tuple[Model, State, np.ndarray]:
    """Drop dead vertices (state.alive False), their springs and triangles, and films left empty.

    Returns the new Model, State (re-indexed by State.remapped, the one place) and the old→new vertex index
    (-1 for dropped vertices).

    `remap` (optional, N) merges vertex i into remap[i] first (zipping); merged masses and water add up.
    Springs whose ends merge vanish; springs that become duplicates keep the first rest length.
    """
    n = model.n_particles
    alive = state.alive.copy()
    target = np.arange(n) if remap is None else remap.astype(np.int64)
    alive &= alive[target]
    merged = target != np.arange(n)
    alive[merged] = False
    keep = np.flatnonzero(alive)
    new_index = np.full(n, -1, np.int64)
    new_index[keep] = np.arange(keep.shape[0])
    idx = new_index[target]                     # old vertex -> new vertex (through the merge)
    idx[~(state.alive & state.alive[target])] = -1

    tri = idx[model.triangles]
    ok = np.all(tri >= 0, axis=1) & (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
    tri = tri[ok]
    si, sj = idx[model.spring_i], idx[model.spring_j]
    ok_s = (si >= 0) & (sj >= 0) & (si != sj)
    lo, hi = np.minimum(si, sj)[ok_s], np.maximum(si, sj)[ok_s]
    key, first = np.unique(lo * (1 << 32) + hi, return_index=True)
    rest = model.rest_length[ok_s][first]

    m_new = keep.shape[0]
    sources = np.flatnonzero(idx >= 0)
    mass = np.bincount(idx[sources], weights=model.mass[sources], minlength=m_new)
    inv_mass = np.where(model.inv_mass[keep] > 0.0, 1.0 / np.maximum(mass, 1e-300), 0.0)

    films_kept = np.unique(model.film_of_vertex[keep])
    film_new = np.full(max(model.n_films, 1), -1, np.int64)
    film_new[films_kept] = np.arange(films_kept.shape[0])
    b_idx = idx[model.boundary] if model.boundary.shape[0] else np.zeros(0, np.int64)
    b_ok = b_idx >= 0
    new_model = make_model(
        generation, tri, (key >> 32).astype(np.int32), (key & 0xFFFFFFFF).astype(np.int32), rest,
        mass, inv_mass, b_idx[b_ok], model.boundary_wire[b_ok],
        film_new[model.film_of_vertex[keep]].astype(np.int32), films_kept.shape[0],
    )
    new_state = state.remapped(keep, idx, films_kept)
    return new_model, new_state, idx


SLIVER_AREA = 0.25     # a fresh bubble's vertex with less Voronoi area than this × the film's median merges
MERGE_PASSES = 3       # rounds of that merging (a pass skips the rings of the vertices it merged)
STIFF_OUTLIER = 1.6    # ... and, once its seam is filled, one whose step-bound row exceeds this × the median
STIFF_PASSES = 6       # rounds of that (a merge can leave a neighbour the next outlier)
Stiffness = Callable[[Model, State], np.ndarray]     # per-vertex rows of the step bound (Simulation: the springs')


def nearest_merges(model: Model, x: np.ndarray, candidates: np.ndarray, order: np.ndarray) -> np.ndarray:
    """remap for `compact` merging each candidate vertex (ascending `order`) into its nearest neighbour. No vertex
    both merges and receives in one pass, and a merged vertex's ring waits for the next pass. Identity where
    nothing merges."""
    n = model.n_particles
    remap = np.arange(n)
    busy = np.zeros(n, bool)
    for i in candidates[np.argsort(order[candidates], kind="stable")]:
        ring = model.ring_nbr[model.ring_ptr[i]:model.ring_ptr[i + 1]]
        if busy[i] or ring.shape[0] == 0:
            continue
        remap[i] = int(ring[np.argmin(np.linalg.norm(x[ring] - x[i], axis=1))])
        busy[i] = busy[remap[i]] = True
        busy[ring] = True
    return remap


def small_vertex_merges(model: Model, x: np.ndarray, area: np.ndarray, film: int,
                        fraction: float = SLIVER_AREA) -> np.ndarray:
    """remap for `compact` merging each vertex of `film` whose Voronoi area is below `fraction` × the film's
    median into its nearest neighbour: the zipped seam's ends and slivers, light (little entrained air) and
    thick (E grows with thickness) particles whose ω² was 7–60× the film's median and set the whole frame's
    substeps. No vertex both merges and receives in one pass. Identity where nothing merges."""
    mine = model.film_of_vertex == film
    if not mine.any():
        return np.arange(model.n_particles)
    small = np.flatnonzero(mine & (area < fraction * float(np.median(area[mine]))))
    return nearest_merges(model, x, small, area)


def stiff_vertex_merges(model: Model, state: State, film: int, stiffness: Stiffness,
                        outlier: float = STIFF_OUTLIER) -> np.ndarray:
    """remap for `compact` merging each free vertex of `film` whose step-bound row (stiffness(model, state), e.g.
    E_i/m_i × its ring) exceeds `outlier` × the film's median into its nearest neighbour, stiffest first. After the
    seam is filled, a few thick, small seam vertices (valence 3–5, 0.3–0.7 × the median area, 3–9 × the median
    thickness) had 3–4 × the median row: they alone set every later frame of the bubble at 1.7 × the substeps."""
    mine = (model.film_of_vertex == film) & (model.inv_mass > 0.0)
    if not mine.any():
        return np.arange(model.n_particles)
    rows = stiffness(model, state)
    stiff = np.flatnonzero(mine & (rows > outlier * float(np.median(rows[mine]))))
    return nearest_merges(model, state.x, stiff, -rows)


def _merge_into(model: Model, state: State, generation: int, merges: np.ndarray, index: np.ndarray,
                film_vertex: int) -> tuple[Model, State, np.ndarray, int]:
    """compact with `merges`; the receivers' springs get rest = their length (no force from the merge); the
    old→new `index` follows, and so does the film of old vertex `film_vertex` (returned as the new film index)."""
    receivers = np.zeros(model.n_particles, bool)
    moved = merges != np.arange(model.n_particles)
    receivers[merges[moved]] = True
    new_model, new_state, step = compact(model, state, generation, remap=merges)
    got = np.zeros(new_model.n_particles, bool)
    got[step[receivers]] = True
    touch = got[new_model.spring_i] | got[new_model.spring_j]
    x = new_state.x
    new_model.rest_length[touch] = np.linalg.norm(x[new_model.spring_j[touch]] - x[new_model.spring_i[touch]], axis=1)
    new_model.ring_rest[:] = new_model.rest_length[new_model.ring_spring]
    index = np.where(index >= 0, step[np.maximum(index, 0)], -1)
    return new_model, new_state, index, int(new_model.film_of_vertex[step[merges[film_vertex]]])


def pinch_off(model: Model, state: State, k: int, generation: int, water_density: float,
              stiffness: Stiffness | None = None) -> tuple[Model, State, np.ndarray]:
    """Zip film k's boundary (vertex j with 2M-j) into a seam: the film becomes a closed, free BUBBLE with
    outward normals and its enclosed volume as film_volume0; the zipped band is topped up to the thickness the
    seam had on the wire (fill_seam). Its vertices with slivers of area merge into a neighbour first
    (small_vertex_merges), and once the seam is filled, those whose `stiffness` row is an outlier
    (stiff_vertex_merges; None: not done). Returns the new Model, State and the old→new index, as compact."""
    b = model.boundary
    n_b = b.shape[0]
    half = n_b // 2
    keep_side, drop_side = b[1:half], b[n_b - 1:half:-1]
    state.x[keep_side] = 0.5 * (state.x[keep_side] + state.x[drop_side])
    state.v[keep_side] = 0.5 * (state.v[keep_side] + state.v[drop_side])
    remap = np.arange(model.n_particles)
    remap[drop_side] = keep_side
    a, e = int(model.film_offsets[k]), int(model.film_offsets[k + 1])
    inv_mass = model.inv_mass.copy()
    inv_mass[a:e] = 1.0 / model.mass[a:e]
    seam = np.zeros(model.n_particles, bool)
    seam[b[: half + 1]] = True
    seam_thickness = state.thickness.copy()        # thickness the seam had on the wire (pair mean)
    seam_thickness[keep_side] = 0.5 * (state.thickness[keep_side] + state.thickness[drop_side])
    unzipped = dataclasses.replace(model, inv_mass=inv_mass, boundary=np.zeros(0, np.int32),
                                   boundary_wire=np.zeros(0))
    new_model, new_state, index = compact(unzipped, state, generation, remap=remap)
    lonely = np.diff(new_model.vt_ptr) == 0      # zipping can leave a vertex without triangles: drop it
    if lonely.any():
        new_state.alive[lonely] = False
        new_model, new_state, second = compact(new_model, new_state, generation)
        index = np.where(index >= 0, second[np.maximum(index, 0)], -1)
    def film_now() -> int:
        """Film k's index after the compactions (a bursting film's last, triangle-less particles may be gone)."""
        return int(new_model.film_of_vertex[index[a + int(np.argmax(index[a:e] >= 0))]])

    for _ in range(MERGE_PASSES):                # the seam's ends and slivers merge into a neighbour
        area = voronoi_areas(new_state.x, new_model.triangles, new_model.vt_ptr, new_model.vt_tri)
        merges = small_vertex_merges(new_model, new_state.x, area, film_now())
        moved = merges != np.arange(new_model.n_particles)
        if not moved.any():
            break
        receivers = np.zeros(new_model.n_particles, bool)
        receivers[merges[moved]] = True
        new_model, new_state, third = compact(new_model, new_state, generation, remap=merges)
        seam |= (index >= 0) & receivers[np.maximum(index, 0)]     # their springs get rest = length below
        index = np.where(index >= 0, third[np.maximum(index, 0)], -1)
    k = film_now()
    seam_old = np.flatnonzero(seam & (index >= 0))
    seam_idx = index[seam_old]
    seam_new = np.zeros(new_model.n_particles, bool)
    seam_new[seam_idx] = True
    touch = seam_new[new_model.spring_i] | seam_new[new_model.spring_j]
    x = new_state.x
    si, sj = new_model.spring_i[touch], new_model.spring_j[touch]
    new_model.rest_length[touch] = np.linalg.norm(x[sj] - x[si], axis=1)
    new_model.ring_rest[:] = new_model.rest_length[new_model.ring_spring]
    vol = film_volumes(x, new_model.triangles, new_model.film_of_vertex, new_model.n_films)[k]
    if vol < 0.0:
        mine = new_model.film_of_vertex[new_model.triangles[:, 0]] == k
        new_model.triangles[mine] = new_model.triangles[mine][:, [0, 2, 1]]
        vol = -vol
    band = np.zeros(new_model.n_particles, bool)      # the seam and its one ring: the zipped triangles
    band[si] = band[sj] = True
    before = np.zeros(new_model.n_particles)
    np.maximum.at(before, index[index >= 0], seam_thickness[index >= 0])
    band_idx = np.flatnonzero(band)
    fill_seam(new_model, new_state, band_idx, before[band_idx], water_density)
    for _ in range(STIFF_PASSES if stiffness is not None else 0):   # the filled seam's stiff outliers
        merges = stiff_vertex_merges(new_model, new_state, k, stiffness)   # type: ignore[arg-type]
        if np.array_equal(merges, np.arange(new_model.n_particles)):
            break
        anchor = int(np.flatnonzero(new_model.film_of_vertex == k)[0])
        new_model, new_state, index, k = _merge_into(new_model, new_state, generation, merges, index, anchor)
        new_state.area = voronoi_areas(new_state.x, new_model.triangles, new_model.vt_ptr, new_model.vt_tri)
        update_thickness(new_state.water, new_state.area, new_state.thickness)
        vol = abs(film_volumes(new_state.x, new_model.triangles, new_model.film_of_vertex, new_model.n_films)[k])
    new_state.film_state[k] = FilmState.BUBBLE
    new_state.film_volume0[k] = vol
    return new_model, new_state, index


def fill_seam(model: Model, state: State, seam: np.ndarray, thickness: np.ndarray, water_density: float) -> None:
    """Seam particles keep the liquid of the vertices merged into them; the zipped band is topped up
    from the wire's Plateau border to the thickness it had before pinch-off (its triangles are stretched)."""
    area = voronoi_areas(state.x, model.triangles, model.vt_ptr, model.vt_tri)
    water = np.maximum(state.water[seam], thickness * area[seam])
    extra = water - state.water[seam]
    state.water[seam] = water
    model.mass[seam] += water_density * extra
    free = model.inv_mass[seam] > 0.0
    model.inv_mass[seam[free]] = 1.0 / model.mass[seam[free]]
    state.area = area
    update_thickness(state.water, area, state.thickness)


def surface_pieces(n: int, triangles: np.ndarray) -> np.ndarray:
    """Vertex counts of the edge-connected pieces of a triangle mesh of n vertices, largest first (vertices in
    no triangle are no piece): a crack front crosses edges only, so it never reaches another piece."""
    si, sj = edges_of(triangles)
    graph = coo_matrix((np.ones(si.shape[0], np.int8), (si, sj)), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    used = np.zeros(n, bool)
    used[triangles.reshape(-1)] = True
    sizes = np.bincount(label[used])
    return np.sort(sizes[sizes > 0])[::-1]


def boundary_edge_count(triangles: np.ndarray) -> int:
    """Number of edges used by exactly one triangle (0 for a closed surface)."""
    if triangles.shape[0] == 0:
        return 0
    t = triangles.astype(np.int64)
    a = np.concatenate([t[:, 0], t[:, 1], t[:, 2]])
    b = np.concatenate([t[:, 1], t[:, 2], t[:, 0]])
    _, counts = np.unique(np.minimum(a, b) * (1 << 32) + np.maximum(a, b), return_counts=True)
    return int(np.sum(counts == 1))
