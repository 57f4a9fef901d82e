rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 70000000000
  files:
  - duration:
      nanoseconds: 70000000000
    message_count: 6
    path: sample_pod.mcap
    starting_time:
      nanoseconds_since_epoch: 1960000000000000000
  message_count: 6
  relative_file_paths:
  - sample_pod.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1960000000000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 6
    topic_metadata:
      name: /pod/stow
      offered_qos_profiles: []
      serialization_format: cdr
      type: forest_interfaces/msg/PodStow
      type_description_hash: 
        RIHS01_d6b8a07124960d4464f05bf0ffa2bf146de2202aafe2b34d302b376d6dfbb9c2
  version: 9
