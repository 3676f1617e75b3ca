"""NVIDIA Warp CPU peer of the spring + damping + semi-implicit Euler step (benchmark-only dependency).

Same physics and the same per-vertex CSR gather as the numba kernels, float64, two launches per
substep (forces, then integration), as a Python graphics engineer would write it with warp-lang.
Import `load()`; it returns None (with the reason) when warp-lang is not installed.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

SKIPPED = "skipped: pip install -r requirements-bench.txt"


@dataclass
class WarpPeer:
    """Warp arrays of one mesh on device "cpu" and the two kernels; `step()` runs one substep."""

    wp: Any
    forces_kernel: Any
    integrate_kernel: Any
    arrays: dict[str, Any]
    kd: float
    h: float
    n: int

    def step(self) -> None:
        """One substep: per-vertex spring + damping gather into f, then v += h f/m, x += h v (inv_mass 0 fixed)."""
        a, wp = self.arrays, self.wp
        wp.launch(self.forces_kernel, dim=self.n, device="cpu",
                  inputs=[a["x"], a["v"], a["ring_ptr"], a["ring_nbr"], a["ring_rest"], a["E"],
                          wp.float64(self.kd), a["f"]])
        wp.launch(self.integrate_kernel, dim=self.n, device="cpu",
                  inputs=[a["x"], a["v"], a["f"], a["inv_mass"], wp.float64(self.h)])

    def run(self, steps: int) -> float:
        """Run `steps` substeps and return the wall seconds per substep (synchronised)."""
        self.wp.synchronize_device("cpu")
        t0 = time.perf_counter()
        for _ in range(steps):
            self.step()
        self.wp.synchronize_device("cpu")
        return (time.perf_counter() - t0) / steps

    def positions(self) -> np.ndarray:
        return self.arrays["x"].numpy().reshape(-1, 3)

    def velocities(self) -> np.ndarray:
        return self.arrays["v"].numpy().reshape(-1, 3)


_KERNELS: tuple[Any, Any, Any] | None = None


def _kernels() -> tuple[Any, Any, Any] | None:
    """Import warp and define the kernels once; None when warp-lang is missing."""
    global _KERNELS
    if _KERNELS is not None:
        return _KERNELS
    try:
        import warp as wp
    except ImportError:
        return None
    wp.config.log_level = logging.WARNING  # no init banner in the benchmark's table
    wp.config.enable_backward = False      # forward only, as a simulator would ship it
    wp.init()

    @wp.kernel
    def spring_forces_wp(
        x: wp.array(dtype=wp.vec3d),
        v: wp.array(dtype=wp.vec3d),
        ring_ptr: wp.array(dtype=wp.int32),
        ring_nbr: wp.array(dtype=wp.int32),
        ring_rest: wp.array(dtype=wp.float64),
        E: wp.array(dtype=wp.float64),
        kd: wp.float64,
        f: wp.array(dtype=wp.vec3d),
    ):
        i = wp.tid()
        xi = x[i]
        vi = v[i]
        ei = E[i]
        acc = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
        for k in range(ring_ptr[i], ring_ptr[i + 1]):
            j = ring_nbr[k]
            d = x[j] - xi
            length = wp.length(d)
            u = d / length
            coef = ei * (length - ring_rest[k]) + kd * wp.dot(v[j] - vi, u)
            acc = acc + coef * u
        f[i] = f[i] + acc

    @wp.kernel
    def symplectic_euler_wp(
        x: wp.array(dtype=wp.vec3d),
        v: wp.array(dtype=wp.vec3d),
        f: wp.array(dtype=wp.vec3d),
        inv_mass: wp.array(dtype=wp.float64),
        h: wp.float64,
    ):
        i = wp.tid()
        w = inv_mass[i]
        if w != wp.float64(0.0):
            vn = v[i] + (h * w) * f[i]
            v[i] = vn
            x[i] = x[i] + h * vn
        f[i] = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))

    _KERNELS = (wp, spring_forces_wp, symplectic_euler_wp)
    return _KERNELS


def version() -> str | None:
    """Installed warp-lang version, or None."""
    k = _kernels()
    return None if k is None else str(k[0].__version__)


def load(x: np.ndarray, v: np.ndarray, ring_ptr: np.ndarray, ring_nbr: np.ndarray, ring_rest: np.ndarray,
         E: np.ndarray, kd: float, inv_mass: np.ndarray, h: float) -> WarpPeer | None:
    """Copy one mesh state to Warp CPU arrays (f starts at zero); None when warp-lang is missing."""
    k = _kernels()
    if k is None:
        return None
    wp, fk, ik = k
    arrays = {
        "x": wp.array(np.array(x, dtype=np.float64, order="C"), dtype=wp.vec3d, device="cpu"),  # copies:
        "v": wp.array(np.array(v, dtype=np.float64, order="C"), dtype=wp.vec3d, device="cpu"),  # no aliasing
        "f": wp.zeros(x.shape[0], dtype=wp.vec3d, device="cpu"),
        "ring_ptr": wp.array(ring_ptr.astype(np.int32), dtype=wp.int32, device="cpu"),
        "ring_nbr": wp.array(ring_nbr.astype(np.int32), dtype=wp.int32, device="cpu"),
        "ring_rest": wp.array(ring_rest.astype(np.float64), dtype=wp.float64, device="cpu"),
        "E": wp.array(E.astype(np.float64), dtype=wp.float64, device="cpu"),
        "inv_mass": wp.array(inv_mass.astype(np.float64), dtype=wp.float64, device="cpu"),
    }
    return WarpPeer(wp, fk, ik, arrays, float(kd), float(h), int(x.shape[0]))
