bag_recorder:
  ros__parameters:
    output: ""                   # '' = bags/recording_<UTC time>; an existing one gets a _<UTC time> suffix
    topics: [/bubble/skeleton, /bubble/skeleton/ground_truth, /bubble/wands, /bubble/film/mesh,
             /bubble/film/topology, /bubble/droplets, /diagnostics, /bubble/scene]
    flush_period_s: 0.5
    discovery_period_s: 0.5
    max_bag_size_mb: 0.0         # next file <name>_<k>.mcap at this size (0 = one file)
    max_bag_duration_s: 0.0      # next file after this much log time (0 = no limit)
    diagnostics_period_s: 1.0
    stall_warn_s: 5.0            # WARN when nothing was written this long while topics are subscribed
