"""Helpers shared by the ``cdsm`` subcommands: params files, units, JSON output."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any, Dict, List, Optional, Sequence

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


def parse_numbers(texts: Sequence[str], labels: Sequence[str],
                  finite: bool = True) -> List[float]:
    """Parse one float per text; the ValueError names the label and text of a bad one.

    Parameters
    ----------
    texts : sequence of str
        The words of the command line.
    labels : sequence of str
        One per text, as the message names it (``'target X'``, ``'cable length L1'``).
    finite : bool
        Refuse an infinite or NaN value here (False: the caller checks it against its own
        rule, with the unit).
    """
    values = []
    for label, text in zip(labels, texts):
        try:
            value = float(text)
        except ValueError:
            raise ValueError(f'{label} = {text!r} is not a number') from None
        if finite and not math.isfinite(value):
            raise ValueError(f'{label} = {text!r} is not allowed: it must be finite')
        values.append(value)
    return values


def finite_float(text: str) -> float:
    """Parse a finite float for argparse, naming the bad value."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'{text!r} is not a finite number')
    return value
