"""Run every benchmark in bench/ (``make bench`` or ``python -m bench``): where we stand.

Each benchmark reports ratios against a baseline measured in the same run; nothing here
compares against a fixed time (the machines are shared and noisy). Each prints its JSON as
it finishes; at the end this writes them all to one JSON file (``--output``, default
``bench.json``: ``{"benchmarks": {name: result}, "goals": [...]}``) and prints every goal
the benchmarks judged (each ``goal_met`` in their results, with its path) as met or missed.
A benchmark that fails is reported with its error and the others still run.

Run: ``python -m bench [--only NAME ...] [--output FILE]``.
"""

import argparse
import importlib
import json
from pathlib import Path
import sys
import time
import traceback
from typing import Any, Dict, Iterator, List, Optional, Tuple

HERE = Path(__file__).resolve().parent


def goals(result: Any, path: str = '') -> Iterator[Tuple[str, bool]]:
    """Yield ``(path, met)`` for every ``goal_met`` key in a benchmark's result."""
    if isinstance(result, dict):
        for key, value in result.items():
            where = f'{path}.{key}' if path else str(key)
            if key == 'goal_met' and isinstance(value, bool):
                yield path or '(whole)', value
            else:
                yield from goals(value, where)
    elif isinstance(result, list):
        for i, value in enumerate(result):
            yield from goals(value, f'{path}[{i}]')


def main(argv: Optional[List[str]] = None) -> int:
    """Run the bench_*.py modules of this folder, each with its default arguments."""
    parser = argparse.ArgumentParser(prog='python -m bench', description=__doc__.split('\n')[0])
    parser.add_argument('--only', nargs='+', metavar='NAME',
                        help='run only these benchmarks (e.g. bench_paths bench_idle)')
    parser.add_argument('--output', default='bench.json', help='JSON file of all results')
    args = parser.parse_args(argv)
    sys.path.insert(0, str(HERE.parent))
    names = [p.stem for p in sorted(HERE.glob('bench_*.py'))]
    unknown = sorted(set(args.only or ()) - set(names))
    if unknown:
        parser.error(f'unknown benchmark(s) {unknown}; known: {names}')
    results: Dict[str, Any] = {}
    for name in names:
        if args.only and name not in args.only:
            continue
        print(f'== {name}', flush=True)
        start = time.monotonic()
        try:
            results[name] = importlib.import_module(f'bench.{name}').main([])
        except Exception as exc:  # noqa: B902 - one failing benchmark must not hide the rest
            traceback.print_exc()
            results[name] = {'error': f'{type(exc).__name__}: {exc}'}
        print(f'== {name}: {time.monotonic() - start:.0f} s', flush=True)
    judged = [{'benchmark': name, 'goal': path, 'met': met}
              for name, result in results.items() for path, met in goals(result)]
    Path(args.output).write_text(json.dumps({'benchmarks': results, 'goals': judged},
                                            indent=2) + '\n')
    print(f'\nwhere we stand ({len(judged)} goals; all results in {args.output}):')
    for g in judged:
        print(f"  {'met   ' if g['met'] else 'MISSED'}  {g['benchmark']}: {g['goal']}")
    for name, result in results.items():
        if isinstance(result, dict) and 'error' in result:
            print(f"  FAILED  {name}: {result['error']}")
    return 1 if any(isinstance(r, dict) and 'error' in r for r in results.values()) else 0


if __name__ == '__main__':
    sys.exit(main())
