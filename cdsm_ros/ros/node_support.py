"""Shared pieces of the cdsm_ros nodes: parameter descriptors and the node runtime.

Every node declares its parameters through :func:`declare`, so each one carries a description
with its unit and, for numbers, a range that ``ros2 param describe`` shows and rcl enforces.

The runtime (the Jazzy ``main`` pattern, made safe against signals) is one order for every
command: :class:`StopRequest` turns SIGINT and SIGTERM into a flag, :func:`init` starts rclpy
without its own signal handlers, the main thread spins until the flag is set
(:func:`spin_until`), then :func:`shutdown` stops the executor threads, destroys the nodes
(the actuator node makes the drives idle through the driver, the recorder closes its bag) and
shuts the context down; :func:`report_drives` prints the one line saying the drives are idle.

Before any of that, :func:`command_line` answers ``--help`` / ``-h`` (given before
``--ros-args``) with the node module's docstring and its parameter table
(:class:`ParameterDoc`, the module's ``HELP_PARAMETERS``, built from the same specs the node
declares from), and refuses any other plain argument there: exit 0 or 2, without
initialising rclpy or opening anything.
"""

from __future__ import annotations

from dataclasses import dataclass
import logging
import os
import signal
import sys
import textwrap
import threading
from types import FrameType
from typing import Any, Callable, Dict, Iterable, List, Mapping, Optional, Sequence, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rcl_interfaces.msg import ParameterType
import rclpy
from rclpy.context import Context
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.exceptions import InvalidParameterValueException, ParameterException
from rclpy.executors import Executor, ExternalShutdownException, ShutdownException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from cdsm_ros import entry
from cdsm_ros.params import ACTUATION, Param, ROBOT, Spec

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


@dataclass(frozen=True)
class ParameterDoc:
    """One parameter as :func:`declare` declares it, for a node's ``--help``.

    Attributes
    ----------
    name : str
        Full (dotted) name.
    default : bool, int, float, str or list of one of them
        Default value (its type is the parameter's type).
    description : str
        What it is, with its unit.
    minimum, maximum : float, optional
        Inclusive range (for arrays: of each element).
    read_only : bool
        True where a change needs a restart.
    """

    name: str
    default: Any
    description: str
    minimum: Optional[float] = None
    maximum: Optional[float] = None
    read_only: bool = False

    @classmethod
    def of(cls, param: Param, read_only: Optional[bool] = None,
           default: Any = None) -> 'ParameterDoc':
        """Return the doc of a spec entry; ``read_only`` and ``default`` replace the entry's."""
        return cls(param.name, param.value if default is None else default, param.text,
                   param.minimum, param.maximum,
                   param.read_only if read_only is None else read_only)


def spec_parameter_docs(spec: Spec, names: Optional[Iterable[str]] = None,
                        read_only: Optional[bool] = None,
                        defaults: Optional[Mapping[str, Any]] = None) -> List[ParameterDoc]:
    """Docs of entries of a parameter spec (:mod:`cdsm_ros.params`), as a node declares them.

    ``names`` (full or local) picks and orders entries (default: all); ``read_only``
    replaces the spec's flag and ``defaults`` (by full name) its defaults, for this node.
    :func:`cdsm_ros.ros.parameters.declare_spec` declares exactly these.
    """
    defaults = defaults or {}
    return [ParameterDoc.of(p, read_only, defaults.get(p.name)) for p in spec.select(names)]


def robot_parameter_docs(read_only: Optional[bool] = None) -> List[ParameterDoc]:
    """Docs of the ``robot.*`` parameters, as ``declare_robot_parameters`` declares them."""
    return spec_parameter_docs(ROBOT, read_only=read_only)


def actuation_parameter_docs(names: Optional[Iterable[str]] = None,
                             read_only: Optional[bool] = None) -> List[ParameterDoc]:
    """Docs of ``actuation.<name>``, as ``declare_actuation_parameters`` declares them."""
    return spec_parameter_docs(ACTUATION, names, read_only=read_only)


