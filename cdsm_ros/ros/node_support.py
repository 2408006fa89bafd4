"""Shared pieces of the cdsm_ros nodes: parameter descriptors and the Jazzy ``main`` pattern.

Every node declares its parameters through :func:`declare`, so each one carries a description
with its unit and, for numbers, a range that ``ros2 param describe`` shows and rcl enforces.
"""

from __future__ import annotations

import threading
from typing import Callable, Optional, Sequence, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rcl_interfaces.msg import ParameterType
import rclpy
from rclpy.context import Context
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.exceptions import InvalidParameterValueException, ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.task import Future

_TYPES = {
    bool: ParameterType.PARAMETER_BOOL,
    int: ParameterType.PARAMETER_INTEGER,
    float: ParameterType.PARAMETER_DOUBLE,
    str: ParameterType.PARAMETER_STRING,
}
_ARRAY_TYPES = {
    bool: ParameterType.PARAMETER_BOOL_ARRAY,
    int: ParameterType.PARAMETER_INTEGER_ARRAY,
    float: ParameterType.PARAMETER_DOUBLE_ARRAY,
    str: ParameterType.PARAMETER_STRING_ARRAY,
}

N = TypeVar('N', bound=Node)


def declare(node: Node, name: str, default, description: str, *,
            minimum: Optional[float] = None, maximum: Optional[float] = None,
            read_only: bool = False, dynamic_typing: bool = False):
    """Declare one parameter with a descriptor and return its value.

    Parameters
    ----------
    node : rclpy.node.Node
        The node that owns the parameter.
    name : str
        Parameter name (dotted, e.g. ``'robot.cable_offset'``).
    default : bool, int, float, str or list of one of them
        Default value; its Python type fixes the parameter type. A list default must not be
        empty (ROS cannot infer the element type of ``[]``).
    description : str
        What it is, **with its unit** (e.g. ``'spool radius per motor [m]'``).
    minimum, maximum : float, optional
        Inclusive range for a scalar int or float parameter (enforced by rcl). For arrays the
        range goes into the description and the node validates the elements itself.
    read_only : bool
        True where a change needs a restart (CAN interface, node ids, ...).
    dynamic_typing : bool
        Allow the type to change (rarely wanted).

    Returns
    -------
    The parameter's value after overrides (params file, command line).
    """
    is_array = isinstance(default, (list, tuple))
    if is_array:
        if not default:
            raise ValueError(f'parameter {name!r}: a list default must not be empty')
        elem = type(default[0])
        elem = float if any(isinstance(v, float) for v in default) else elem
        ptype = _ARRAY_TYPES[elem]
        default = [elem(v) for v in default]
    else:
        ptype = _TYPES[type(default)]
    descriptor = ParameterDescriptor(
        name=name, type=ptype, description=description, read_only=read_only,
        dynamic_typing=dynamic_typing)
    if minimum is not None or maximum is not None:
        lo = -float('inf') if minimum is None else minimum
        hi = float('inf') if maximum is None else maximum
        if ptype == ParameterType.PARAMETER_INTEGER:
            descriptor.integer_range = [IntegerRange(
                from_value=int(max(lo, -2 ** 63)), to_value=int(min(hi, 2 ** 63 - 1)), step=1)]
        elif ptype == ParameterType.PARAMETER_DOUBLE:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(max(lo, -1.7e308)), to_value=float(min(hi, 1.7e308)),
                step=0.0)]
        else:
            descriptor.additional_constraints = f'each element in [{lo}, {hi}]'
    try:
        return node.declare_parameter(name, default, descriptor).value
    except InvalidParameterTypeException as exc:
        # The usual trap: `100` in a params file for a double parameter.
        hint = ' (write numbers with a decimal point, e.g. 100.0, not 100)' \
            if ptype in (ParameterType.PARAMETER_DOUBLE,
                         ParameterType.PARAMETER_DOUBLE_ARRAY) else ''
        raise ValueError(f'parameter {name!r} has the wrong type: {exc}{hint}') from None
    except InvalidParameterValueException as exc:
        raise ValueError(f'parameter {name!r}: {exc} ({description})') from None


