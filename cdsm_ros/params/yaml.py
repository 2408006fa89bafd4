"""Read a YAML file with errors that name the file, the line and the problem.

Aliases (``*name``) are refused: a 1.4 kB file of nested aliases (a "billion laughs") stands
for 9 ** 9 values, and anything that walks it (``str()``, a flattening, a copy) runs for
minutes. ROS 2 params files and trial files have no use for anchors and aliases; an anchor
alone (``&name``) is harmless and accepted.

Numbers are read as rcl's params-file parser reads them (``strtoll`` / ``strtod`` on the
whole scalar), not as YAML 1.1 does, so a file means the same to `cdsm` and to the nodes:
``5e-1``, ``1E3``, ``1e2``, ``1.5e3``, ``.5``, ``-2.5e+3`` and ``1.`` are floats (PyYAML's
YAML 1.1 float needs a dot and a signed exponent, and reads ``5e-1`` as a string);
``100``, ``-5``, ``0x10`` and ``010`` (octal) are integers; ``.inf``, ``-.inf`` and
``.nan`` are floats; ``1_000``, ``1:30`` (sexagesimal) and ``0b101``, which YAML 1.1 reads as
numbers, stay strings, as rcl leaves them (so a numeric field refuses them in both).
"""

from __future__ import annotations

from pathlib import Path
import re
from typing import Any, Type, Union

import yaml


class _AliasRefused(yaml.YAMLError):
    """An alias found while composing; carries its name and where it is."""

    def __init__(self, anchor: str, mark: yaml.Mark) -> None:
        super().__init__(f'alias *{anchor}')
        self.anchor, self.mark = anchor, mark


class _NoAliasLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that raises on the first alias instead of resolving it."""

    def compose_node(self, parent, index):
        """Compose as SafeLoader does, except that an alias raises :class:`_AliasRefused`."""
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise _AliasRefused(str(event.anchor), event.start_mark)
        return super().compose_node(parent, index)


_INT = 'tag:yaml.org,2002:int'
_FLOAT = 'tag:yaml.org,2002:float'
# What rcl_yaml_param_parser takes as an integer (strtoll, base 0) and as a double (strtod).
_RCL_INT = re.compile(r'''^(?:[-+]?0[0-7]+
                    |[-+]?(?:0|[1-9][0-9]*)
                    |[-+]?0x[0-9a-fA-F]+)$''', re.X)
_RCL_FLOAT = re.compile(r'''^(?:[-+]?(?:[0-9]+\.[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?
                    |[-+]?[0-9]+[eE][-+]?[0-9]+
                    |[-+]?\.(?:inf|Inf|INF)
                    |\.(?:nan|NaN|NAN))$''', re.X)
_NoAliasLoader.yaml_implicit_resolvers = {
    first: [(tag, regexp) for tag, regexp in resolvers if tag not in (_INT, _FLOAT)]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_NoAliasLoader.add_implicit_resolver(_INT, _RCL_INT, list('-+0123456789'))
_NoAliasLoader.add_implicit_resolver(_FLOAT, _RCL_FLOAT, list('-+0123456789.'))


def read_yaml(path: Union[str, Path], what: str, error: Type[ValueError]) -> Any:
    """Load ``path`` as ``yaml.safe_load`` does, refusing aliases, with rcl's numbers.

    Parameters
    ----------
    path : str or pathlib.Path
        The file.
    what : str
        What the file is, for messages (``'params file'``, ``'trial file'``).
    error : type
        The ValueError subclass to raise.

    Raises
    ------
    error
        ``cannot read <what> <path>: <reason>``, ``<what> <path> line N is not valid YAML:
        <problem>`` or ``<what> <path> line N: YAML alias *<name> is not allowed (...)``.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except OSError as exc:
        raise error(f'cannot read {what} {path}: {exc.strerror}') from None
    except UnicodeDecodeError as exc:
        raise error(f'{what} {path} is not UTF-8 text: {exc.reason}') from None
    try:
        return yaml.load(text, Loader=_NoAliasLoader)       # a SafeLoader: no objects
    except _AliasRefused as exc:
        raise error(f'{what} {path} line {exc.mark.line + 1}: YAML alias *{exc.anchor} is not '
                    'allowed (params files and trial files have no use for them: write the '
                    'value out)') from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' line {mark.line + 1}' if mark is not None else ''
        raise error(f'{what} {path}{where} is not valid YAML: '
                    f'{getattr(exc, "problem", exc)}') from None
