# UR5e robot model: Universal Robots' published parameters, in the URDF form of
# the official ROS 2 description (Universal_Robots_ROS2_Description).
#   kinematics: config/ur5e/default_kinematics.yaml, tag 2.4.5 (nominal, uncalibrated)
#   inertia:    config/ur7e/physical_parameters.yaml at 305c5ce (= current UR5e file,
#               measured tensors, upstream PRs 256/333)
#   limits:     config/ur5e/joint_limits.yaml (UR5e user manual v5.8)
# Each joint: origin (xyz [m], rpy [rad], URDF convention R = Rz(yaw) Ry(pitch) Rx(roll))
# relative to its parent link; all joints rotate about their local z axis.
# Each link: mass [kg], centre of mass [m] and inertia tensor [kg m^2] in a frame
# rotated by `inertia_rpy` from the link frame, as the description's inertial origin.
name: ur5e
world_frame: base_link
# base_link -> base_link_inertia (the first joint's parent) and base_link -> base
# (the controller's Base frame) are both rotated pi about z.
base_link_inertia_rpy: [0.0, 0.0, 3.141592653589793]
base_rpy: [0.0, 0.0, 3.141592653589793]
joints:
  - name: shoulder_pan_joint
    child: shoulder_link
    xyz: [0.0, 0.0, 0.1625]
    rpy: [0.0, 0.0, 0.0]
  - name: shoulder_lift_joint
    child: upper_arm_link
    xyz: [0.0, 0.0, 0.0]
    rpy: [1.570796327, 0.0, 0.0]
  - name: elbow_joint
    child: forearm_link
    xyz: [-0.425, 0.0, 0.0]
    rpy: [0.0, 0.0, 0.0]
  - name: wrist_1_joint
    child: wrist_1_link
    xyz: [-0.3922, 0.0, 0.1333]
    rpy: [0.0, 0.0, 0.0]
  - name: wrist_2_joint
    child: wrist_2_link
    xyz: [0.0, -0.0997, -2.044881182297852e-11]
    rpy: [1.570796327, 0.0, 0.0]
  - name: wrist_3_joint
    child: wrist_3_link
    xyz: [0.0, 0.09959999999999999, -2.042830148012698e-11]
    rpy: [1.570796326589793, 3.141592653589793, 3.141592653589793]
links:
  shoulder_link:
    mass: 3.761
    com: [0.0, -0.00193, -0.02561]
    inertia_rpy: [1.570796326794897, 0.0, 0.0]
    inertia: {ixx: 0.00700210, ixy: 0.00000073, ixz: -0.00001053, iyy: 0.00648091, iyz: 0.00049994, izz: 0.00657286}
  upper_arm_link:
    mass: 8.058
    com: [-0.2125, 0.0, 0.11336]
    inertia_rpy: [0.0, 0.0, 0.0]
    inertia: {ixx: 0.01505885, ixy: -0.00005400, ixz: 0.00000563, iyy: 0.33388086, iyz: -0.00000181, izz: 0.33247207}
  forearm_link:
    mass: 2.846
    com: [-0.2422, 0.0, 0.0265]
    inertia_rpy: [0.0, 0.0, 0.0]
    inertia: {ixx: 0.00399632, ixy: -0.00001365, ixz: 0.00137272, iyy: 0.07879254, iyz: -0.00000660, izz: 0.07848510}
  wrist_1_link:
    mass: 1.37
    com: [0.0, -0.01634, -0.0018]
    inertia_rpy: [1.570796326794897, 0.0, 0.0]
    inertia: {ixx: 0.00165491, ixy: -0.00000282, ixz: -0.00000438, iyy: 0.00135962, iyz: 0.00010157, izz: 0.00126279}
  wrist_2_link:
    mass: 1.3
    com: [0.0, 0.01634, -0.0018]
    inertia_rpy: [-1.570796326794897, 0.0, 0.0]
    inertia: {ixx: 0.00135617, ixy: -0.00000274, ixz: 0.00000444, iyy: 0.00127827, iyz: -0.00005048, izz: 0.00096614}
  wrist_3_link:
    mass: 0.365
    com: [0.0, 0.0, -0.001159]
    inertia_rpy: [0.0, 0.0, 0.0]
    inertia: {ixx: 0.00018694, ixy: 0.00000006, ixz: -0.00000017, iyy: 0.00018908, iyz: -0.00000092, izz: 0.00025756}
# Fixed frames on wrist_3_link (ur_macro.xacro).
flange_rpy: [0.0, -1.5707963267948966, -1.5707963267948966]   # wrist_3_link -> flange
tool0_rpy: [1.5707963267948966, 0.0, 1.5707963267948966]      # flange -> tool0 (z out of the flange)
ft_frame_rpy: [3.141592653589793, 0.0, 0.0]                    # wrist_3_link -> ft_frame
# Joint limits (joint_limits.yaml): effort [N m], velocity [rad/s], position [rad].
limits:
  effort: [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]
  velocity: [3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793]
  position_min: [-6.283185307179586, -6.283185307179586, -3.141592653589793, -6.283185307179586, -6.283185307179586, -6.283185307179586]
  position_max: [6.283185307179586, 6.283185307179586, 3.141592653589793, 6.283185307179586, 6.283185307179586, 6.283185307179586]
# UR's DH table of the same robot (cross-check of the kinematics; DH base = `base`).
dh:
  a: [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0]
  d: [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996]
  alpha: [1.5707963267948966, 0.0, 0.0, 1.5707963267948966, -1.5707963267948966, 0.0]
