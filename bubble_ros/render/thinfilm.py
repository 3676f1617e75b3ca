"""Thin-film interference colour of a soap film, and the false-colour modes of paper Fig. 8 and 13.

Reflectance is the two-beam model (front face + one pass through the film) with Fresnel amplitudes
for unpolarised light, integrated over 380-780 nm against the CIE 1931 2-degree observer under D65.
"""

from __future__ import annotations

import os
from enum import Enum
from functools import lru_cache

import numpy as np
from numba import njit

from bubble_ros.render import cie
from bubble_ros.render.errors import RenderError

FILM_INDEX = 1.33
MAX_THICKNESS_M = 3.0e-6
THICKNESS_STEP_M = 1.0e-9
COS_VIEW_SAMPLES = 65
# Exposure maps the brightest possible film (peak reflectance 4r^2) to full white: a bubble is seen
# against a dark room, so its 8 % reflection is what the eye adapts to.
NORMAL_PEAK_REFLECTANCE = 4.0 * ((FILM_INDEX - 1.0) / (FILM_INDEX + 1.0)) ** 2


class ColourMode(Enum):
    """How film vertices are coloured."""

    INTERFERENCE = "interference"  # physical thin-film colour
    THICKNESS = "thickness"  # false colour, blue thin -> red thick (paper Fig. 8)
    AIR_FLOW = "air_flow"  # false colour, blue weak -> red strong (paper Fig. 13)


def _fresnel_amplitudes(cos_incident: np.ndarray, cos_refracted: np.ndarray, n: float) -> tuple[np.ndarray, np.ndarray]:
    """Air->film amplitude reflection coefficients (s, p)."""
    r_s = (cos_incident - n * cos_refracted) / (cos_incident + n * cos_refracted)
    r_p = (n * cos_incident - cos_refracted) / (n * cos_incident + cos_refracted)
    return r_s, r_p


def refracted_cos(cos_view: np.ndarray, n: float = FILM_INDEX) -> np.ndarray:
    """Cosine of the refraction angle inside the film (Snell), for incidence cosine cos_view."""
    sin2 = np.clip(1.0 - np.asarray(cos_view, dtype=np.float64) ** 2, 0.0, 1.0)
    return np.sqrt(1.0 - sin2 / (n * n))


def reflectance(thickness_m: np.ndarray, wavelength_nm: np.ndarray, cos_view: np.ndarray | float = 1.0,
                n: float = FILM_INDEX) -> np.ndarray:
    """Two-beam reflectance of a free film, broadcast over thickness, wavelength and view cosine.

    R = r^2 |1 - (1 - r^2) e^{i delta}|^2 averaged over s and p, delta = 4 pi n d cos(theta_t) / lambda.
    """
    cos_i = np.clip(np.asarray(cos_view, dtype=np.float64), 0.0, 1.0)
    cos_t = refracted_cos(cos_i, n)
    delta = 4.0 * np.pi * n * np.asarray(thickness_m, dtype=np.float64) * cos_t / (np.asarray(wavelength_nm) * 1e-9)
    total = np.zeros(np.broadcast(cos_i, delta).shape)
    for r in _fresnel_amplitudes(cos_i, cos_t, n):
        r2 = r * r
        total += r2 * (1.0 + (1.0 - r2) ** 2 - 2.0 * (1.0 - r2) * np.cos(delta))
    return 0.5 * total


def linear_to_srgb(linear: np.ndarray) -> np.ndarray:
    """sRGB transfer curve (IEC 61966-2-1) on values clipped to [0, 1]."""
    c = np.clip(linear, 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1.0 / 2.4) - 0.055)


@lru_cache(maxsize=1)
def interference_table() -> np.ndarray:
    """sRGB uint8 over (cos_view sample, thickness sample), 1 nm x 1/64 apart. Building it costs ~10 s of CPU
    (a visualizer's first mesh used to wait for it): built once per machine into __pycache__, keyed by the
    source of this module and of cie.py, then loaded (~1 ms)."""
    import hashlib
    from pathlib import Path

    key = hashlib.sha256(Path(__file__).read_bytes() + Path(cie.__file__).read_bytes()).hexdigest()[:16]
    cache = Path(__file__).parent / "__pycache__" / f"thinfilm.interference_table.{key}.npy"
    try:
        table = np.load(cache)
        if table.dtype == np.uint8 and table.shape == (COS_VIEW_SAMPLES, _thickness_samples().size, 3):
            return table
    except (OSError, ValueError, EOFError):
        pass
    table = _build_interference_table()
    try:
        cache.parent.mkdir(exist_ok=True)
        tmp = cache.with_suffix(f".{os.getpid()}.tmp")
        with open(tmp, "wb") as f:
            np.save(f, table)
        tmp.replace(cache)
    except OSError:
        pass  # a read-only install computes it per process
    return table


def _thickness_samples() -> np.ndarray:
    return np.arange(0.0, MAX_THICKNESS_M + 0.5 * THICKNESS_STEP_M, THICKNESS_STEP_M)


