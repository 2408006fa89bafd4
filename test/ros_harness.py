"""In-process rclpy test harness: a fresh context per test and waits with deadlines.

Usage in a test::

    def test_x(ros):                      # the ``ros`` fixture from conftest.py
        node = ros.add(MyNode(context=ros.context, parameter_overrides=[...]))
        probe = ros.node('probe')
        got = []
        probe.create_subscription(Msg, 'topic', got.append, 10)
        ros.spin_until(lambda: got, timeout=5.0)

Nothing here sleeps for a fixed time: :meth:`RosHarness.spin_until` spins the executor until
the condition holds and fails the test with the condition's description at the deadline.
"""

from __future__ import annotations

import itertools
import time
from typing import Any, Callable, List, Mapping, Optional
import uuid

import rclpy
from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from waits import wait_until

from cdsm_ros.ros.bringup import create_nodes

_names = itertools.count()


class RosHarness:
    """Own one rclpy context, one executor and the nodes added to it."""

    def __init__(self, executor_factory: Callable[..., Executor] = SingleThreadedExecutor):
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = executor_factory(context=self.context)
        self._nodes: List[Node] = []

    def add(self, node: Node) -> Node:
        """Add a node (built with ``context=harness.context``) to the executor."""
        self._nodes.append(node)
        self.executor.add_node(node)
        return node

    def node(self, name: str = 'probe', **kwargs) -> Node:
        """Create and add a plain helper node with a unique name."""
        return self.add(Node(f'{name}_{next(_names)}', context=self.context, **kwargs))

    def suite(self, prefix: str = 'suite', params: Optional[Mapping[str, Any]] = None,
              twin: Optional[str] = None) -> List[Node]:
        """Create bringup's nodes in this context and add them (see :meth:`add`).

        Each suite has a virtual CAN channel of its own (no other test's bus hears its
        drives) and a small workspace not computed at start; ``params`` override those and
        the defaults. :meth:`close` destroys the nodes in reverse order, the actuator (drives
        idle) before the simulator, as ``bringup.destroy_nodes`` does.
        """
        values = {'actuation.channel': f'{prefix}_{uuid.uuid4().hex}',
                  'workspace.samples': 2000, 'workspace.compute_on_start': False,
                  **(params or {})}
        return [self.add(node) for node in create_nodes(values, self.context, twin=twin)]

    def spin_until(self, condition: Callable[[], object], timeout: float = 10.0,
                   what: Optional[str] = None):
        """Spin until ``condition()`` is truthy and return its value; fail at the deadline."""
        return wait_until(condition, timeout, what,
                          step=lambda: self.executor.spin_once(timeout_sec=0.01))

    def spin_for(self, duration: float) -> None:
        """Spin for ``duration`` seconds (to show that something does *not* happen)."""
        deadline = time.monotonic() + duration
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def call(self, client, request, timeout: float = 10.0):
        """Call a service through ``client`` and return the response (spinning meanwhile)."""
        self.spin_until(lambda: client.service_is_ready(), timeout,
                        what=f'service {client.srv_name}')
        future = client.call_async(request)
        self.spin_until(future.done, timeout, what=f'response of {client.srv_name}')
        return future.result()

    def close(self) -> None:
        """Destroy every node, the executor and the context."""
        for node in reversed(self._nodes):
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)


def overrides(params: dict) -> List[Parameter]:
    """Turn ``{'name': value}`` into ``parameter_overrides`` for a node constructor."""
    return [Parameter(name, value=value) for name, value in params.items()]
