"""ROS-free core of the twin: robot model, process model, impulse model, optimisation.

Everything here is numpy + Pinocchio; nothing imports rclpy or message types.
"""
