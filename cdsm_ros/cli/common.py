"""Helpers shared by the ``cdsm`` subcommands: params files, units, JSON output."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any, Dict, Optional

from cdsm_ros.params.file import load_params

#: Length units the command line accepts, with their size in metres.
UNITS = {'m': 1.0, 'mm': 1e-3}


def add_params_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--params FILE`` (a ROS 2 params file; default: the built-in paper robot)."""
    parser.add_argument(
        '--params', metavar='FILE',
        help='ROS 2 params file (the YAML of the nodes, e.g. config/cdsm.yaml); its "/**" '
             "entries are read. Default: the built-in defaults, the paper's robot "
             '(one section, d = 20 mm).')


def read_params(path: Optional[str]) -> Dict[str, Any]:
    """Parameters from ``--params`` (flat dotted names), or {} for the defaults."""
    return load_params(path, node_name='cdsm') if path else {}


def print_json(obj: Any) -> None:
    """Write one JSON object on stdout (finite numbers only, as JSON requires)."""
    json.dump(obj, sys.stdout, indent=2, allow_nan=False)
    sys.stdout.write('\n')


def finite_float(text: str) -> float:
    """Parse a finite float for argparse, naming the bad value."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'{text!r} is not a finite number')
    return value