def _show(value: Any) -> str:
    """Write a value as a params file (YAML) does."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_show(v) for v in value) + ']'
    return repr(value)


def _bound(value: float) -> str:
    return f'{value:g}' if isinstance(value, float) else str(value)


def parameter_lines(docs: Sequence[ParameterDoc], width: int = 95) -> List[str]:
    """Lines of the parameter table of ``--help``: name = default, range, flags, description."""
    lines = []
    for doc in docs:
        head = f'  {doc.name} = {_show(doc.default)}'
        if doc.minimum is not None or doc.maximum is not None:
            lo = '-inf' if doc.minimum is None else _bound(doc.minimum)
            hi = 'inf' if doc.maximum is None else _bound(doc.maximum)
            each = 'each in' if isinstance(doc.default, (list, tuple)) else 'in'
            head += f'  ({each} [{lo}, {hi}])'
        if doc.read_only:
            head += '  read-only'
        lines.append(head)
        lines.extend(textwrap.wrap(doc.description, width, initial_indent=' ' * 6,
                                   subsequent_indent=' ' * 6))
    return lines


def usage(command: str, doc: Optional[str],
          parameters: Optional[Mapping[str, Sequence[ParameterDoc]]]) -> str:
    """Return the ``--help`` text of a node executable.

    Parameters
    ----------
    command : str
        Executable name.
    doc : str, optional
        The node module's docstring (what it does, its topics and services).
    parameters : mapping of str to sequence of ParameterDoc, optional
        Parameter tables by node name (one node; several for ``bringup``). None: the
        docstring is all there is.

    Returns
    -------
    str
        Usage line, docstring, options, parameters.
    """
    lines = [f'usage: {command} [-h] [--ros-args [-p NAME:=VALUE] [--params-file FILE] '
             '[-r __ns:=/NS] ...]', '']
    if doc:
        lines += [textwrap.dedent(doc).strip(), '']
    lines += ['options:', '  -h, --help  show this text and exit (before --ros-args; nothing '
              'is started)', '']
    if parameters:
        for node, docs in parameters.items():
            lines.append(f'parameters of {node} (units in [...]; `ros2 param describe` '
                         'shows the same):')
            lines += parameter_lines(docs)
            lines.append('')
    else:
        lines += ['parameters: as listed above; `ros2 param describe <node> <name>` shows '
                  'each one with its range', '']
    return '\n'.join(lines)


def _plain_arguments(args: Optional[Sequence[str]]) -> List[str]:
    """Return the arguments before ``--ros-args`` (``None``: ``sys.argv`` less the program)."""
    argv = [str(a) for a in (sys.argv[1:] if args is None else args)]
    if args is not None and argv and sys.argv and argv[0] == sys.argv[0]:
        argv = argv[1:]                     # a whole argv (rclpy.init takes either)
    return argv[:argv.index('--ros-args')] if '--ros-args' in argv else argv


def command_name(default: str = 'cdsm') -> str:
    """Name of the running executable: the console script's, else ``sys.argv[0]``'s."""
    name = entry.command_name()
    if name:
        return name
    base = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else ''
    base = base[:-3] if base.endswith('.py') else base
    return base if base and base not in ('-c', '__main__', 'pytest') else default


def command_line(args: Optional[Sequence[str]], command: str,
                 module: Optional[str]) -> Optional[int]:
    """Answer ``--help`` and refuse unknown plain arguments, before anything starts.

    Parameters
    ----------
    args : sequence of str, optional
        The command line (``None``: ``sys.argv``); only what precedes ``--ros-args`` is
        looked at (rclpy takes the rest).
    command : str
        Executable name, for the usage line and the error.
    module : str, optional
        The node module: its docstring and its ``HELP_PARAMETERS`` (a mapping of node name
        to a :class:`ParameterDoc` sequence) make the help.

    Returns
    -------
    int or None
        0 after printing the help on stdout, 2 after a one-line error on stderr, None when
        the node should run.
    """
    plain = _plain_arguments(args)
    if any(arg in ('-h', '--help') for arg in plain):
        mod = sys.modules.get(module) if module else None
        print(usage(command, getattr(mod, '__doc__', None),
                    getattr(mod, 'HELP_PARAMETERS', None)), flush=True)
        return 0
    if plain:
        print(f'{command}: error: unrecognized argument {plain[0]!r} (ROS arguments go after '
              '--ros-args; --help for the usage)', file=sys.stderr, flush=True)
        return 2
    return None


#: What a node's start-up can raise for bad configuration: reported in one line, exit 1.
STARTUP_ERRORS = (ValueError, RuntimeError, OSError, ParameterException)

#: The signals that stop a command cleanly (Ctrl-C; kill, systemd, ros2 launch).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopRequest:
    """SIGINT and SIGTERM as a request to stop, which the main thread acts on in order.

    rclpy's own handlers (what ``rclpy.init`` installs for the default context) shut the
    context down inside the signal, under running executor threads, timers and node creation:
    a publisher then fails, a wait set cannot be built, the next node is refused, and the
    command ends with an rcl error. Here a signal only sets a flag: the main thread sees it at
    its next check (:func:`spin_until` checks every 0.1 s) and unwinds through
    :func:`shutdown`. A second signal during the shutdown changes nothing: the shutdown is
    already under way, and stopping it halfway would leave drives enabled or a bag open.

    Use it as a context manager around the whole command, with :func:`init`. On exit the
    previous handlers come back, unless a signal was received: the process is then on its way
    out, and the signals are ignored from there on (``SIG_IGN``, which the interpreter keeps
    while it finalises, where it would reset a Python handler to the default and a late
    second Ctrl-C would kill the process). Outside the main thread (where Python runs no
    signal handler) it installs nothing and only :meth:`request` sets the flag.
    """

    def __init__(self, signals: Sequence[int] = STOP_SIGNALS) -> None:
        self._signals = tuple(signals)
        self._event = threading.Event()
        self._previous: Dict[int, object] = {}
        self.signum: Optional[int] = None

    @property
    def requested(self) -> bool:
        """True once a stop was asked for, by a signal or by :meth:`request`."""
        return self._event.is_set()

    @property
    def reason(self) -> str:
        """What asked for the stop: ``'SIGINT'``, ``'SIGTERM'``, ``'request'`` or ``''``."""
        if self.signum is not None:
            return signal.Signals(self.signum).name
        return 'request' if self.requested else ''

    def request(self) -> None:
        """Ask the command to stop (what a signal does)."""
        self._event.set()

    def wait(self, timeout: Optional[float] = None) -> bool:
        """Wait up to ``timeout`` s for a stop request; return :attr:`requested`."""
        return self._event.wait(timeout)

    def _handle(self, signum: int, frame: Optional[FrameType]) -> None:
        # Only a flag: no I/O and no rclpy call from a signal handler.
        if not self._event.is_set():
            self.signum = signum
            self._event.set()

    def install(self) -> 'StopRequest':
        """Install the handlers (main thread only; elsewhere a no-op)."""
        if threading.current_thread() is threading.main_thread() and not self._previous:
            for signum in self._signals:
                self._previous[signum] = signal.signal(signum, self._handle)
            # A signal that arrived while the process was still loading (cdsm_ros.entry
            # noted it) is this command's stop request.
            early = entry.pending()
            if early is not None:
                self._handle(early, None)
        return self

    def restore(self) -> None:
        """Put the previous handlers back."""
        previous, self._previous = self._previous, {}
        for signum, handler in previous.items():
            signal.signal(signum, handler)

    def __enter__(self) -> 'StopRequest':
        return self.install()

    def __exit__(self, *exc_info) -> None:
        if self.signum is None:
            self.restore()
        elif self._previous:
            for signum in self._signals:
                signal.signal(signum, signal.SIG_IGN)


def init(args: Optional[Sequence[str]] = None, context: Optional[Context] = None) -> None:
    """Initialise rclpy without its signal handlers (use :class:`StopRequest` instead)."""
    rclpy.init(args=None if args is None else list(args), context=context,
               signal_handler_options=SignalHandlerOptions.NO)


def spin_until(executor, done: Callable[[], object], period: float = 0.1) -> None:
    """Spin ``executor`` until ``done()`` is true, checking it at least every ``period`` s.

    ``executor`` is an rclpy executor or a :class:`NodeThreadsExecutor`. Raises
    ``ExternalShutdownException`` if the context is shut down elsewhere.
    """
    while not done():
        executor.spin_once(timeout_sec=period)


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
        self._shut_down = False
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
        except (ExternalShutdownException, ShutdownException):
            pass
        except BaseException as exc:  # noqa: B902 - a callback's error ends the suite
            # Once the context is shut down (from elsewhere), rcl calls fail as a consequence:
            # that is the shutdown, not a callback's error.
            if self._context.ok():
                self._error = self._error or exc
        finally:
            self._stop.set()

    def _start(self) -> None:
        for executor in self._executors[len(self._threads):]:
            thread = threading.Thread(target=self._run, args=(executor,), daemon=True,
                                      name=f'executor-{len(self._threads)}')
            self._threads.append(thread)
            thread.start()

    def _check(self) -> None:
        if self._error is not None:
            raise self._error
        if self._shut_down:
            raise ShutdownException()
        if not self._context.ok():
            raise ExternalShutdownException()

    def _wait(self, done: Callable[[], bool]) -> None:
        self._start()
        while not done() and not self._stop.wait(0.05):
            if not self._context.ok():
                break
        if self._error is not None:
            raise self._error

    def spin_once(self, timeout_sec: Optional[float] = None) -> None:
        """Let the node threads run for up to ``timeout_sec`` s (less if they stop).

        Raises a callback's error, ``ShutdownException`` after :meth:`shutdown` and
        ``ExternalShutdownException`` once the context is shut down, so a loop of calls
        (:func:`spin_until`) always ends.
        """
        self._check()
        self._start()
        self._stop.wait(timeout_sec)
        self._check()

    def spin(self) -> None:
        """Run until :meth:`shutdown`, a shutdown of the context, or a callback's error."""
        self._wait(lambda: False)

    def spin_until_future_complete(self, future: Future) -> None:
        """Run until ``future`` is done (or as :meth:`spin` ends)."""
        self._wait(future.done)

    def shutdown(self, timeout_sec: Optional[float] = None) -> bool:
        """Stop the threads, waiting for the callbacks in progress, and the executors."""
        self._shut_down = True
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout_sec)
        for executor in self._executors:
            executor.shutdown()
        return not any(t.is_alive() for t in self._threads)


