"""Run every benchmark in bench/ (``make bench`` or ``python -m bench``), JSON per benchmark.

Each benchmark reports ratios against a baseline measured in the same run; nothing here
compares against a fixed time (the machines are shared and noisy).
"""

import importlib
from pathlib import Path
import sys

HERE = Path(__file__).resolve().parent


def main() -> int:
    """Run every bench_*.py module of this folder, each with its default arguments."""
    sys.path.insert(0, str(HERE.parent))
    for path in sorted(HERE.glob('bench_*.py')):
        print(f'== {path.stem}', flush=True)
        importlib.import_module(f'bench.{path.stem}').main([])
    return 0


if __name__ == '__main__':
    sys.exit(main())
