"""Keep a node's copies of the actuator's spool parameters equal to the actuator's own.

The workspace node and the tip controller declare the spool mapping (``actuation.*``) to
compute with it; the actuator owns it (its params file, and ``~/zero``, which stores a new
``actuation.zero_angle``). An :class:`ActuatorFollower` listens to ``/parameter_events``
and, when the actuator declares or changes a followed parameter, sets the node's copy to
the actuator's value (through the node's own checks, which may refuse it: then the node
keeps its values and says why); a set of a followed parameter from anywhere else is
refused (:meth:`ActuatorFollower.refusal`), so the two nodes cannot disagree.
"""

from __future__ import annotations

import threading
from typing import Iterable, Optional, Sequence

from rcl_interfaces.msg import ParameterEvent, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import qos_profile_parameter_events

from cdsm_ros.numfmt import num
from cdsm_ros.workspace_box import SPOOL_PARAMS

#: The spool mapping's parameters (``actuation.*``), which the workspace node and the tip
#: controller follow.
SPOOL_FOLLOWED = tuple(f'actuation.{name}' for name in SPOOL_PARAMS)

#: Why a set of a followed parameter from outside is refused.
FOLLOW_REASON = ('{name} follows the actuator ({actuator}): it changes with the actuator '
                 "(its ~/zero stores a new zero_angle) or with this node's params file, "
                 'never directly')


def _plain(value):
    """Return an array-like parameter value as a list of floats (other values as they are)."""
    if isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):
        return [float(v) for v in value]
    return value


def _numbers(value) -> str:
    if isinstance(value, list):
        return '[' + ', '.join(_numbers(v) for v in value) + ']'
    return num(value) if isinstance(value, float) else repr(value)


class ActuatorFollower:
    """Follow the actuator's values of ``followed`` (see the module docstring).

    Parameters
    ----------
    node : rclpy.node.Node
        The node whose declared parameters follow.
    actuator_name : str
        The actuator's node name, resolved in ``node``'s namespace like a topic name.
    followed : sequence of str
        Full parameter names (``actuation.zero_angle``, ...), declared by ``node``.
    """

    def __init__(self, node: Node, actuator_name: str, followed: Sequence[str]) -> None:
        self._node = node
        self.followed = tuple(followed)
        ns = node.get_namespace().rstrip('/')
        #: Fully qualified name of the node whose parameters are followed.
        self.actuator_fqn = (actuator_name if actuator_name.startswith('/')
                             else f'{ns}/{actuator_name}')
        self._following: Optional[int] = None     # thread id while taking the actuator's
        node.create_subscription(ParameterEvent, '/parameter_events', self._on_event,
                                 qos_profile_parameter_events)

    def refusal(self, parameters: Iterable[Parameter]) -> Optional[SetParametersResult]:
        """Return the refusal of a set that changes a followed parameter from outside."""
        if self._following == threading.get_ident():
            return None
        names = [p.name for p in parameters if p.name in self.followed]
        if not names:
            return None
        return SetParametersResult(successful=False, reason=FOLLOW_REASON.format(
            name=', '.join(names), actuator=self.actuator_fqn))

    def _on_event(self, event: ParameterEvent) -> None:
        """Take the actuator's new values (declared at its start or changed)."""
        if event.node != self.actuator_fqn:
            return
        node = self._node
        changes = {}
        for parameter in (*event.new_parameters, *event.changed_parameters):
            if parameter.name in self.followed:
                value = _plain(parameter_value_to_python(parameter.value))
                if value != _plain(node.get_parameter(parameter.name).value):
                    changes[parameter.name] = value
        if not changes:
            return
        self._following = threading.get_ident()
        try:
            result = node.set_parameters_atomically(
                [Parameter(name, value=value) for name, value in changes.items()])
        except Exception as exc:     # noqa: B902 - a wrong type: keep running, say why
            result = SetParametersResult(successful=False, reason=f'{type(exc).__name__}: '
                                                                  f'{exc}')
        finally:
            self._following = None
        text = ', '.join(f'{name} = {_numbers(value)}' for name, value in changes.items())
        if result.successful:
            node.get_logger().info(f'{text}: taken from {self.actuator_fqn}')
        else:
            node.get_logger().warning(f'{text} from {self.actuator_fqn} not taken: '
                                      f'{result.reason}; keeping the previous values')
