"""Declarations from the parameter specs: every node declares through :func:`declare_spec`.

One place turns a spec entry (:class:`cdsm_ros.params.Param`) into a ROS declaration, so that
every node that reads a name shows the same description, unit and range (``ros2 param
describe``), and the ``--help`` tables (:func:`~cdsm_ros.ros.node_support.spec_parameter_docs`)
are the same records the declarations are made from.
"""

from __future__ import annotations

from typing import Any, Dict, Iterable, Mapping, Optional

from rclpy.node import Node

from cdsm_ros.params import ACTUATION, ROBOT, Spec
from cdsm_ros.ros.node_support import declare, ParameterDoc, spec_parameter_docs


def declare_doc(node: Node, doc: ParameterDoc) -> Any:
    """Declare one parameter as ``doc`` describes it; return its value after overrides."""
    return declare(node, doc.name, doc.default, doc.description, minimum=doc.minimum,
                   maximum=doc.maximum, read_only=doc.read_only)


def declare_spec(node: Node, spec: Spec, names: Optional[Iterable[str]] = None, *,
                 read_only: Optional[bool] = None,
                 defaults: Optional[Mapping[str, Any]] = None) -> Dict[str, Any]:
    """Declare entries of ``spec`` on ``node`` with their descriptors; return values by name.

    Parameters
    ----------
    node : rclpy.node.Node
        The node.
    spec : Spec
        The table (:mod:`cdsm_ros.params`).
    names : iterable of str, optional
        Entries to declare, full or local names, in that order; default: all, in the
        table's order.
    read_only : bool, optional
        Declare them read-only or not, whatever the table says (a node that handles a
        change itself); default: the table's.
    defaults : mapping, optional
        Defaults by full name that replace the table's for this node (the recorder's
        constructor arguments).

    Returns
    -------
    dict
        Value of each parameter after overrides (params file, command line), by full name.

    Raises
    ------
    ValueError
        A value of the wrong type or out of range (naming the parameter).
    """
    docs = spec_parameter_docs(spec, names, read_only=read_only, defaults=defaults)
    return {doc.name: declare_doc(node, doc) for doc in docs}


def declare_robot_parameters(node: Node, read_only: Optional[bool] = None) -> Dict[str, Any]:
    """Declare the ``robot.*`` parameters on ``node``; return their values by full name."""
    return declare_spec(node, ROBOT, read_only=read_only)


def declare_actuation_parameters(node: Node, names: Optional[Iterable[str]] = None,
                                 read_only: Optional[bool] = None) -> Dict[str, Any]:
    """Declare ``actuation.<name>`` for ``names`` (default all); return values by full name.

    Read-only unless ``read_only`` is False (the table's: the CAN set-up and the spool
    mapping need a restart).
    """
    return declare_spec(node, ACTUATION, names, read_only=read_only)
