"""The node runtime: how every cdsm_ros command runs its ROS nodes, in one order.

The Jazzy ``main`` pattern (init, create, spin, destroy the nodes, ``rclpy.try_shutdown``;
DESIGN.md section 5) made safe against signals, written once: :func:`run` for the node
executables and :class:`Runtime` for the ``cdsm`` commands that run nodes
(:mod:`cdsm_ros.ros.paper_run`, :mod:`cdsm_ros.ros.record_run`,
:mod:`cdsm_ros.ros.trial_run`). The order:

1. ``--help`` and unknown plain arguments are answered before anything starts
   (:func:`~cdsm_ros.ros.node_support.command_line`; :func:`run` only);
2. :class:`StopRequest` turns SIGINT and SIGTERM into a flag (a signal that
   :mod:`cdsm_ros.entry` noted while the process was still loading counts as well);
3. :func:`init` starts rclpy without its own signal handlers, and the executor is made;
4. the node factories run, each node joining the executor as soon as it exists, so a
   failure halfway still leaves every node made so far to step 6;
5. the nodes spin (each in a thread of its own, :class:`NodeThreadsExecutor`, unless the
   command chose another executor) while the main thread waits until the job is done, the
   flag is set, a deadline passes or the context is shut down elsewhere
   (:meth:`Runtime.spin`);
6. the command's own clean-up (:meth:`Runtime.before_shutdown`, e.g. a job thread that
   publishes), then :func:`shutdown`: the executor threads, the nodes, last created first
   (the actuator node makes the drives idle through the driver, the recorder closes its
   bag), the context;
7. :func:`report_drives` prints ``'<name>: stopped; drives idle'`` when a node owned drives.

Steps 6 and 7 run whatever ended the command: a signal, the end of the job, an error.
Exit status of :func:`run`: 0 after a signal, an external shutdown or ``--help``, 1 when the
nodes cannot start (one FATAL line), 2 for an unknown argument; the job may choose another
(:func:`run`'s ``finish``).
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from types import FrameType
from typing import Callable, Dict, List, Optional, Sequence, Union

import rclpy
from rclpy.context import Context
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, ShutdownException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from cdsm_ros import entry
from cdsm_ros.ros.node_support import command_line, command_name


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


def node_executor(node: Union[Node, type, None],
                  default: Callable[..., Executor] = SingleThreadedExecutor
                  ) -> Callable[..., Executor]:
    """Return the executor (a factory called with ``context=``) a node runs on.

    A node class may name its executor with an ``EXECUTOR`` attribute (the runtime knows no
    node class): ``rclpy.experimental.EventsExecutor`` for a node that wakes at an input's
    rate, where the SingleThreadedExecutor's wait-set rebuild in Python on every wake is
    most of its cost at rest (the kinematics node at 100 Hz ``cable_lengths``: 6.0 % of a
    core on SingleThreadedExecutor, 2.9 % on EventsExecutor; ``bench/bench_idle.py``).
    The EventsExecutor of the pinned rclpy (ros-jazzy-rclpy 7.1.6) has no guard conditions
    and does not await coroutine callbacks (a node with either names the
    SingleThreadedExecutor), and its ``spin()`` busy-loops on a whole core: the runtime only
    calls ``spin_once`` with a timeout (:func:`spin_until`, :class:`NodeThreadsExecutor`).
    Otherwise: ``default``.

    Parameters
    ----------
    node : rclpy.node.Node or node class, optional
        The node, or its class (a node main's factory).
    default : callable
        The executor of a node whose class names none.
    """
    cls = node if isinstance(node, type) else type(node)
    return getattr(cls, 'EXECUTOR', None) or default


#: Longest wait of a node's executor thread for work [s] (:class:`NodeThreadsExecutor`):
#: then it looks at the stop flag and the context. At rest a spin that found nothing costs
#: 0.7 % of a core at 10 spins a second on a SingleThreadedExecutor here, 0.1 % at 1.
NODE_SPIN_TIMEOUT = 1.0


def _nothing() -> None:
    """Do nothing: as a task, end an executor's wait for work."""


class NodeThreadsExecutor:
    """Spin each node on an executor of its own, in a thread of its own.

    The suite's multi-threaded executor, and a node executable's (:func:`run`). Measured on
    this project's 2-core machine with the four suite nodes in one process: rclpy's
    MultiThreadedExecutor ran the actuator's 100 Hz control timer at 26-46 Hz
    (motor_states), while one executor per node keeps it at 100 Hz; and a slow callback of
    one node still cannot hold up another. The interface is the part of
    ``rclpy.executors.Executor`` the suite uses.

    A node's thread waits up to :data:`NODE_SPIN_TIMEOUT` for work, and :meth:`shutdown`
    ends that wait at once: the main thread (which must wake often, to see a signal's stop
    flag) waits on a threading event, which costs far less than a spin of an executor that
    found nothing to do (a SingleThreadedExecutor rebuilds its wait set in Python).

    Each node runs on the executor its class names (:func:`node_executor`), else on
    ``node_executor``.

    Parameters
    ----------
    context : rclpy.context.Context, optional
        Default: the global context.
    node_executor : callable
        The executor of a node whose class names none, called as
        ``node_executor(context=...)``.
    """

    def __init__(self, context: Optional[Context] = None,
                 node_executor: Callable[..., Executor] = SingleThreadedExecutor) -> None:
        self._context = context or rclpy.get_default_context()
        self._node_executor = node_executor
        self._executors: list = []
        self._threads: list = []
        self._stop = threading.Event()
        self._shut_down = False
        self._error: Optional[BaseException] = None

    def add_node(self, node: Node) -> bool:
        """Give ``node`` an executor of its own (started by the next spin call)."""
        executor = node_executor(node, self._node_executor)(context=self._context)
        executor.add_node(node)
        self._executors.append(executor)
        return True

    def _run(self, executor: Executor) -> None:
        try:
            while not self._stop.is_set() and self._context.ok():
                executor.spin_once(timeout_sec=NODE_SPIN_TIMEOUT)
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
        for executor, thread in zip(self._executors, self._threads):
            if thread.is_alive():
                # A task is work: spin_once returns once it ran (wake() only rebuilds the
                # wait set; the EventsExecutor has no guard condition to trigger).
                executor.create_task(_nothing)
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


def drives_idle(nodes: Sequence[Node]) -> Optional[bool]:
    """Whether the drives owned by ``nodes`` are idle (None: no node owns drives).

    A node that owns drives (the actuator node) says so with a ``drives_idle`` attribute of
    its class, true once its ``destroy_node`` has made them idle through the driver; call
    this after :func:`shutdown`. The runtime knows no node class.
    """
    owners = [n for n in nodes if hasattr(type(n), 'drives_idle')]
    if not owners:
        return None
    return all(getattr(node, 'drives_idle') is True for node in owners)


def report_drives(name: str, nodes: Sequence[Node]) -> None:
    """Print ``'<name>: stopped; drives idle'`` on stderr if a node owned drives.

    The one line every command that owns the drives prints as it ends (after
    :func:`shutdown`), whatever ended it: a signal, the end of the job, an error.
    """
    idle = drives_idle(nodes)
    if idle is None:
        return
    state = 'drives idle' if idle else 'drives NOT confirmed idle (see the errors above)'
    print(f'{name}: stopped; {state}', file=sys.stderr, flush=True)


#: A node factory: called once rclpy is initialised, returns one node or several (in
#: creation order).
NodeFactory = Callable[[], Union[Node, Sequence[Node]]]


class Runtime:
    """One command's ROS life, steps 2 to 7 of the module docstring, as a context manager.

    Parameters
    ----------
    name : str, optional
        What the drives line calls the command (``'bringup'``, ``'cdsm run'``); default: the
        first node's name, else ``command``.
    args : sequence of str, optional
        ``rclpy.init`` arguments (``--ros-args ...``); None means ``sys.argv``.
    context : rclpy.context.Context, optional
        The context to initialise and shut down; default: the global one.
    executor_factory : callable
        Called as ``executor_factory(context=...)``: an rclpy executor or a
        :class:`NodeThreadsExecutor`.
    command : str, optional
        The executable's name, for a failure before any node exists (default: ``name``, else
        :func:`~cdsm_ros.ros.node_support.command_name`).
    logger_name : str, optional
        Logger of the shutdown's failure reports (default: :attr:`name`).

    Notes
    -----
    Leaving the ``with`` block runs steps 6 and 7. A ``KeyboardInterrupt`` (Ctrl-C where no
    handler could be installed: outside the main thread) or an ``ExternalShutdownException``
    raised inside the block is a stop like a signal: it is not raised again. Any other
    exception is, after the shutdown.

    Examples
    --------
    >>> with Runtime('cdsm record', context=Context()) as rt:        # doctest: +SKIP
    ...     recorder = rt.add(lambda: Recorder('bag', context=rt.context))
    ...     rt.spin(lambda: recorder.first_message_time is not None, timeout=10.0)
    """

    def __init__(self, name: Optional[str] = None, args: Optional[Sequence[str]] = None, *,
                 context: Optional[Context] = None,
                 executor_factory: Callable[..., object] = SingleThreadedExecutor,
                 command: Optional[str] = None, logger_name: Optional[str] = None) -> None:
        self._name = name
        self.command = command or name or command_name()
        self._logger_name = logger_name
        self._args = args
        self.context = context
        self._executor_factory = executor_factory
        self.stop = StopRequest()
        self.nodes: List[Node] = []
        self.executor = None
        #: True once the spin ended because the context was shut down from elsewhere.
        self.shut_down_elsewhere = False
        self._cleanups: List[Callable[[], None]] = []

    @property
    def name(self) -> str:
        """The command's name in the drives line (see the ``name`` parameter)."""
        if self._name:
            return self._name
        return self.nodes[0].get_name() if self.nodes else self.command

    def __enter__(self) -> 'Runtime':
        self.stop.install()
        try:
            init(self._args, self.context)
            self.executor = self._executor_factory(context=self.context)
        except BaseException:
            self.stop.__exit__(*sys.exc_info())
            rclpy.try_shutdown(context=self.context)
            raise
        return self

    def add(self, factory: NodeFactory):
        """Make nodes with ``factory`` and give them to the executor; return what it made."""
        made = factory()
        for node in ([made] if isinstance(made, Node) else list(made)):
            self.nodes.append(node)
            self.executor.add_node(node)
        return made

    def before_shutdown(self, cleanup: Callable[[], None]) -> None:
        """Run ``cleanup`` first at the end (the last registered first), before the nodes go.

        For a job beside the executor that uses the nodes: stop it and wait for it here.
        """
        self._cleanups.append(cleanup)

    def spin(self, done: Union[Callable[[], object], Future, None] = None, *,
             timeout: Optional[float] = None, period: float = 0.1) -> bool:
        """Spin until ``done``, a stop request, ``timeout`` s or an external shutdown.

        Parameters
        ----------
        done : callable or rclpy.task.Future, optional
            The job's end: a predicate (checked at least every ``period`` s) or a future.
            None: only a stop ends the spin.
        timeout : float, optional
            Longest spin [s] (steady clock).
        period : float
            Longest time between two checks [s].

        Returns
        -------
        bool
            Whether ``done`` holds at the end. A stop request shows in :attr:`stop`; an
            external shutdown also sets :attr:`shut_down_elsewhere` and requests the stop.
        """
        finished = done.done if isinstance(done, Future) else done
        end = None if timeout is None else time.monotonic() + timeout

        def over() -> bool:
            return (self.stop.requested or bool(finished and finished())
                    or (end is not None and time.monotonic() >= end))
        try:
            spin_until(self.executor, over, period)
        except ExternalShutdownException:
            self.shut_down_elsewhere = True
            self.stop.request()
        except KeyboardInterrupt:
            self.stop.request()
        return bool(finished and finished())

    def __exit__(self, exc_type, exc, tb) -> bool:
        name = self.name                    # a destroyed node has no name to ask for
        logger_name = self._logger_name or name
        try:
            for cleanup in reversed(self._cleanups):
                try:
                    cleanup()
                except Exception as error:  # noqa: B902 - the nodes must still go
                    rclpy.logging.get_logger(logger_name).error(
                        f'clean-up before the shutdown failed: {error!r}')
            shutdown(self.nodes, self.executor, self.context, logger_name)
            report_drives(name, self.nodes)
        finally:
            self.stop.__exit__(exc_type, exc, tb)
        stopped = exc_type is not None and issubclass(
            exc_type, (KeyboardInterrupt, ExternalShutdownException))
        if stopped:
            self.stop.request()
        return stopped


def run(factories: Sequence[NodeFactory], args: Optional[Sequence[str]] = None, *,
        executor_factory: Optional[Callable[..., object]] = None,
        name: Optional[str] = None, command: Optional[str] = None,
        module: Optional[str] = None, done: Optional[Callable[[List[Node]], object]] = None,
        period: float = 0.1, finish: Optional[Callable[[Runtime], int]] = None) -> int:
    """Run nodes as an executable's ``main``: the whole order of the module docstring.

    Parameters
    ----------
    factories : sequence of callable
        Node factories (:data:`NodeFactory`), called in order once rclpy is initialised.
    args : sequence of str, optional
        Command-line arguments; None means ``sys.argv``. ``--help`` before ``--ros-args``
        prints the usage and returns 0 without starting anything.
    executor_factory : callable, optional
        Executor to spin with (see :class:`Runtime`). Default: :class:`NodeThreadsExecutor`,
        so each node (the one node of a node executable's ``main``) spins in a thread of its
        own on the executor its class names (:func:`node_executor`), and the main thread only
        watches the stop flag and ``done``.
    name : str, optional
        Name in the log and the drives line; default: the first node's name.
    command : str, optional
        Executable name for ``--help`` and for a start-up failure before any node exists
        (default: ``name``, else :func:`~cdsm_ros.ros.node_support.command_name`).
    module : str, optional
        Module whose docstring and ``HELP_PARAMETERS`` make the help (default: the first
        factory's module).
    done : callable, optional
        ``done(nodes)``: the job is over, the command ends (default: only a signal ends it).
    period : float
        Longest time between two checks of ``done`` and of the stop flag [s].
    finish : callable, optional
        ``finish(runtime)``, after the spin and before the shutdown, unless the context was
        shut down elsewhere: returns the exit status (default: 0).

    Returns
    -------
    int
        Process exit status: 0 on a signal, an external shutdown or ``--help`` (or what
        ``finish`` returns), 1 if the nodes could not start (one FATAL line), 2 for an
        unknown argument.
    """
    command = command or name or command_name()
    module = module or (getattr(factories[0], '__module__', None) if factories else None)
    early = command_line(args, command, module)
    if early is not None:
        return early
    if executor_factory is None:
        executor_factory = NodeThreadsExecutor
    status = 0
    with Runtime(name, args, executor_factory=executor_factory, command=command) as rt:
        try:
            for factory in factories:
                rt.add(factory)
            rt.spin(None if done is None else lambda: done(rt.nodes), period=period)
            if finish is not None and not rt.shut_down_elsewhere:
                status = finish(rt)
        except STARTUP_ERRORS as exc:
            # Configuration errors (bad parameters, CAN interface missing) end the process
            # with a one-line reason instead of a traceback. Before the first node exists its
            # name is unknown: the executable's stands for it.
            rclpy.logging.get_logger(rt.name).fatal(f'{exc}')
            status = 1
    return status
