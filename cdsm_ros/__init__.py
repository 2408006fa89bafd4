"""cdsm_ros: kinematics, actuation and ROS 2 nodes for cable-driven soft continuum manipulators.

Subpackages
-----------
kinematics
    Piecewise constant curvature model, cable mapping and workspace (numpy only).
actuation
    Spool mapping, CAN motor protocols, motor bus and simulator (python-can, no ROS).
ros
    The ROS 2 nodes (the only place that imports rclpy).
"""

__version__ = '0.1.0'