#: Longest wait for the executor threads to finish their callbacks at shutdown [s]; the
#: nodes (and so the drives) are then shut down anyway.
SHUTDOWN_TIMEOUT = 10.0


def shutdown(nodes: Sequence[Node], executor=None, context: Optional[Context] = None,
             name: str = 'cdsm') -> None:
    """Shut a command down in order: executor, nodes (last created first), context.

    Every step runs even if an earlier one fails (the failure is logged): the actuator node's
    ``destroy_node`` makes the drives idle, and that must happen whatever else went wrong.

    Parameters
    ----------
    nodes : sequence of rclpy.node.Node
        In creation order.
    executor : rclpy executor or NodeThreadsExecutor, optional
        Stopped first, so no callback runs while its node is destroyed.
    context : rclpy.context.Context, optional
        Shut down last (``rclpy.try_shutdown``); default: the global context.
    name : str
        Logger name for the failures.
    """
    logger = rclpy.logging.get_logger(name)
    if executor is not None:
        try:
            if not executor.shutdown(timeout_sec=SHUTDOWN_TIMEOUT):
                logger.warning(f'callbacks still running after {SHUTDOWN_TIMEOUT:g} s: '
                               'destroying the nodes anyway')
        except Exception as exc:  # noqa: B902 - the nodes must still go
            logger.error(f'executor shutdown failed: {exc!r}')
    for node in reversed(list(nodes)):
        try:
            node.destroy_node()
        except Exception as exc:  # noqa: B902 - the other nodes must still go
            logger.error(f'destroying a node failed: {exc!r}')
    rclpy.try_shutdown(context=context)


