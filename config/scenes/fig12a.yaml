# bubble_ros scene fig12a - Kim & Park 2017 Figure 12a
# Format: docs/film.md. Table 2 keys (w_E, w_e, lambda_air, lambda_thi, sticky, lambda_col) are range-checked.
name: fig12a
figure: 12a
description: 'Existing method [3]: wand inflow and internal pressure only, no air
  flow transfer (10026).'
physics: {w_e: 0.03}   # shared constants (g, floor_z, gamma, h_wire, w_e; defaults: core/params.py Physics)
tool: {kind: two_wand, particles: 10026, wire_top_length: 0.8,
  refill_z: 0.6, refill_hold_s: 0.5, refill_after_absent_s: 5.0, air_mass: true}
input: {source: straight, seed: 0, duration_s: 12.0}
frame_dt: 0.02
integrator: {method: semi_implicit, safety: 0.85, max_substeps: 4096}   # Gershgorin bound + plausibility guard: docs/integration.md
effects:
  surface_tension: {w_E: 12.3, kd: 1.0e-07, bound: gershgorin}
  gravity: {}
  air_drag: {rate: 5.0}
  air_inflow: {area_wm: 0.5}
  # 1 kPa instead of 101 kPa: the gas is softer (~55 instead of ~5500 substeps for a 0.1 m bubble) while the
  # pressure excess at pinch-off stays 4*gamma/R0 (docs/effects.md, air_pressure)
  air_pressure: {form: physical, atmospheric_pressure: 1000.0}
