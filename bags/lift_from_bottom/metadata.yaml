rosbag2_bagfile_information:
  version: 8
  storage_identifier: mcap
  relative_file_paths:
  - lift_from_bottom_0.mcap
  duration:
    nanoseconds: 11400000000
  starting_time:
    nanoseconds_since_epoch: 1000000000
  message_count: 659
  topics_with_message_count:
  - topic_metadata:
      name: /bubble/skeleton
      type: bubble_ros_msgs/msg/Skeleton
      serialization_format: cdr
      offered_qos_profiles: ''
      type_description_hash: RIHS01_b539289e35b94790ae8e036692e8eef5cdf71076889a262b9b0382538076dceb
    message_count: 316
  - topic_metadata:
      name: /bubble/skeleton/ground_truth
      type: bubble_ros_msgs/msg/Skeleton
      serialization_format: cdr
      offered_qos_profiles: ''
      type_description_hash: RIHS01_b539289e35b94790ae8e036692e8eef5cdf71076889a262b9b0382538076dceb
    message_count: 343
  compression_format: ''
  compression_mode: ''
  files:
  - path: lift_from_bottom_0.mcap
    starting_time:
      nanoseconds_since_epoch: 1000000000
    duration:
      nanoseconds: 11400000000
    message_count: 659
  custom_data: null
  ros_distro: jazzy
