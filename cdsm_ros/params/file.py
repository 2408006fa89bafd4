"""Read ROS 2 params files (``/**: ros__parameters: ...``) without ROS.

The `cdsm` command and the libraries use the same YAML as the nodes. Nested mappings become
dotted names, as rcl does (``robot: {section_count: 1}`` -> ``robot.section_count``).
"""

from __future__ import annotations

from fnmatch import fnmatchcase
from pathlib import Path
from typing import Any, Dict, Union

from cdsm_ros.params.yaml import read_yaml


class ParamsFileError(ValueError):
    """A params file that cannot be read or does not have the ROS 2 layout."""


def _flatten(prefix: str, value: Any, out: Dict[str, Any]) -> None:
    if isinstance(value, dict):
        for key, sub in value.items():
            _flatten(f'{prefix}.{key}' if prefix else str(key), sub, out)
    else:
        out[prefix] = value


def _matches(pattern: str, node: str) -> bool:
    """Match a params-file node key (``/**``, ``node``, ``/ns/node``, wildcards)."""
    pattern = pattern if pattern.startswith('/') else '/' + pattern
    node = node if node.startswith('/') else '/' + node
    if pattern in ('/**', node):
        return True
    if fnmatchcase(node, pattern.replace('**', '*')):
        return True
    # rcl's '/**/' is zero or more namespace parts: '/**/tracker_sim_node' is also the root's.
    return '/**/' in pattern and _matches(pattern.replace('/**/', '/', 1), node)


def load_params(path: Union[str, Path], node_name: str = 'cdsm') -> Dict[str, Any]:
    """Return the parameters a node named ``node_name`` would get from a params file.

    Parameters
    ----------
    path : str or pathlib.Path
        A YAML file in the ROS 2 params-file format.
    node_name : str
        Fully qualified or plain node name; entries for ``/**`` apply to every node, entries
        for a matching name override them (as in rcl, later and more specific wins).

    Returns
    -------
    dict
        Flat mapping of dotted parameter names to values.

    Raises
    ------
    ParamsFileError
        The file is missing, is not YAML, or has no ``ros__parameters``.
    """
    path = Path(path)
    data = read_yaml(path, 'params file', ParamsFileError)
    if not isinstance(data, dict):
        raise ParamsFileError(f'params file {path} must map node names to '
                              "{'ros__parameters': {...}}, got " f'{type(data).__name__}')
    flat: Dict[str, Any] = {}
    found = False
    for key in sorted(data, key=lambda k: (k != '/**', str(k))):   # /** first, then specific
        entry = data[key]
        if not _matches(str(key), node_name):
            continue
        if not isinstance(entry, dict) or 'ros__parameters' not in entry:
            raise ParamsFileError(f'params file {path}: entry {key!r} has no ros__parameters')
        params = entry['ros__parameters'] or {}
        if not isinstance(params, dict):
            raise ParamsFileError(f'params file {path}: {key}.ros__parameters must be a '
                                  'mapping')
        _flatten('', params, flat)
        found = True
    if not found:
        raise ParamsFileError(f'params file {path} has no entry for node {node_name!r} or '
                              "'/**'")
    return flat
