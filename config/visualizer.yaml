# visualizer: everything to Rerun.
visualizer:
  ros__parameters:
    output: save                 # save | spawn | connect | save_and_connect
    rrd_path: out/bubble.rrd      # a symlink to the newest out/bubble_<UTC start>_<k>.rrd (rrd_naming: session)
    rrd_naming: session           # session: a new file per start and rotation, never overwritten | exact
    rotate_mb: 1024.0             # next file at this size (0 = no limit)
    rotate_s: 600.0               # next file after this much wall time (0 = no limit); bounds Rerun's writer
    keep_files: 72                # newest files kept (12 h), older ones deleted at rotation (0 = all)
    rrd_footer: false             # the footer's chunk manifest would grow in memory all day (~18 MB/min)
    flush_tick_s: 0.5             # Rerun batch period: fewer, larger chunks
    viewer_memory_limit: 25%      # output=spawn: the viewer drops its oldest data beyond this
    url: rerun+http://127.0.0.1:9876/proxy
    colour_mode: interference    # interference | thickness | air_flow
    film_every_n: 1
    film_interval_s: 0.5          # 0.5 s: ~0.3 MB/s for a 10k-vertex film (bubble_rerun_rate); 0 for a live viewer
    log_skeleton: true
    diagnostics_period_s: 1.0
    no_mesh_warn_s: 5.0           # WARN after this long without a film mesh, ERROR after 6x
    world_frame_id: world         # world/camera follows this -> camera_frame_id transform on /tf_static
    camera_frame_id: camera       # (the stabilizer's camera pose; its defaults until one arrives)