class _RosLogHandler(logging.Handler):
    """Forward Python ``logging`` records to a ROS logger (see :func:`forward_logging`)."""

    def __init__(self, name: str, ros_logger) -> None:
        super().__init__()
        self._name = name
        self._ros = ros_logger

    def emit(self, record: logging.LogRecord) -> None:
        # One call site per severity: rclpy refuses a call site whose severity changes.
        level, text = record.levelno, self.format(record)
        try:
            if level >= logging.ERROR:
                self._ros.error(text)
            elif level >= logging.WARNING:
                self._ros.warning(text)
            elif level >= logging.INFO:
                self._ros.info(text)
            else:
                self._ros.debug(text)
        except Exception:  # noqa: B902 - a log line must never break the caller
            self.handleError(record)

    def close(self) -> None:
        logger = logging.getLogger(self._name)
        logger.removeHandler(self)
        if not logger.handlers:
            logger.propagate = True
        super().close()


def forward_logging(name: str, ros_logger) -> logging.Handler:
    """Send the records of the Python logger ``name`` (INFO and up) to ``ros_logger``.

    The libraries log with :mod:`logging` (no rclpy there); a node that owns one forwards
    its logger, so each line appears once, on ``/rosout`` and the console, under the node's
    name. Close the returned handler when the node goes.
    """
    handler = _RosLogHandler(name, ros_logger)
    logger = logging.getLogger(name)
    logger.addHandler(handler)
    if logger.level == logging.NOTSET or logger.level > logging.INFO:
        logger.setLevel(logging.INFO)
    logger.propagate = False      # not also to the root logger's last-resort stderr line
    return handler


