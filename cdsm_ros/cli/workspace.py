"""``cdsm workspace``: the workspace statistics of workspace_node's ~/compute, as JSON."""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from cdsm_ros.cli.common import add_params_argument, print_json, read_params
from cdsm_ros.params import WORKSPACE
from cdsm_ros.workspace_box import compute_from_params

#: The parameters --samples and --seed set.
SAMPLES, SEED = WORKSPACE['workspace.samples'], WORKSPACE['workspace.seed']


def add_parser(sub) -> None:
    """Register ``workspace``."""
    p = sub.add_parser(
        'workspace', help='reach and volume statistics of the workspace (JSON)',
        description='Sample the actuator space (motor angle limits through the spool '
                    'mapping, or workspace.cable_length_min/max), run the model, and print '
                    'reach, ellipsoid, convex-hull and voxel volumes and bounds as JSON (SI '
                    'units) - the same as the ~/compute service of workspace_node.')
    add_params_argument(p)
    p.add_argument('--samples', type=int, metavar='N',
                   help='uniform random samples, at most '
                        f'{SAMPLES.maximum} (default: workspace.samples, {SAMPLES.default})')
    p.add_argument('--seed', type=int, metavar='S', help='RNG seed (default: workspace.seed)')
    p.add_argument('--plot', metavar='FILE.png',
                   help="also draw the points and the ellipsoid (like the paper's fig. 9)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Compute, print the JSON, optionally plot."""
    params = read_params(args.params)
    # The upper ends are checked with the params file's values (prepare, as the node does).
    if args.samples is not None:
        if args.samples < SAMPLES.minimum:
            raise ValueError(f'--samples {args.samples} is not allowed: it must be >= '
                             f'{SAMPLES.minimum}')
        params['workspace.samples'] = args.samples
    if args.seed is not None:
        if args.seed < SEED.minimum:
            raise ValueError(f'--seed {args.seed} is not allowed: it must be >= {SEED.minimum}')
        params['workspace.seed'] = args.seed
    if args.plot and not args.plot.lower().endswith('.png'):
        raise ValueError(f'--plot {args.plot!r}: the plot is written as PNG, name it *.png')
    interactive = sys.stderr.isatty()

    def progress(done: int, total: int) -> None:
        end = '\n' if done == total or not interactive else '\r'
        print(f'workspace: {done}/{total} samples', end=end, file=sys.stderr, flush=True)

    result = compute_from_params(params, progress=progress)
    if args.plot:
        from cdsm_ros.report.plots import plot_workspace
        Path(args.plot).parent.mkdir(parents=True, exist_ok=True)   # --plot out/ws.png
        plot_workspace(result, args.plot)
    out = result.statistics.to_json()           # typed: a renamed statistic fails here
    if args.plot:
        out['plot'] = str(args.plot)
    print_json(out)
    return 0
