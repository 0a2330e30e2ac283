rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    ur5e_impulse_twin.run: '{"task": "drilling", "material": "ABS", "rpm": 370.0,
      "feed_rate": 0.00035, "teeth": 2, "diameter": 0.0055, "chip_radius": 0.001375,
      "tip_length": 0.00165, "thickness": 0.006, "cut_length": 0.01, "task_length":
      0.01165, "robot": "rigid", "tool_mass": 1.2, "tool_com": [0.0, 0.0, 0.085],
      "tool_inertia": [0.00316, 0.00316, 0.00054], "tcp": [0.0, 0.0, 0.21], "feed_direction":
      null, "surface_point": [0.432, 0.08, 0.15], "sample_rate": 500.0, "joint_rate":
      500.0, "force_range": 300.0, "torque_range": 10.0, "sensor_gravity": true, "frame_id":
      "tool0_controller", "seed": 1006, "contact_time": 0.08108108108108109, "phases":
      {"approach": [1700000000.0, 1700000001.057143], "entry": [1700000001.057143,
      1700000005.7714286], "full": [1700000005.7714286, 1700000018.2], "exit": [1700000018.2,
      1700000022.914286], "retract": [1700000022.9142857, 1700000023.9142857]}, "ground_truth":
      {"effective_mass": 60.7102123924437, "effective_inertia": 0.00014320268663961112,
      "force": 39.891891891891895, "torque": 0.06843243243243244, "chip_thickness":
      2.8378378378378378e-05, "linear_impulse": 3.2344777209642084, "angular_impulse":
      0.005548575602629657}, "bundle": true}'
  duration:
    nanoseconds: 23913989120
  files:
  - duration:
      nanoseconds: 23913989120
    message_count: 23916
    path: cal_drill_370rpm_0p35mmps.mcap
    starting_time:
      nanoseconds_since_epoch: 1700000000000027904
  message_count: 23916
  relative_file_paths:
  - cal_drill_370rpm_0p35mmps.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1700000000000027904
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 11958
    topic_metadata:
      name: /joint_states
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 11958
    topic_metadata:
      name: /force_torque_sensor_broadcaster/wrench
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/WrenchStamped
      type_description_hash: 
        RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77
  version: 9