def drives_idle(nodes: Sequence[Node]) -> Optional[bool]:
    """Whether the drives of the actuator nodes among ``nodes`` are idle (None: no actuator).

    Call it after :func:`shutdown`: the actuator node's ``destroy_node`` makes its drives
    idle and closes its bus.
    """
    from cdsm_ros.ros.actuator_node import ActuatorNode   # it imports this module
    owners = [n for n in nodes if isinstance(n, ActuatorNode)]
    if not owners:
        return None
    return all(_idle(node) for node in owners)


def _idle(node: Node) -> bool:
    flag = getattr(node, 'drives_idle', None)
    if isinstance(flag, bool):
        return flag
    bus = getattr(node, 'bus', None)
    return bool(bus is not None and bus.closed)


def report_drives(name: str, nodes: Sequence[Node]) -> None:
    """Print ``'<name>: stopped; drives idle'`` on stderr if ``nodes`` had an actuator.

    The one line every command that owns the drives prints as it ends (after
    :func:`shutdown`), whatever ended it: a signal, the end of the job, an error.
    """
    idle = drives_idle(nodes)
    if idle is None:
        return
    state = 'drives idle' if idle else 'drives NOT confirmed idle (see the errors above)'
    print(f'{name}: stopped; {state}', file=sys.stderr, flush=True)


def run_nodes(create: Callable[[], Sequence[Node]], args: Optional[Sequence[str]] = None,
              executor_factory: Callable[[], object] = NodeThreadsExecutor,
              name: Optional[str] = None, *, command: Optional[str] = None,
              module: Optional[str] = None) -> int:
    """Run nodes until SIGINT or SIGTERM: the Jazzy ``main`` pattern, safe against signals.

    Parameters
    ----------
    create : callable
        Builds the nodes (called after :func:`init`), in creation order.
    args : sequence of str, optional
        Command-line arguments (``--ros-args ...``); ``None`` means ``sys.argv``. ``--help``
        before ``--ros-args`` prints the usage and returns 0 (:func:`command_line`).
    executor_factory : callable
        Executor to spin with (an rclpy executor or :class:`NodeThreadsExecutor`).
    name : str, optional
        Name in the log and in the drives line; default: the first node's name.
    command : str, optional
        Executable name for ``--help`` and for a start-up failure before any node exists
        (default: ``name``, else :func:`command_name`).
    module : str, optional
        Module whose docstring and ``HELP_PARAMETERS`` make the help (default: that of
        ``create``).

    Returns
    -------
    int
        Process exit status: 0 on a signal, an external shutdown or ``--help``, 1 if the
        nodes could not start (one FATAL line), 2 for an unknown argument.
    """
    command = command or name or command_name()
    early = command_line(args, command, module or getattr(create, '__module__', None))
    if early is not None:
        return early
    nodes: List[Node] = []
    executor = None
    status = 0
    with StopRequest() as stop:
        init(args)
        try:
            nodes = list(create())
            name = name or (nodes[0].get_name() if nodes else 'cdsm')
            executor = executor_factory()
            for node in nodes:
                executor.add_node(node)
            spin_until(executor, lambda: stop.requested)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except STARTUP_ERRORS as exc:
            # Configuration errors (bad parameters, CAN interface missing) end the process
            # with a one-line reason instead of a traceback.
            # Before the node exists its name is unknown: the executable's stands for it.
            rclpy.logging.get_logger(name or command).fatal(f'{exc}')
            status = 1
        finally:
            shutdown(nodes, executor, name=name or command)
            report_drives(name or command, nodes)
    return status


def spin_node(node_factory: Callable[[], N], args: Optional[Sequence[str]] = None,
              executor_factory: Callable[[], Executor] = SingleThreadedExecutor,
              command: Optional[str] = None) -> int:
    """Run one node the Jazzy way: init, spin, and always destroy the node and shut down.

    See :func:`run_nodes` (SIGINT and SIGTERM stop it cleanly; the actuator node then says
    ``'<node name>: stopped; drives idle'``).

    Parameters
    ----------
    node_factory : callable
        Builds the node (called after ``rclpy.init``).
    args : sequence of str, optional
        Command-line arguments (``--ros-args ...``); ``None`` means ``sys.argv``.
    executor_factory : callable
        Executor to spin with.
    command : str, optional
        Executable name (``--help``, and the logger of a start-up failure before the node
        exists); default: :func:`command_name`.

    Returns
    -------
    int
        Process exit status: 0 on a signal, an external shutdown or ``--help``, 1 if the node
        could not start, 2 for an unknown argument.
    """
    return run_nodes(lambda: [node_factory()], args, executor_factory, command=command,
                     module=getattr(node_factory, '__module__', None))
