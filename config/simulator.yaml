# simulator: the soap film, stepped by the stamps of the wand messages.
simulator:
  ros__parameters:
    scene: default               # a name under config/scenes/ or a path to a scene YAML
    frame_id: world
    max_catchup_frames: 25
    threads: 1                   # numba threads; more only on a machine with cores to spare
    lossless: false              # true: keep every wand message (bit-exact replays); false: step to the newest
    diagnostics_period_s: 1.0
    input_timeout_s: 5.0         # no wand message this long: diagnostics WARN
    film_lost_s: 5.0             # no film this long while stepping: diagnostics WARN
    min_real_time_factor: 0.9    # simulated/wall seconds below this while behind the input: WARN
    frame_budget_s: 0.05         # most stepping per wand message when behind (rest jumped): meshes at ~20 Hz
    warm_up: true                # load every film kernel (burst, droplets, pinch-off) before the first wand
    topology_period_s: 2.0       # the current topology again this often, so a reader that lost it heals
