"""Topology in one place: springs from triangles, CSR one-rings, films concatenated, compaction, zipping.

All vectorised numpy (sort/unique/bincount), no per-vertex Python loops, so 100k particles build fast.
Every function returns a new Model (generation bumped by the caller's argument) and a matching State.
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from bubble_ros.core.errors import FilmError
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
    new_state = State(
        x=np.concatenate([state.x, x]),
        v=np.concatenate([state.v, np.zeros((n_new, 3))]),
        water=np.concatenate([state.water, water]),
        thickness=np.concatenate([state.thickness, np.zeros(n_new)]),
        air=np.concatenate([state.air, np.zeros((n_new, 3))]),
        alive=np.concatenate([state.alive, np.ones(n_new, bool)]),
        film_state=np.concatenate([state.film_state, np.array([FilmState.ATTACHED], np.uint8)]),
        film_age=np.concatenate([state.film_age, [0.0]]),
        film_volume0=np.concatenate([state.film_volume0, [0.0]]),
        time=state.time,
        film_burst_deadline=np.concatenate([state.film_burst_deadline, [0.0]]),
    )
    _carry_extras(state, new_state, np.arange(off), n_new, kept_films=np.arange(k), n_new_films=1)
    return new_model, new_state


def _carry_extras(old: State, new: State, kept: np.ndarray, n_new: int, kept_films: np.ndarray,
                  n_new_films: int) -> None:
    """Copy per-frame geometry and droplets of kept vertices/films into new (new entries zero)."""
    pad = np.zeros(n_new)
    new.area = np.concatenate([old.area[kept] if old.area.shape[0] else np.zeros(kept.shape[0]), pad])
    nrm = old.normal[kept] if old.normal.shape[0] else np.zeros((kept.shape[0], 3))
    new.normal = np.concatenate([nrm, np.zeros((n_new, 3))])
    vol = old.film_volume[kept_films] if old.film_volume.shape[0] else np.zeros(kept_films.shape[0])
    new.film_volume = np.concatenate([vol, np.zeros(n_new_films)])
    new.droplet_x, new.droplet_v, new.droplet_r = old.droplet_x, old.droplet_v, old.droplet_r


def compact(model: Model, state: State, generation: int,
            remap: np.ndarray | None = None) -> tuple[Model, State, np.ndarray]:
    """Drop dead vertices (state.alive False), their springs and triangles, and films left empty.

    Returns the new Model, State and the old→new vertex index (-1 for dropped vertices).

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
    water = np.bincount(idx[sources], weights=state.water[sources], minlength=m_new)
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
    new_state = State(
        x=state.x[keep].copy(), v=state.v[keep].copy(), water=water,
        thickness=state.thickness[keep].copy(), air=state.air[keep].copy(), alive=np.ones(m_new, bool),
        film_state=state.film_state[films_kept].copy(), film_age=state.film_age[films_kept].copy(),
        film_volume0=state.film_volume0[films_kept].copy(), time=state.time,
        film_burst_deadline=state.film_burst_deadline[films_kept].copy(),
    )
    _carry_extras(state, new_state, keep, 0, kept_films=films_kept, n_new_films=0)
    return new_model, new_state, idx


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
