"""Read a YAML file with errors that name the file, the line and the problem.

Aliases (``*name``) are refused: a 1.4 kB file of nested aliases (a "billion laughs") stands
for 9 ** 9 values, and anything that walks it (``str()``, a flattening, a copy) runs for
minutes. ROS 2 params files and trial files have no use for anchors and aliases; an anchor
alone (``&name``) is harmless and accepted.
"""

from __future__ import annotations

from pathlib import Path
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


def read_yaml(path: Union[str, Path], what: str, error: Type[ValueError]) -> Any:
    """Load ``path`` as ``yaml.safe_load`` does, refusing aliases.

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
