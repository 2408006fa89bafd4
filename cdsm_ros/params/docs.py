"""The README's parameter tables, rendered from the specs.

The README holds them between the lines :data:`BEGIN` and :data:`END`;
``python -m cdsm_ros.params --readme README.md`` rewrites that part, and
``test/test_params_spec.py`` fails while it is stale.
"""

from __future__ import annotations

from typing import Any, Iterable, List, Tuple

from cdsm_ros.params.nodes import declared_by, SPECS
from cdsm_ros.params.spec import Param, Spec

BEGIN = ('<!-- params:begin (generated from cdsm_ros/params/ by '
         '`python -m cdsm_ros.params --readme README.md`: edit the tables there) -->')
END = '<!-- params:end -->'


def show(value: Any) -> str:
    """Write a value as a params file (YAML) does: ``true``, ``[1, 2]``, ``''`` for empty."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(show(v) for v in value) + ']'
    if isinstance(value, str):
        return value if value else "''"
    return repr(value)


def _cell(text: str) -> str:
    # A pipe would end the cell (inside a code span too, in a table); outside code spans
    # '<k>' would be read as an HTML tag and vanish (inside one a backslash would show).
    parts = text.replace('|', '\\|').split('`')
    return '`'.join(p if i % 2 else p.replace('<', '\\<') for i, p in enumerate(parts))


def _range(param: Param) -> str:
    parts = []
    if param.has_range:
        parts.append(('each in ' if param.is_array else '') + param.range_text())
    if param.length:
        parts.append(param.length)
    return '; '.join(parts)


def _row(param: Param) -> str:
    cells = [f'`{param.name}`', param.type, f'`{show(param.default)}`', param.unit,
             _range(param), 'yes' if param.read_only else '', param.description]
    return '| ' + ' | '.join(_cell(c) for c in cells) + ' |'


def spec_markdown(spec: Spec) -> List[str]:
    """Lines of one table: a heading, who declares it, its notes, the table."""
    title = f'`{spec.prefix}*`' if spec.prefix else f'`{spec.name}`'
    said = f'Declared by {", ".join(declared_by(spec))}.'
    if spec.notes:
        said += ' ' + spec.notes
    lines = [f'#### {title}', '', said, '',
             '| name | type | default | unit | range | read-only | description |',
             '|---|---|---|---|---|---|---|']
    lines += [_row(p) for p in spec.values()]
    return lines


def markdown(specs: Iterable[Spec] = SPECS) -> str:
    """Every table, blank-line separated (what goes between the README's markers)."""
    lines: List[str] = []
    for spec in specs:
        if lines:
            lines.append('')
        lines += spec_markdown(spec)
    return '\n'.join(lines) + '\n'


def _section(text: str) -> Tuple[int, int]:
    """Return where the generated part of ``text`` starts and ends (after BEGIN, at END)."""
    begin = text.find(BEGIN + '\n')
    end = text.find(END)
    if begin < 0 or end < begin:
        raise ValueError(f'no parameter tables between {BEGIN!r} and {END!r}')
    return begin + len(BEGIN) + 1, end


def with_tables(text: str) -> str:
    """Return ``text`` (a README) with the generated part rendered anew."""
    start, end = _section(text)
    return text[:start] + markdown() + text[end:]


def tables_in(text: str) -> str:
    """Return the generated part of ``text`` as it is."""
    start, end = _section(text)
    return text[start:end]
