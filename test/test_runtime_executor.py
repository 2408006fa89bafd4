"""The executor a node runs on: the one its class names (``EXECUTOR``), in a main and a suite.

A node executable's ``main`` (``run([NodeClass], ...)``) and the suite's
:class:`~cdsm_ros.ros.runtime.NodeThreadsExecutor` both spin a node on the executor its
class names, and on the SingleThreadedExecutor when it names none. The executors here are
real ones; the factory only notes that it was called.
"""

from typing import List

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from cdsm_ros.ros.bringup import create_nodes
from cdsm_ros.ros.kinematics_node import KinematicsNode
from cdsm_ros.ros.runtime import node_executor, NodeThreadsExecutor, run
from cdsm_ros.ros.workspace_node import WorkspaceNode

made: List[SingleThreadedExecutor] = []


def noted(context=None) -> SingleThreadedExecutor:
    """Make a SingleThreadedExecutor and note it."""
    executor = SingleThreadedExecutor(context=context)
    made.append(executor)
    return executor


class Named(Node):
    """A node whose class names its executor."""

    EXECUTOR = staticmethod(noted)

    def __init__(self, **kwargs) -> None:
        super().__init__('named_executor_probe', **kwargs)


def test_node_executor_is_what_the_class_names_else_the_default():
    assert node_executor(Named) is noted
    assert node_executor(Node) is SingleThreadedExecutor
    assert node_executor(create_nodes, default=noted) is noted      # a factory, not a class
    assert node_executor(WorkspaceNode) is SingleThreadedExecutor
    assert node_executor(KinematicsNode) is not SingleThreadedExecutor


def test_a_main_spins_its_node_class_on_the_executor_it_names():
    made.clear()
    status = run([Named], ['--ros-args'], command='named', done=lambda nodes: True)
    assert status == 0 and len(made) == 1


def test_the_suite_gives_each_node_the_executor_its_class_names(ros):
    made.clear()
    suite = NodeThreadsExecutor(ros.context)
    named = Named(context=ros.context)
    plain = Node('plain_executor_probe', context=ros.context)
    try:
        suite.add_node(named)
        assert len(made) == 1 and made[0].get_nodes() == [named]
        suite.add_node(plain)
        assert len(made) == 1                   # the default (SingleThreadedExecutor)
    finally:
        suite.shutdown()
        named.destroy_node()
        plain.destroy_node()
