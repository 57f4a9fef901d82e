rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 1866072000000
  files:
  - duration:
      nanoseconds: 1866072000000
    message_count: 640
    path: sample_test.mcap
    starting_time:
      nanoseconds_since_epoch: 1776556800000000000
  message_count: 640
  relative_file_paths:
  - sample_test.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1776556800000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 80
    topic_metadata:
      name: /stow/context
      offered_qos_profiles: []
      serialization_format: cdr
      type: forest_interfaces/msg/StowContext
      type_description_hash: 
        RIHS01_e22ac79f79aa12b7b28ce3a8f5871d500ecb1ee69d561ee59bad25f4f45892f5
  - message_count: 80
    topic_metadata:
      name: /stow/pre/image
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Image
      type_description_hash: 
        RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47
  - message_count: 80
    topic_metadata:
      name: /stow/pre/masks
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Image
      type_description_hash: 
        RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47
  - message_count: 80
    topic_metadata:
      name: /stow/induct/image
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Image
      type_description_hash: 
        RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47
  - message_count: 80
    topic_metadata:
      name: /stow/post/image
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Image
      type_description_hash: 
        RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47
  - message_count: 80
    topic_metadata:
      name: /stow/post/masks
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Image
      type_description_hash: 
        RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47
  - message_count: 80
    topic_metadata:
      name: /stow/outcome
      offered_qos_profiles: []
      serialization_format: cdr
      type: forest_interfaces/msg/StowOutcome
      type_description_hash: 
        RIHS01_376ecd70945b4359f343f9e6cc977c191a38bdbdcc7549da299867630ea2ab67
  - message_count: 80
    topic_metadata:
      name: /stow/ground_truth
      offered_qos_profiles: []
      serialization_format: cdr
      type: forest_interfaces/msg/StowGroundTruth
      type_description_hash: 
        RIHS01_4395c1d5a2bf1ab942b8f0620152f9cfda960014f862b7ce06f229e6329156f7
  version: 9
