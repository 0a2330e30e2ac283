"""ur5e_impulse_twin: digital twin of a UR5e doing light machining.

The generalized impulse model of Imran, Kim, Woo and Yi (IEEE Access 2022):
``core`` holds the ROS-free mathematics, ``cli`` the ``ur5e-twin`` command.
"""

__version__ = "0.1.0"
