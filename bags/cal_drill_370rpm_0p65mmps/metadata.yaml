rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    ur5e_impulse_twin.run: '{"task": "drilling", "material": "ABS", "rpm": 370.0,
      "feed_rate": 0.00065, "teeth": 2, "diameter": 0.0055, "chip_radius": 0.001375,
      "tip_length": 0.00165, "thickness": 0.006, "cut_length": 0.01, "task_length":
      0.01165, "robot": "rigid", "tool_mass": 1.2, "tool_com": [0.0, 0.0, 0.085],
      "tool_inertia": [0.00316, 0.00316, 0.00054], "tcp": [0.0, 0.0, 0.21], "feed_direction":
      null, "surface_point": [0.45599999999999996, 0.08, 0.15], "sample_rate": 500.0,
      "joint_rate": 500.0, "force_range": 300.0, "torque_range": 10.0, "sensor_gravity":
      true, "frame_id": "tool0_controller", "seed": 1008, "contact_time": 0.08108108108108109,
      "phases": {"approach": [1700000000.0, 1700000000.6615386], "entry": [1700000000.6615386,
      1700000003.2], "full": [1700000003.2, 1700000009.8923078], "exit": [1700000009.8923078,
      1700000012.4307694], "retract": [1700000012.4307692, 1700000013.4307692]}, "ground_truth":
      {"effective_mass": 108.82841032117487, "effective_inertia": 0.0002551858302203497,
      "force": 71.51351351351352, "torque": 0.12194594594594596, "chip_thickness":
      5.2702702702702705e-05, "linear_impulse": 5.7983929875821785, "angular_impulse":
      0.009887509130752375}, "bundle": true}'
  duration:
    nanoseconds: 13430052096
  files:
  - duration:
      nanoseconds: 13430052096
    message_count: 13432
    path: cal_drill_370rpm_0p65mmps.mcap
    starting_time:
      nanoseconds_since_epoch: 1699999999999913984
  message_count: 13432
  relative_file_paths:
  - cal_drill_370rpm_0p65mmps.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1699999999999913984
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 6716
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
  - message_count: 6716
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
