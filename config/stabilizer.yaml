# stabilizer: wrists of the driving visitor -> two wands (paper sec. 4). Every field of
# bubble_ros.input.stabilizer.StabilizerConfig / bodies.BodySelectorConfig is a parameter here.
stabilizer:
  ros__parameters:
    frame_id: world
    hold_after_s: 1.0            # nobody tracked this long: keep publishing held wands
    hold_rate_hz: 30.0
    diagnostics_period_s: 1.0
    max_rate_hz: 60.0            # most wand messages per second, whatever the skeleton rate (newest wins)
    input_timeout_s: 10.0        # no skeleton at all this long: diagnostics ERROR
    no_visitor_s: 60.0           # skeletons but nobody tracked this long: diagnostics WARN
    # Camera pose in the world (REP-103, z up). Kinect camera space: x sensor's left, y up, z away.
    camera_translation_m: [-2.5, 0.0, 1.05]
    camera_rotation: rpy         # rpy | quaternion
    camera_rpy_rad: [1.5707963267948966, 0.0, 1.5707963267948966]
    camera_quaternion_xyzw: [0.0, 0.0, 0.0, 1.0]
    scale: 1.0
    camera_frame_id: camera      # that pose goes out on /tf_static as world -> this (the skeletons' frame_id)
    volume_min_m: [-2.0, -2.5, 0.0]   # installation volume: wrists outside are rejected
    volume_max_m: [2.0, 2.5, 3.0]
    max_speed_mps: 8.0
    max_accel_mps2: 150.0
    max_gap_s: 0.5               # a longer gap resets the filter
    reacquire_speed_mps: 3.0     # after a hold the wand glides back onto the hand this much faster than it moves
    glide_after_s: 0.1           # only holds longer than this glide; shorter dropouts snap under the speed clamp
    future_margin_s: 2.0         # a skeleton stamped further ahead of this node's clock is rejected
    reset_gap_s: 0.5             # a longer jump back (restarted camera, clock step) resyncs: filters reset
    inferred_weight: 0.3         # inferred joints count this much; lost joints hold the wand
    method: one_euro             # one_euro | bspline_foaw (the paper's) | holt (Kinect SDK) | none
    bspline:
      foaw_noise_m: 0.03
      foaw_max_window: 12
      spline_u: 1.0
      velocity_time_s: 0.0
      pull_time_s: 0.05
    one_euro:
      min_cutoff_hz: 1.0
      beta: 3.0
      d_cutoff_hz: 1.0
    holt:
      smoothing: 0.5
      correction: 0.5
      prediction: 0.5
      jitter_radius_m: 0.05
      max_deviation_m: 0.04
    gate:                        # outlier gate in front of every filter (constant-velocity Kalman prediction)
      enabled: true
      accel_sigma_mps2: 3.5
      axial_sigma_m: 0.0015
      axial_sigma_per_m2: 0.0015
      lateral_ratio: 0.5
      suspect_sigma_m: 0.06
      reject_at: 30.0
      suspect_reject_at: 4.0
      max_rejected: 3
      forearm_tolerance_m: 0.04    # wrist-elbow length off by more than this: the sample is suspect
    left_joint: wrist_left
    right_joint: wrist_right
    left_elbow_joint: elbow_left
    right_elbow_joint: elbow_right
    rest_left_m: [-0.35, -0.3, 1.3]
    rest_right_m: [-0.35, 0.3, 1.3]
    bodies:
      sweet_spot_m: [0.0, 0.0, 2.5]   # camera frame: the visitor nearest this drives the wands
      switch_margin_m: 0.3
      switch_time_s: 0.5
      timeout_s: 0.5
      anchor_joint: pelvis
