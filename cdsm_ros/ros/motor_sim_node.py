"""The motor simulator alone, for a second process on a shared CAN channel (e.g. vcan0).

It reads the same ``actuation.*`` parameters as the actuator node (one params file for the
suite): interface, channel, node_ids, encoder_rate, heartbeat_rate, velocity_limit,
accel_limit. Run the actuator node with ``actuation.simulate: false`` beside it. The
``virtual`` interface is in-process only, so this node is useful with SocketCAN (vcan0).
"""

from __future__ import annotations

from typing import List, Optional

from rclpy.node import Node

from cdsm_ros.actuation.config import PREFIX
from cdsm_ros.actuation.odrive_sim import ODriveSimulator
from cdsm_ros.ros.node_support import actuation_parameter_docs
from cdsm_ros.ros.parameters import declare_actuation_parameters
from cdsm_ros.ros.runtime import run

_USED = ('interface', 'channel', 'node_ids', 'encoder_rate', 'heartbeat_rate',
         'velocity_limit', 'accel_limit')


class MotorSimNode(Node):
    """Simulated drives on ``actuation.interface``/``actuation.channel``.

    Parameters
    ----------
    node_name : str
        ROS node name.
    **kwargs
        Passed to ``rclpy.node.Node``.
    """

    def __init__(self, node_name: str = 'motor_sim_node', **kwargs):
        super().__init__(node_name, **kwargs)
        self.simulator = None
        try:
            p = {k[len(PREFIX):]: v
                 for k, v in declare_actuation_parameters(self, _USED).items()}
            self.simulator = ODriveSimulator(
                list(p['node_ids']), interface=p['interface'], channel=p['channel'],
                encoder_rate=p['encoder_rate'], heartbeat_rate=p['heartbeat_rate'],
                velocity_limit=p['velocity_limit'] or 20.0, accel_limit=p['accel_limit'])
        except Exception:
            self.destroy_node()  # nothing half-open stays behind a failed start
            raise
        self.get_logger().info(
            f'simulating drives {list(p["node_ids"])} on {p["interface"]}:{p["channel"]}')

    def destroy_node(self):
        """Stop the simulator, then the node."""
        if self.simulator is not None:
            self.simulator.close()
        return super().destroy_node()


#: The parameters as the node declares them, for ``motor_sim_node --help``.
HELP_PARAMETERS = {'motor_sim_node': actuation_parameter_docs(_USED)}


def main(args: Optional[List[str]] = None) -> int:
    """Run the simulator node (``ros2 run cdsm_ros motor_sim_node``; ``--help``)."""
    return run([MotorSimNode], args, command='motor_sim_node')


if __name__ == '__main__':
    raise SystemExit(main())
