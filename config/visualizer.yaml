# visualizer: everything to Rerun.
visualizer:
  ros__parameters:
    output: save                 # save | spawn | connect | save_and_connect
    rrd_path: out/bubble.rrd
    url: rerun+http://127.0.0.1:9876/proxy
    colour_mode: interference    # interference | thickness | air_flow
    film_every_n: 1
    film_interval_s: 0.5          # 0.5 s: ~0.3 MB/s for a 10k-vertex film (bubble_rerun_rate); 0 for a live viewer
    log_skeleton: true
