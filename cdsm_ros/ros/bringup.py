"""bringup: the whole suite in one process, each node on its own executor thread.

Nodes (each with its own name, all reading the same params file):

- ``motor_sim_node``: the simulated drives, when ``actuation.interface`` is ``virtual`` and
  ``actuation.simulate`` is true (python-can's virtual bus is in-process only, so the
  drives must live in this process);
- ``actuator_node``: motors on CAN (talking to the simulator through the virtual bus, the
  same frames as on ``can0``);
- ``kinematics_node``: cable lengths -> tip pose, backbone, configuration, markers;
- ``workspace_node``: ``~/compute`` workspace statistics;
- ``tip_controller``: tip targets -> cable length commands.
- ``tracker_sim_node`` (:func:`create_nodes` with ``twin``, as ``cdsm run --twin FILE``):
  the twin, a true robot that differs from the model and a simulated tracker of its tip.

Run it with ``ros2 run cdsm_ros bringup --ros-args --params-file config/cdsm.yaml``.
"""

from __future__ import annotations

from typing import Any, Dict, List, Mapping, Optional

from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from cdsm_ros.actuation.config import DEFAULTS as ACTUATION_DEFAULTS
from cdsm_ros.params.file import load_params
from cdsm_ros.ros import actuator_node, kinematics_node, motor_sim_node, tip_controller
from cdsm_ros.ros import workspace_node
from cdsm_ros.ros.actuator_node import ActuatorNode
from cdsm_ros.ros.kinematics_node import KinematicsNode
from cdsm_ros.ros.motor_sim_node import MotorSimNode
from cdsm_ros.ros.runtime import NodeThreadsExecutor, run
from cdsm_ros.ros.tip_controller import TipController
from cdsm_ros.ros.tracker_sim_node import TrackerSimNode
from cdsm_ros.ros.workspace_node import WorkspaceNode
from cdsm_ros.twin import closed_loop_params, TrackerSettings

NODE_NAMES = ('motor_sim_node', 'actuator_node', 'kinematics_node', 'workspace_node',
              'tip_controller')


def _as_overrides(params: Mapping[str, Any]) -> List[Parameter]:
    return [Parameter(name, value=value) for name, value in params.items()]


def resolved(name: str, overrides: Mapping[str, Any], context: Optional[Context]) -> Any:
    """Return the value the nodes will get for an ``actuation.*`` parameter.

    Overrides win, then the params files of the context's ``--ros-args`` (read through a
    short-lived node, the one way rclpy exposes them), then the default.
    """
    kwargs = {'context': context} if context is not None else {}
    probe = Node('bringup_probe', parameter_overrides=_as_overrides(overrides),
                 automatically_declare_parameters_from_overrides=True,
                 start_parameter_services=False, **kwargs)
    try:
        if probe.has_parameter(name):
            return probe.get_parameter(name).value
        return ACTUATION_DEFAULTS[name.split('.', 1)[1]]
    finally:
        probe.destroy_node()


def create_nodes(params: Optional[Mapping[str, Any]] = None,
                 context: Optional[Context] = None, twin: Optional[str] = None) -> List[Node]:
    """Create the suite's nodes in ``context`` (simulator first, so the drives answer).

    Parameters
    ----------
    params : mapping, optional
        Flat overrides (``{'actuation.channel': 'x', ...}``) applied to every node on top of
        the params file given with ``--ros-args --params-file`` and the defaults.
    context : rclpy.context.Context, optional
        Default: the global context.
    twin : str, optional
        Params file of the twin (``config/twin.yaml``): adds ``tracker_sim_node``, which
        reads it on top of the suite's params file (without the ``params`` overrides: the
        true robot's values are the twin file's); the tip controller closes its loop on
        that tracker (:func:`cdsm_ros.twin.closed_loop_params`).

    Returns
    -------
    list of rclpy.node.Node
        In creation order; destroy them in reverse (:func:`destroy_nodes`).
    """
    overrides: Dict[str, Any] = dict(params or {})
    kwargs = {'context': context} if context is not None else {}
    simulate = resolved('actuation.simulate', overrides, context) and \
        resolved('actuation.interface', overrides, context) == 'virtual'
    nodes: List[Node] = []
    try:
        if simulate:
            nodes.append(MotorSimNode('motor_sim_node', parameter_overrides=_as_overrides(
                overrides), **kwargs))
            # The actuator talks to the simulator node over the bus instead of owning one.
            overrides['actuation.simulate'] = False
        nodes.append(ActuatorNode('actuator_node', parameter_overrides=_as_overrides(
            overrides), **kwargs))
        nodes.append(KinematicsNode(parameter_overrides=_as_overrides(overrides), **kwargs))
        nodes.append(WorkspaceNode(parameter_overrides=_as_overrides(overrides), **kwargs))
        tip = dict(overrides)
        if twin:
            # The tip controller closes its loop on the twin's tracker (topic, frame, mount),
            # unless the overrides say otherwise.
            tip = {**closed_loop_params(TrackerSettings.from_params(
                load_params(twin, 'tracker_sim_node'))), **overrides}
        nodes.append(TipController(parameter_overrides=_as_overrides(tip), **kwargs))
        if twin:
            nodes.append(TrackerSimNode(cli_args=['--ros-args', '--params-file', str(twin)],
                                        **kwargs))
    except BaseException:
        destroy_nodes(nodes)
        raise
    return nodes


def destroy_nodes(nodes: List[Node]) -> None:
    """Destroy nodes in reverse order: the actuator (motors idle) before the simulator."""
    for node in reversed(nodes):
        node.destroy_node()


#: Every node's parameters, for ``bringup --help`` (one params file sets them all).
HELP_PARAMETERS = {
    **motor_sim_node.HELP_PARAMETERS, **actuator_node.HELP_PARAMETERS,
    **kinematics_node.HELP_PARAMETERS, **workspace_node.HELP_PARAMETERS,
    **tip_controller.HELP_PARAMETERS,
}


def main(args: Optional[List[str]] = None) -> int:
    """Run the suite until Ctrl-C or SIGTERM (``ros2 run cdsm_ros bringup``; ``--help``).

    Either signal, at any moment (start-up included), stops the suite in order: executor
    threads, nodes (the actuator first: drives idle), context; then ``bringup: stopped;
    drives idle`` on stderr and exit status 0. Status 1 (one FATAL line) if it cannot start.
    """
    return run([create_nodes], args, executor_factory=NodeThreadsExecutor, name='bringup')


if __name__ == '__main__':
    raise SystemExit(main())
