rosbag2_bagfile_information:
  compression_format: zstd
  compression_mode: file
  custom_data: null
  duration:
    nanoseconds: 11498098944
  files:
  - duration:
      nanoseconds: 11498098944
    message_count: 34497
    path: cp_eta1.db3.zstd
    starting_time:
      nanoseconds_since_epoch: 1770000000000287488
  message_count: 34497
  relative_file_paths:
  - cp_eta1.db3.zstd
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1770000000000287488
  storage_identifier: sqlite3
  topics_with_message_count:
  - message_count: 11499
    topic_metadata:
      name: /robot/joint_states
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 11499
    topic_metadata:
      name: /environment/joint_states
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 11499
    topic_metadata:
      name: /load_cell/wrench
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/WrenchStamped
      type_description_hash: 
        RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77
  version: 9
