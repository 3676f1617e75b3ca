rosbag2_bagfile_information:
  version: 8
  storage_identifier: mcap
  relative_file_paths:
  - both_circle_0.mcap
  duration:
    nanoseconds: 11500000000
  starting_time:
    nanoseconds_since_epoch: 1000000000
  message_count: 687
  topics_with_message_count:
  - topic_metadata:
      name: /bubble/skeleton
      type: bubble_ros_msgs/msg/Skeleton
      serialization_format: cdr
      offered_qos_profiles: ''
      type_description_hash: RIHS01_b539289e35b94790ae8e036692e8eef5cdf71076889a262b9b0382538076dceb
    message_count: 341
  - topic_metadata:
      name: /bubble/skeleton/ground_truth
      type: bubble_ros_msgs/msg/Skeleton
      serialization_format: cdr
      offered_qos_profiles: ''
      type_description_hash: RIHS01_b539289e35b94790ae8e036692e8eef5cdf71076889a262b9b0382538076dceb
    message_count: 346
  compression_format: ''
  compression_mode: ''
  files:
  - path: both_circle_0.mcap
    starting_time:
      nanoseconds_since_epoch: 1000000000
    duration:
      nanoseconds: 11500000000
    message_count: 687
  custom_data: null
  ros_distro: jazzy
