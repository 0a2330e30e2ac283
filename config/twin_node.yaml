# twin_node parameters (ros__parameters form): the defaults, for the package's default
# drill (config/tool_drill.yaml) next to a UR5e driven by ur_robot_driver.
#   ros2 run ur5e_impulse_twin twin_node --ros-args --params-file config/twin_node.yaml
# Floats must be written as floats (1200.0, not 1200): ROS 2 parameters are typed.
twin_node:
  ros__parameters:
    joint_states_topic: /joint_states
    wrench_topic: /force_torque_sensor_broadcaster/wrench
    store_path: ~/.ros/ur5e_impulse_twin/calibration.sqlite
    task: drilling                 # drilling | milling
    material: ABS
    spindle_rpm: 1200.0
    tool_diameter: 0.0055          # m
    tool_teeth: 2
    chip_radius: 0.0               # m; 0: D/4 (drilling), D/2 (milling)
    tip_length: 0.00165            # m, 118 deg drill point
    tool_mass: 1.2                 # kg, below the FT sensor
    tool_com: [0.0, 0.0, 0.085]    # m, in tool0
    tool_inertia: [0.00316, 0.00316, 0.00054]  # kg m^2, about the CoM
    tcp_offset: [0.0, 0.0, 0.21]   # m, tool0 -> drill tip
    feed_direction: [0.0, -1.0, 0.0]  # world, milling only
    robot_model: free              # free: the UR5e feeds | rigid: a feed mechanism does
    feed_rate: 0.0004              # m/s, commanded (rigid runs; first recommendation)
    feed_min: 0.0002               # m/s
    feed_max: 0.0008               # m/s
    beta: 1.0
    thickness: 0.010               # m, the job's plate
    cut_length: 0.010              # m, milling job
    sensor_force_range: 300.0      # N per axis, RFT76 (readings at 98 % are saturated)
    sensor_torque_range: 10.0      # N m per axis
    force_limit: 300.0             # N, eq-25 cutting force limit (at most the sensor range)
    torque_limit: 10.0             # N m, eq-25 cutting torque limit
    sensor_gravity: true           # the sensor sees the tool's weight (external sensor)
    contact_force: 1.0             # N
    stale_timeout: 0.5             # s
    diagnostics_period: 1.0        # s
    store_retry_period: 10.0       # s between attempts to reopen / rewrite a store that failed
    manipulability_threshold: 0.001
