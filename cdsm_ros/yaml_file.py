"""Read a YAML file with errors that name the file, the line and the problem."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Type, Union

import yaml


def read_yaml(path: Union[str, Path], what: str, error: Type[ValueError]) -> Any:
    """Load ``path`` with ``yaml.safe_load``.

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
        ``cannot read <what> <path>: <reason>`` or ``<what> <path> line N is not valid YAML:
        <problem>``.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except OSError as exc:
        raise error(f'cannot read {what} {path}: {exc.strerror}') from None
    except UnicodeDecodeError as exc:
        raise error(f'{what} {path} is not UTF-8 text: {exc.reason}') from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' line {mark.line + 1}' if mark is not None else ''
        raise error(f'{what} {path}{where} is not valid YAML: '
                    f'{getattr(exc, "problem", exc)}') from None
