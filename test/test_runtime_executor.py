"""The executor a node runs on: the one its class names (``EXECUTOR``), in a main and a suite.

A node executable's ``main`` (``run([NodeClass], ...)``) and the suite's
:class:`~cdsm_ros.ros.runtime.NodeThreadsExecutor` both spin a node on the executor its
class names, and on the SingleThreadedExecutor when it names none. The executors here are
real ones; the factory only notes that it was called.

At rest a node's thread waits for work, not for a tenth of a second: the main thread watches
the stop flag, and the shutdown ends the node threads' wait.
"""

import time
from typing import List

import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from waits import wait_until

from cdsm_ros.ros import runtime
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


class Counted:
    """A real executor (``make(context=...)``) whose ``spin_once`` calls are counted."""

    made: List['Counted'] = []

    def __init__(self, make, context=None) -> None:
        self._executor = make(context=context)
        self.spins = 0
        Counted.made.append(self)

    def add_node(self, node) -> bool:
        return self._executor.add_node(node)

    def spin_once(self, timeout_sec=None) -> None:
        self.spins += 1
        self._executor.spin_once(timeout_sec=timeout_sec)

    def create_task(self, callback):
        return self._executor.create_task(callback)

    def shutdown(self, timeout_sec=None) -> bool:
        return self._executor.shutdown()


def counted(make):
    """Return an executor factory of :class:`Counted` executors of ``make``."""
    return lambda context=None: Counted(make, context)


class Idle(Node):
    """A node with nothing to do, on a counted SingleThreadedExecutor."""

    EXECUTOR = staticmethod(counted(SingleThreadedExecutor))

    def __init__(self, **kwargs) -> None:
        super().__init__('idle_executor_probe', **kwargs)


@pytest.mark.parametrize('make', [SingleThreadedExecutor, EventsExecutor],
                         ids=['single_threaded', 'events'])
def test_at_rest_a_node_thread_waits_for_work_and_the_shutdown_ends_the_wait(ros, make,
                                                                             monkeypatch):
    # 1.5 s at rest: one or two spins of the node's thread, not 15 (a 0.1 s timeout). Then
    # a wait of a minute is ended by the shutdown: every thread is gone well before 10 s.
    Counted.made.clear()
    suite = NodeThreadsExecutor(ros.context, node_executor=counted(make))
    node = Node('idle_thread_probe', context=ros.context)
    try:
        suite.add_node(node)
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            suite.spin_once(timeout_sec=0.1)
        assert 1 <= Counted.made[0].spins <= 3
        monkeypatch.setattr(runtime, 'NODE_SPIN_TIMEOUT', 60.0)
        spins = Counted.made[0].spins
        wait_until(lambda: Counted.made[0].spins > spins, 5.0,
                   'the next spin, a wait of 60 s')
        assert suite.shutdown(timeout_sec=10.0)
    finally:
        suite.shutdown()
        node.destroy_node()


def test_a_main_spins_its_node_in_a_thread_that_waits_for_work():
    # The node executable's main: 1.5 s at rest, the main thread checking `done` every
    # 0.1 s, the node's executor (the one its class names) spun once or twice, not 15 times.
    Counted.made.clear()
    end = time.monotonic() + 1.5
    status = run([Idle], ['--ros-args'], command='idle', done=lambda nodes:
                 time.monotonic() >= end)
    assert status == 0 and len(Counted.made) == 1
    assert 1 <= Counted.made[0].spins <= 3