def _build_interference_table() -> np.ndarray:
    wavelengths = np.arange(380.0, 781.0, 1.0)  # 1 nm: thick films oscillate fast in wavelength
    weights = cie.colour_matching(wavelengths) * cie.d65(wavelengths)[:, None]
    weights /= weights[:, 1].sum()  # a perfect mirror has Y = 1
    thickness = _thickness_samples()
    cos_samples = np.linspace(0.0, 1.0, COS_VIEW_SAMPLES)
    table = np.empty((COS_VIEW_SAMPLES, thickness.size, 3), dtype=np.uint8)
    for k, cos_view in enumerate(cos_samples):
        spectrum = reflectance(thickness[:, None], wavelengths[None, :], cos_view)
        xyz = (spectrum @ weights) / NORMAL_PEAK_REFLECTANCE
        rgb = xyz @ cie.XYZ_TO_LINEAR_SRGB.T
        table[k] = np.rint(255.0 * linear_to_srgb(rgb)).astype(np.uint8)
    return table


@njit(cache=True)
def _lookup(table, thickness, cos_view, use_cos, step, out):
    """Nearest-sample lookup in (cos_view, thickness); returns how many inputs were negative or not finite.

    Thickness past the table clamps to its last row; |cos_view| is used (a film looks alike from both sides).
    """
    last_cos = table.shape[0] - 1
    last_thick = table.shape[1] - 1
    inv_step = 1.0 / step
    invalid = 0
    for i in range(thickness.shape[0]):
        d = thickness[i] * inv_step
        c = abs(cos_view[i]) if use_cos else 1.0
        if not (d >= 0.0 and d < 1e12 and c <= 1e12):  # also false for NaN
            invalid += 1
            d = 0.0
            c = 1.0
        it = min(int(d + 0.5), last_thick)
        ic = min(int(c * last_cos + 0.5), last_cos)
        out[i, 0] = table[ic, it, 0]
        out[i, 1] = table[ic, it, 1]
        out[i, 2] = table[ic, it, 2]
    return invalid


def _as_float_vector(name: str, values: object) -> np.ndarray:
    array = np.asarray(values)
    if array.dtype not in (np.float32, np.float64):
        array = array.astype(np.float64)
    if array.ndim != 1:
        raise RenderError(f"{name} must be a 1-D array, got shape {array.shape}")
    return np.ascontiguousarray(array)


def thickness_to_rgb(thickness_m: np.ndarray, cos_view: np.ndarray | None = None) -> np.ndarray:
    """Interference colour uint8 (N,3) of films of the given thickness (m), seen at cos_view (default 1)."""
    thickness = _as_float_vector("thickness_m", thickness_m)
    cosines = thickness if cos_view is None else _as_float_vector("cos_view", cos_view)
    if cosines.shape != thickness.shape:
        raise RenderError(f"cos_view shape {cosines.shape} differs from thickness shape {thickness.shape}")
    out = np.empty((thickness.size, 3), dtype=np.uint8)
    invalid = _lookup(interference_table(), thickness, cosines, cos_view is not None, THICKNESS_STEP_M, out)
    if invalid:
        raise RenderError(f"{invalid} of {thickness.size} thickness/cos_view values are negative or not finite")
    return out


# Blue -> cyan -> green -> yellow -> red ramp for the false-colour modes.
_RAMP = np.array([[0, 0, 255], [0, 255, 255], [0, 255, 0], [255, 255, 0], [255, 0, 0]], dtype=np.float64)


def false_colour(values: np.ndarray, value_range: tuple[float, float] | None = None) -> np.ndarray:
    """uint8 (N,3) blue (low) -> red (high); value_range None scales min..max of the values."""
    array = _as_float_vector("values", values).astype(np.float64)
    if not np.all(np.isfinite(array)):
        raise RenderError(f"{int(np.sum(~np.isfinite(array)))} false-colour values are not finite")
    if value_range is None:
        low, high = (float(array.min()), float(array.max())) if array.size else (0.0, 1.0)
    else:
        low, high = float(value_range[0]), float(value_range[1])
        if not (np.isfinite(low) and np.isfinite(high)) or high < low:
            raise RenderError(f"value_range must be finite with low <= high, got {value_range}")
    span = high - low
    unit = np.zeros_like(array) if span <= 0.0 else np.clip((array - low) / span, 0.0, 1.0)
    position = unit * (len(_RAMP) - 1)
    index = np.minimum(position.astype(np.int64), len(_RAMP) - 2)
    frac = (position - index)[:, None]
    return np.rint(_RAMP[index] * (1.0 - frac) + _RAMP[index + 1] * frac).astype(np.uint8)


def vertex_colours(mode: ColourMode, thickness_m: np.ndarray, air_flow: np.ndarray,
                   cos_view: np.ndarray | None = None, value_range: tuple[float, float] | None = None) -> np.ndarray:
    """Vertex colours uint8 (N,3) for a colour mode; value_range only applies to the false-colour modes."""
    if mode is ColourMode.INTERFERENCE:
        return thickness_to_rgb(thickness_m, cos_view)
    if mode is ColourMode.THICKNESS:
        return false_colour(thickness_m, value_range)
    if mode is ColourMode.AIR_FLOW:
        return false_colour(np.abs(np.asarray(air_flow, dtype=np.float64)), value_range)
    raise RenderError(f"unknown colour mode {mode!r}")
