"""Shared pieces of the cdsm_ros nodes: parameter descriptors, ``--help``, log forwarding.

Every node declares its parameters through :func:`declare`, so each one carries a description
with its unit and, for numbers, a range that ``ros2 param describe`` shows and rcl enforces.

How a node runs (signals, init, spin, shutdown, the drives line) is
:mod:`cdsm_ros.ros.runtime`. Before anything starts there, :func:`command_line` answers
``--help`` / ``-h`` (given before ``--ros-args``) with the node module's docstring and its
parameter table
(:class:`ParameterDoc`, the module's ``HELP_PARAMETERS``, built from the same specs the node
declares from), and refuses any other plain argument there: exit 0 or 2, without
initialising rclpy or opening anything.
"""

from __future__ import annotations

from dataclasses import dataclass
import logging
import os
import sys
import textwrap
from typing import Any, Iterable, List, Mapping, Optional, Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rcl_interfaces.msg import ParameterType
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node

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
