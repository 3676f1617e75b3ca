# simulator: the soap film, stepped by the stamps of the wand messages.
simulator:
  ros__parameters:
    scene: default               # a name under config/scenes/ or a path to a scene YAML
    frame_id: world
    max_catchup_frames: 25
    threads: 1                   # numba threads; more only on a machine with cores to spare
    diagnostics_every: 10
