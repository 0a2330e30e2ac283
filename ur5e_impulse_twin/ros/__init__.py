"""The ROS 2 glue: message <-> numpy conversions, the twin node and the sim node (rclpy)."""
