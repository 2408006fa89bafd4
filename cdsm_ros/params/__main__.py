"""``python -m cdsm_ros.params``: print the parameter tables, or bring the README's up to date.

``--markdown`` prints them; ``--readme FILE`` rewrites the part of FILE between the parameter
markers (exit 0); ``--check FILE`` exits 1 if that part is stale.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
from typing import List, Optional

from cdsm_ros.params.docs import markdown, tables_in, with_tables


def main(argv: Optional[List[str]] = None) -> int:
    """Run the command; return the exit status."""
    parser = argparse.ArgumentParser(prog='python -m cdsm_ros.params', description=__doc__)
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument('--markdown', action='store_true', help='print the tables (markdown)')
    what.add_argument('--readme', metavar='FILE', help='rewrite the tables in FILE')
    what.add_argument('--check', metavar='FILE', help='exit 1 if the tables in FILE are stale')
    args = parser.parse_args(argv)
    if args.markdown:
        sys.stdout.write(markdown())
        return 0
    path = Path(args.readme or args.check)
    try:
        text = path.read_text(encoding='utf-8')
        fresh = with_tables(text)
    except (OSError, ValueError) as exc:
        print(f'{parser.prog}: {path}: {exc}', file=sys.stderr)
        return 2
    if args.check:
        if tables_in(text) != tables_in(fresh):
            print(f'{path}: the parameter tables are stale: run {parser.prog} --readme '
                  f'{path}', file=sys.stderr)
            return 1
        return 0
    if fresh != text:
        path.write_text(fresh, encoding='utf-8')
        print(f'{path}: parameter tables rewritten')
    else:
        print(f'{path}: parameter tables up to date')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
