"""Print the closed-form comparisons of the effects (not a test): `.venv/bin/python tests/effects_figures.py`."""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _effect_meshes import barycentric_areas, disc, grid, icosphere, model_from_mesh, state_for  # noqa: E402
from bubble_ros.core.effects import air_inflow, air_pressure, air_transfer, bursting, collisions, drainage  # noqa: E402
from bubble_ros.core.model import Control, FilmState  # noqa: E402


def rim_speed_table() -> None:
    print("Taylor–Culick rim speed (disc R = 0.2 m, 1801 particles, γ = 0.03 N/m, substep 0.2 ms)")
    print("  e (µm)   V_TC (m/s)   measured (m/s)   ratio")
    x, tri, boundary = disc(0.2, 24)
    x[:, 2] = 1.0
    area = barycentric_areas(x, tri)
    for e in (0.5e-6, 1e-6, 4e-6):
        model = model_from_mesh(x, tri, boundary)
        state = state_for(model, x, e)
        effect = bursting.build({"gamma": 0.03, "spawn_droplets": False}, model)
        bursting.ignite(state, np.array([0]), 0.0)
        t, r = [], []
        while state.alive.any():
            effect.frame(model, state, Control(), np.zeros_like(x), 2e-4)
            state.time += 2e-4
            t.append(state.time)
            r.append(np.sqrt(area[~state.alive].sum() / np.pi))
        t, r = np.array(t), np.array(r)
        sel = (r > 0.05) & (r < 0.15)
        v = np.polyfit(t[sel], r[sel], 1)[0]
        vt = bursting.rim_speed(0.03, e)
        print(f"  {e * 1e6:6.2f}   {vt:10.2f}   {v:14.2f}   {v / vt:5.3f}")


def mysels_table() -> None:
    print("Drainage of a vertical film, e0 = 20 µm, μ = 1 mPa·s, Δz = 1 cm, t = 100 s")
    nx, nz, dx = 5, 31, 0.01
    x, tri = grid(nx, nz, dx, plane="xz")
    model = model_from_mesh(x, tri)
    out = {}
    for law in ("lubrication", "paper"):
        state = state_for(model, x, 20e-6)
        eff = drainage.build({"law": law}, model)
        for _ in range(1000):
            eff.frame(model, state, Control(), np.zeros_like(x), 0.1)
        out[law] = state.thickness.reshape(nz, nx)[:, 2]
    print("  z (cm)   Mysels √(μz/ρgt) (µm)   lubrication law (µm)   ratio   paper Eq.15 (µm)")
    for k in (1, 3, 5, 10, 15, 20, 25):
        z = k * dx
        ref = np.sqrt(1e-3 * z / (1000 * 9.81 * 100.0))
        print(f"  {z * 100:6.0f}   {ref * 1e6:21.2f}   {out['lubrication'][k] * 1e6:20.2f}   "
              f"{out['lubrication'][k] / ref:5.3f}   {out['paper'][k] * 1e6:16.3f}")


def pressure_table() -> None:
    print("Physical air pressure on an icosphere bubble (R = 0.1 m, 642 particles, e = 1 µm)")
    x, tri = icosphere(3, 0.1)
    area = barycentric_areas(x, tri)
    model = model_from_mesh(x, tri, mass=1000.0 * 1e-6 * area)
    for p_atm in (101325.0, 1000.0):
        state = state_for(model, x, 1e-6, FilmState.BUBBLE)
        eff = air_pressure.build({"form": "physical", "atmospheric_pressure": p_atm}, model)
        f0 = np.zeros_like(x)
        eff.apply(model, state, Control(), f0, 1e-6)
        bound = eff.omega_sq_bound(model, state)
        dp0 = eff.pressures[0] - p_atm
        dxr = x / np.linalg.norm(x, axis=1, keepdims=True) * 1e-9
        state.x = x + dxr
        f1 = np.zeros_like(x)
        eff.apply(model, state, Control(), f1, 1e-6)
        w2 = -np.sum((f1 - f0) * dxr) / np.sum(model.mass[:, None] * dxr * dxr)
        r0 = (3 * eff.volumes[0] / (4 * np.pi)) ** (1 / 3)
        print(f"  P_atm {p_atm:8.0f} Pa: ΔP(V0) = {dp0:.4f} Pa (4γ/R0 = {4 * 0.03 / r0:.4f}), "
              f"ω² bound {bound:.3g}, breathing mode ω² {w2:.3g} (ratio {bound / w2:.3f}), "
              f"substeps per 0.02 s frame ≥ {int(np.ceil(0.02 * np.sqrt(bound) / 2))}")


def transfer_table() -> None:
    print("Air flow transfer on a 12 × 5 strip (Δx = 2 cm), wands moving +x at 1 m/s, λ_air = 0.6")
    x, tri = grid(12, 5, 0.02)
    right = np.flatnonzero(np.isclose(x[:, 0], x[:, 0].max()))
    model = model_from_mesh(x, tri, right)
    state = state_for(model, x, 1e-6)
    eff = air_transfer.build({"gain": 0.0}, model)
    ctl = Control(left=np.array([0.3, -0.05, 0.0]), right=np.array([0.3, 0.15, 0.0]),
                  left_velocity=np.array([1.0, 0, 0]), right_velocity=np.array([1.0, 0, 0]))
    for k in range(1, 9):
        eff.apply(model, state, ctl, np.zeros_like(x), 0.02)
        mag = np.linalg.norm(state.air, axis=1)
        cols = np.round((x[:, 0].max() - x[mag > 0, 0]) / 0.02).astype(int)
        print(f"  frame {k}: front {cols.max()} columns from the wire, max |air| {mag.max():.4f}")


def timing_table() -> None:
    print("Time per apply (µs), flat tilted disc of 2791 particles (this machine, shared, indicative only)")
    x, tri, b = disc(0.3, 30)
    x[:, 2] = 1.0 + 0.1 * x[:, 0]
    model = model_from_mesh(x, tri, b)
    ctl = Control(left=np.array([-0.3, 0, 1.0]), right=np.array([0.3, 0, 1.0]),
                  left_velocity=np.array([1.0, 0, 0]), right_velocity=np.array([1.0, 0, 0]))
    for mod in (air_inflow, air_transfer, drainage, bursting, collisions):
        state = state_for(model, x, 1e-6)
        eff = mod.build({}, model)
        f = np.zeros_like(x)
        eff.apply(model, state, ctl, f, 2e-4)
        t0 = time.perf_counter()
        for _ in range(200):
            eff.apply(model, state, ctl, f, 2e-4)
        print(f"  {mod.__name__.rsplit('.', 1)[1]:13s} {(time.perf_counter() - t0) / 200 * 1e6:8.1f}")


if __name__ == "__main__":
    for table in (rim_speed_table, mysels_table, pressure_table, transfer_table, timing_table):
        table()
        print()
