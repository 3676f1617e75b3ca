# bubble_ros scene fig11b - Kim & Park 2017 Figure 11b
# Format: docs/film.md. Table 2 keys (w_E, w_e, lambda_air, lambda_thi, sticky, lambda_col) are range-checked.
name: fig11b
figure: 11b
description: Bursting with the single-wand ring lifted from the solution (25650).
# w_e 0.02, Table 2's thinnest film (0.63 um): at 0.03 the lift thins the film to 83 nm at its thinnest, above
# lambda_thi = 50 nm, and nothing bursts in 12 s; at 0.02 the lifted film pinches off and bursts (render_scenes)
physics: {w_e: 0.02}   # shared constants (g, floor_z, gamma, h_wire, w_e; defaults: core/params.py Physics)
tool:
  kind: single_ring
  particles: 25650
  ring_radius: 0.3
  ring_normal0: [0.0, 0.0, 1.0]
  left0: [-0.3, 0.0, 0.9]
  right0: [0.3, 0.0, 0.9]
  refill_z: 0.6                 # the ring (right wand) held below 0.6 m for 0.5 s refills: docs/film.md
  refill_hold_s: 0.5
  refill_after_absent_s: 5.0
  air_mass: true                # entrained-air inertia (core/inertia.py; docs/integration.md)
input: {source: single_wand_lift, seed: 0, duration_s: 12.0}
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
  bursting: {lambda_thi: 50.0}
