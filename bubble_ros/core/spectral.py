"""λ_max of the spring stiffness M⁻¹K by warm-started power iteration (a tighter step bound than Gershgorin).

The operator is the PSD majorant of the linearised springs of `surface_tension.spring_forces`:
per spring ij the block E_i [u uᵀ + g⁺ (I − u uᵀ)], g⁺ = max(l − l0, 0)/l, so compressed springs (whose
negative transverse stiffness only lowers λ_max) are dropped; A = D B with D = E_i inv_m_i and B symmetric,
so A is self-adjoint in the D⁻¹ inner product and its Rayleigh quotient x·Bx / x·D⁻¹x ≤ λ_max.
Kinematic particles (inv_mass 0) are fixed (Dirichlet). Reductions use fixed row blocks: the estimate
has the same bits for any thread count.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

DOT_BLOCK = 256


@njit(cache=True, parallel=True)
def _apply(x, ring_ptr, ring_nbr, ring_rest, d, p, z):  # pragma: no cover - numba
    """z_i = Σ_j K̂_ij (p_i − p_j) for d_i > 0 (else 0), K̂ = uuᵀ + g⁺(I − uuᵀ); p_j = 0 where d_j = 0."""
    for i in prange(x.shape[0]):
        z[i, 0] = 0.0
        z[i, 1] = 0.0
        z[i, 2] = 0.0
        if d[i] <= 0.0:
            continue
        zx = 0.0
        zy = 0.0
        zz = 0.0
        for q in range(ring_ptr[i], ring_ptr[i + 1]):
            j = ring_nbr[q]
            dx = x[j, 0] - x[i, 0]
            dy = x[j, 1] - x[i, 1]
            dz = x[j, 2] - x[i, 2]
            length = np.sqrt(dx * dx + dy * dy + dz * dz)
            if length <= 0.0:
                continue
            ux = dx / length
            uy = dy / length
            uz = dz / length
            g = max(length - ring_rest[q], 0.0) / length
            free = 1.0 if d[j] > 0.0 else 0.0
            rx = p[i, 0] - free * p[j, 0]
            ry = p[i, 1] - free * p[j, 1]
            rz = p[i, 2] - free * p[j, 2]
            a = (1.0 - g) * (ux * rx + uy * ry + uz * rz)
            zx += a * ux + g * rx
            zy += a * uy + g * ry
            zz += a * uz + g * rz
        z[i, 0] = zx
        z[i, 1] = zy
        z[i, 2] = zz


@njit(cache=True, parallel=True)
def _quotient(p, z, d):  # pragma: no cover - numba
    """(Σ p·z, Σ |p|²/d) over d > 0, in fixed blocks of rows."""
    n = p.shape[0]
    blocks = (n + DOT_BLOCK - 1) // DOT_BLOCK
    num = np.zeros(blocks)
    den = np.zeros(blocks)
    for k in prange(blocks):
        a = 0.0
        b = 0.0
        for i in range(k * DOT_BLOCK, min(n, (k + 1) * DOT_BLOCK)):
            if d[i] > 0.0:
                a += p[i, 0] * z[i, 0] + p[i, 1] * z[i, 1] + p[i, 2] * z[i, 2]
                b += (p[i, 0] * p[i, 0] + p[i, 1] * p[i, 1] + p[i, 2] * p[i, 2]) / d[i]
        num[k] = a
        den[k] = b
    s_num = 0.0
    s_den = 0.0
    for k in range(blocks):
        s_num += num[k]
        s_den += den[k]
    return s_num, s_den


@njit(cache=True)
def _power(x, ring_ptr, ring_nbr, ring_rest, d, p, iterations):  # pragma: no cover - numba
    """`iterations` steps p ← D B p (normalised in the D⁻¹ norm, in place); returns the best Rayleigh quotient."""
    z = np.empty_like(p)
    lam = 0.0
    for _ in range(iterations):
        _apply(x, ring_ptr, ring_nbr, ring_rest, d, p, z)
        num, den = _quotient(p, z, d)
        if not den > 0.0:
            return 0.0
        lam = max(num / den, lam)
        for i in range(p.shape[0]):
            for c in range(3):
                p[i, c] = d[i] * z[i, c]
        _, den2 = _quotient(p, z, d)
        if not den2 > 0.0:
            return lam
        scale = 1.0 / np.sqrt(den2)
        for i in range(p.shape[0]):
            for c in range(3):
                p[i, c] *= scale
    return lam


def start_vector(n: int, seed: int = 0) -> np.ndarray:
    """Deterministic random start (N,3): every mode present, the highest ones included."""
    return np.random.default_rng(seed).standard_normal((n, 3))


def power_lambda_max(x: np.ndarray, ring_ptr: np.ndarray, ring_nbr: np.ndarray, ring_rest: np.ndarray,
                     E: np.ndarray, inv_mass: np.ndarray, p: np.ndarray, iterations: int) -> float:
    """Rayleigh estimate (a lower bound) of λ_max(M⁻¹K) of the springs after `iterations` steps on p (in place)."""
    d = np.ascontiguousarray(np.nan_to_num(E, nan=0.0, posinf=0.0, neginf=0.0) * inv_mass, dtype=np.float64)
    np.maximum(d, 0.0, out=d)
    return float(_power(x, ring_ptr, ring_nbr, ring_rest, d, p, int(iterations)))