#: What a node's start-up can raise for bad configuration: reported in one line, exit 1.
STARTUP_ERRORS = (ValueError, RuntimeError, OSError, ParameterException)


class NodeThreadsExecutor:
    """Spin each node on its own SingleThreadedExecutor in its own thread.

    The suite's multi-threaded executor. Measured on this project's 2-core machine with the
    four suite nodes in one process: rclpy's MultiThreadedExecutor ran the actuator's
    100 Hz control timer at 26-46 Hz (motor_states), while one executor per node keeps it
    at 100 Hz; and a slow callback of one node still cannot hold up another. The interface
    is the part of ``rclpy.executors.Executor`` the suite uses.
    """

    def __init__(self, context: Optional[Context] = None) -> None:
        self._context = context or rclpy.get_default_context()
        self._executors: list = []
        self._threads: list = []
        self._stop = threading.Event()
        self._error: Optional[BaseException] = None

    def add_node(self, node: Node) -> bool:
        """Give ``node`` an executor of its own (started by the next spin call)."""
        executor = SingleThreadedExecutor(context=self._context)
        executor.add_node(node)
        self._executors.append(executor)
        return True

    def _run(self, executor: Executor) -> None:
        try:
            while not self._stop.is_set() and self._context.ok():
                executor.spin_once(timeout_sec=0.1)
        except ExternalShutdownException:
            pass
        except BaseException as exc:  # noqa: B902 - a callback's error ends the suite
            self._error = self._error or exc
        finally:
            self._stop.set()

    def _start(self) -> None:
        for executor in self._executors[len(self._threads):]:
            thread = threading.Thread(target=self._run, args=(executor,), daemon=True,
                                      name=f'executor-{len(self._threads)}')
            self._threads.append(thread)
            thread.start()

    def _wait(self, done: Callable[[], bool]) -> None:
        self._start()
        while not done() and not self._stop.wait(0.05):
            if not self._context.ok():
                break
        if self._error is not None:
            raise self._error

    def spin(self) -> None:
        """Run until :meth:`shutdown`, a shutdown of the context, or a callback's error."""
        self._wait(lambda: False)

    def spin_until_future_complete(self, future: Future) -> None:
        """Run until ``future`` is done (or as :meth:`spin` ends)."""
        self._wait(future.done)

    def shutdown(self, timeout_sec: Optional[float] = None) -> bool:
        """Stop the threads, waiting for the callbacks in progress, and the executors."""
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout_sec)
        for executor in self._executors:
            executor.shutdown()
        return not any(t.is_alive() for t in self._threads)


def spin_node(node_factory: Callable[[], N], args: Optional[Sequence[str]] = None,
              executor_factory: Callable[[], Executor] = SingleThreadedExecutor) -> int:
    """Run one node the Jazzy way: init, spin, and always destroy the node and shut down.

    Parameters
    ----------
    node_factory : callable
        Builds the node (called after ``rclpy.init``).
    args : sequence of str, optional
        Command-line arguments (``--ros-args ...``); ``None`` means ``sys.argv``.
    executor_factory : callable
        Executor to spin with.

    Returns
    -------
    int
        Process exit status: 0 on Ctrl-C or external shutdown, 1 if the node could not start.
    """
    rclpy.init(args=args)
    node = None
    try:
        node = node_factory()
        executor = executor_factory()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except STARTUP_ERRORS as exc:
        # Configuration errors (bad parameters, CAN interface missing) end the process with a
        # one-line reason instead of a traceback.
        logger = node.get_logger() if node is not None else rclpy.logging.get_logger('cdsm')
        logger.fatal(f'{exc}')
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
