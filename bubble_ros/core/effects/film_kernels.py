"""Small per-vertex mesh kernels and parameter checks shared by the air, drainage, bursting and collision effects.

Kept here (not in core/geometry.py, owned by another engineer) so these effects have no build-order dependency.
Every kernel is a per-vertex gather over the vertex→triangle CSR and skips dead particles.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from enum import Enum
from typing import Any

import numpy as np
from numba import njit

from bubble_ros.core.errors import FilmError


@njit(cache=True)
def vertex_area_vectors(x, triangles, vt_ptr, vt_tri, alive, area_vec, area):
    """area_vec_i = (1/3) Σ_t A_t n_t over live incident triangles (= ∂V/∂x_i on a closed mesh); area_i = Σ_t A_t/3."""
    n = x.shape[0]
    for i in range(n):
        ax = 0.0
        ay = 0.0
        az = 0.0
        a = 0.0
        if alive[i]:
            for k in range(vt_ptr[i], vt_ptr[i + 1]):
                t = vt_tri[k]
                p = triangles[t, 0]
                q = triangles[t, 1]
                r = triangles[t, 2]
                if not (alive[p] and alive[q] and alive[r]):
                    continue
                ux = x[q, 0] - x[p, 0]
                uy = x[q, 1] - x[p, 1]
                uz = x[q, 2] - x[p, 2]
                wx = x[r, 0] - x[p, 0]
                wy = x[r, 1] - x[p, 1]
                wz = x[r, 2] - x[p, 2]
                cx = uy * wz - uz * wy
                cy = uz * wx - ux * wz
                cz = ux * wy - uy * wx
                ax += cx / 6.0
                ay += cy / 6.0
                az += cz / 6.0
                a += math.sqrt(cx * cx + cy * cy + cz * cz) / 6.0
        area_vec[i, 0] = ax
        area_vec[i, 1] = ay
        area_vec[i, 2] = az
        area[i] = a


@njit(cache=True)
def film_signed_volumes(x, triangles, film_of_vertex, alive, n_films):
    """Signed enclosed volume per film, Σ_t (x_p · (x_q × x_r)) / 6 over live triangles (serial, fixed order)."""
    vol = np.zeros(n_films)
    for t in range(triangles.shape[0]):
        p = triangles[t, 0]
        q = triangles[t, 1]
        r = triangles[t, 2]
        if not (alive[p] and alive[q] and alive[r]):
            continue
        cx = x[q, 1] * x[r, 2] - x[q, 2] * x[r, 1]
        cy = x[q, 2] * x[r, 0] - x[q, 0] * x[r, 2]
        cz = x[q, 0] * x[r, 1] - x[q, 1] * x[r, 0]
        vol[film_of_vertex[p]] += (x[p, 0] * cx + x[p, 1] * cy + x[p, 2] * cz) / 6.0
    return vol


def check_range(field_name: str, value: float, low: float, high: float) -> float:
    """Return value as float, or raise FilmError naming the field and its allowed closed range."""
    v = float(value)
    if not (math.isfinite(v) and low <= v <= high):
        raise FilmError(f"{field_name} = {value!r} is outside the allowed range [{low}, {high}]")
    return v


def reject_unknown(effect: str, params: Mapping[str, Any], known: set[str]) -> None:
    """Raise FilmError if a scene gives a parameter the effect does not know."""
    unknown = sorted(set(params) - known)
    if unknown:
        raise FilmError(f"{effect}: unknown parameter(s) {unknown}; known: {sorted(known)}")


def parse_enum(field_name: str, value: Any, enum_type: type[Enum]) -> Any:
    """Accept an enum member or its name (case-insensitive, as written in YAML)."""
    if isinstance(value, enum_type):
        return value
    try:
        return enum_type[str(value).upper()]
    except KeyError:
        names = ", ".join(m.name.lower() for m in enum_type)
        raise FilmError(f"{field_name} = {value!r} is not one of: {names}") from None
