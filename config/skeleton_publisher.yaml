# skeleton_publisher: where the tracked bodies come from.
skeleton_publisher:
  ros__parameters:
    source: synthetic            # synthetic | bag | markers | nite2 | mediapipe
    gesture: straight            # straight | one_hand_circle | both_circle | twisted_redirections | up_down | lift_from_bottom | single_wand_lift
    seed: 1
    rate_hz: 30.0
    duration_s: 0.0              # 0 = the gesture's own length
    loop: false                  # true: run all day
    second_visitor: false
    speed: 1.0
    wait_for_subscribers_s: 3.0  # start a script or bag once someone listens (or after this long)
    match_settle_s: 0.5          # ... and has had this long to take samples
    exit_when_done: true
    bag_path: ""
    bag_topic: /bubble/skeleton
    markers_topic: /body_tracking_data
    model_path: ""
    device: ""
    frame_id: camera
