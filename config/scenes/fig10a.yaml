# bubble_ros scene fig10a - Kim & Park 2017 Figure 10a
# Format: docs/film.md. Table 2 keys (w_E, w_e, lambda_air, lambda_thi, sticky, lambda_col) are range-checked.
name: fig10a
figure: 10a
description: 'Straight strokes with few redirections: the bubble grows straight (Table
  1: 9452 particles).'
physics: {w_e: 0.03}   # shared constants (g, floor_z, gamma, h_wire, w_e; defaults: core/params.py Physics)
tool: {kind: two_wand, particles: 9452, wire_top_length: 0.8,
  refill_z: 0.6, refill_hold_s: 0.5, refill_after_absent_s: 5.0, air_mass: true}   # air inertia: core/inertia.py
input: {source: straight, seed: 0, duration_s: 12.0}
frame_dt: 0.02
integrator: {method: semi_implicit, safety: 0.85, max_substeps: 4096}   # Gershgorin bound + plausibility guard: docs/integration.md
effects:
  surface_tension: {w_E: 12.3, kd: 1.0e-07, bound: gershgorin}
  gravity: {}
  air_drag: {rate: 5.0}
  air_inflow: {area_wm: 0.5}
  air_transfer: {lambda_air: 0.6, area_wm: 0.5}
  air_pressure: {form: paper}
  drainage: {sticky: 25.0}
  bursting: {lambda_thi: 30.0}
