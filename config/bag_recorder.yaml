bag_recorder:
  ros__parameters:
    output: ""                   # '' = bags/recording_<UTC time>
    topics: [/bubble/skeleton, /bubble/skeleton/ground_truth, /bubble/wands, /bubble/film/mesh,
             /bubble/film/topology, /bubble/droplets, /diagnostics, /bubble/scene]
    flush_period_s: 0.5
    discovery_period_s: 0.5
