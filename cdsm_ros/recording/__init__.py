"""rosbag2 recording without rosbag2 (no rclpy here): bag writer, QoS, crash recovery.

The ROS side (raw subscriptions, graph discovery) is :mod:`cdsm_ros.ros.recorder`.
"""

from cdsm_ros.recording.bag_writer import BagWriter, jazzy_typestore, make_qos, VERSION

__all__ = ['BagWriter', 'VERSION', 'jazzy_typestore', 'make_qos', 'recover_bag']


def recover_bag(path, output=None):
    """Recover a crashed recording (see :func:`cdsm_ros.recording.recover.recover_bag`)."""
    # Imported here: only recovery needs the ``mcap`` package, recording does not.
    from cdsm_ros.recording.recover import recover_bag as recover
    return recover(path, output)
