"""Benchmark the vectorised model against baselines measured in the same run.

Ratios (no absolute thresholds, except the issue's goal for ``fk_vs_sin``):

- ``vectorised_speedup``: samples/s of one batched call of ``configuration_with_validity`` +
  ``section_transforms`` over samples/s of the same functions called once per sample (the
  loop a naive implementation would run), for one and for three sections (higher is better);
- ``workspace_chunk_memory``: peak traced memory of ``compute_workspace`` on N samples over
  the peak for one chunk's worth (the chunking bounds memory; ~1 means flat in N);
- ``fk_vs_sin``: ``RobotModel.forward(q, backbone=False)`` of 1e6 samples (one section) over
  one ``np.sin`` of 1e6 floats (uniform in [0, 1)), medians of 5 interleaved runs of each
  (every time here stops before the call's result is freed); ``goal_met`` is ratio <= 10
  (issue 12). Three sections are given for reference;
- ``batch_scaling``: time per sample of that forward call for batches of 1e3 .. 1e7 (1e7 only
  with 4 GB of memory available; its peak traced memory is reported) and ``linearity``, the
  largest over the smallest time per sample for batches of 1e5 and more (1 = linear), and
  ``linear_fit``: the total time against the batch fitted by a straight line, weighted by
  1/t; ``goal_met`` when it meets every batch within 25 % (the issue: time must grow
  linearly with the batch);
- ``section_scaling``: time per sample for 1 .. 6 sections at 1e5 samples, per section, the
  spread (largest over smallest) of the time per section, and a straight-line fit
  t = intercept + slope * sections with its largest relative residual, and ``linear_fit``
  as for the batches (``goal_met``: linear in the sections within 25 %);
- ``per_message``: one sample of three sections with the backbone (20 and 50 poses per
  section), as the kinematics node calls it per message, in seconds per call.

Run: ``.venv/bin/python bench/bench_kinematics.py [--samples N] [--quick]``. Prints one JSON
object.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
import tracemalloc
from typing import Callable, List, Optional

import numpy as np

from cdsm_ros.kinematics.cables import CableGeometry, lengths_from_configuration
from cdsm_ros.kinematics.cables import configuration_with_validity
from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.kinematics.pcc import Configuration, section_transforms
from cdsm_ros.kinematics.workspace import CHUNK, compute_workspace


def _lengths(geometry: CableGeometry, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    k = geometry.n_sections
    config = Configuration(rng.uniform(0, 20, (n, k)), rng.uniform(-np.pi, np.pi, (n, k)),
                           rng.uniform(0.06, 0.1, (n, k)))
    return lengths_from_configuration(config, geometry)


def _rate(fn, count: int, repeats: int = 3) -> float:
    best = float('inf')
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return count / best


def speedup(geometry: CableGeometry, samples: int, loop_samples: int) -> dict:
    """Return samples/s batched vs per sample, and their ratio."""
    q = _lengths(geometry, samples)

    def batched():
        config, _ = configuration_with_validity(q, geometry)
        section_transforms(config)

    def looped():
        for row in q[:loop_samples]:
            config, _ = configuration_with_validity(row, geometry)
            section_transforms(config)
    vec, loop = _rate(batched, samples), _rate(looped, loop_samples)
    return {'sections': geometry.n_sections, 'batched_samples_per_s': vec,
            'loop_samples_per_s': loop, 'ratio': vec / loop}


def chunk_memory(samples: int) -> dict:
    """Return the peak traced memory of a big workspace over one chunk's worth."""
    model = RobotModel.from_params({})
    peaks = {}
    for n in (CHUNK, samples):
        tracemalloc.start()
        compute_workspace(model, [0.065] * 3, [0.105] * 3, samples=n, seed=0,
                          boundary_grid=0)
        peaks[n] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return {'samples': samples, 'chunk': CHUNK, 'peak_bytes_chunk': peaks[CHUNK],
            'peak_bytes_samples': peaks[samples], 'ratio': peaks[samples] / peaks[CHUNK],
            'samples_ratio': samples / CHUNK}


#: The issue's goal: FK of 1e6 samples within this many times one np.sin over 1e6 floats.
FK_OVER_SIN_GOAL = 10.0
#: Memory that must be available for the 1e7-sample batch (about 1.6 GB at its peak).
BIG_BATCH_MEMORY = 4 * 1024 ** 3


def _model(sections: int, backbone_samples: int = 20) -> RobotModel:
    geometry = CableGeometry.paper() if sections == 1 else CableGeometry.uniform(sections)
    return RobotModel(geometry, [f'cable_{i + 1}' for i in range(geometry.n_cables)],
                      backbone_samples)


def _times(fn: Callable[[], object], runs: int) -> List[float]:
    """Return the duration of each call; a result is freed after its clock stops."""
    out = []
    for _ in range(runs):
        start = time.perf_counter()
        result = fn()
        out.append(time.perf_counter() - start)
        del result
    return out


def fk_vs_sin(samples: int = 1_000_000, runs: int = 5, sections: int = 1) -> dict:
    """Return the FK time of ``samples`` samples over one np.sin of as many floats."""
    model = _model(sections)
    q = _lengths(model.geometry, samples)
    x = np.random.default_rng(1).random(samples)
    np.sin(x)
    model.forward(q, backbone=False)                 # warm: imports, allocator, caches
    sin_times, fk_times = [], []
    for _ in range(runs):                            # interleaved: the same load for both
        sin_times += _times(lambda: np.sin(x), 1)
        fk_times += _times(lambda: model.forward(q, backbone=False), 1)
    sin_s, fk_s = statistics.median(sin_times), statistics.median(fk_times)
    return {'samples': samples, 'sections': sections, 'runs': runs,
            'sin_input': 'numpy.random.default_rng(1).random(samples), uniform in [0, 1)',
            'fk_s': fk_s, 'sin_s': sin_s, 'ratio': fk_s / sin_s}


def _available_memory() -> Optional[int]:
    try:
        with open('/proc/meminfo') as f:
            for line in f:
                if line.startswith('MemAvailable:'):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf('SC_AVPHYS_PAGES') * os.sysconf('SC_PAGE_SIZE')
    except (ValueError, OSError, AttributeError):
        return None


#: "Grows linearly": a straight line t = a + b n (weighted by 1/t) meets every point within
#: this relative residual (25 %: the machine's noise is about 10 %).
LINEAR_RESIDUAL_GOAL = 0.25


def affine_fit(x: np.ndarray, t: np.ndarray) -> dict:
    """Fit t = intercept + slope * x, weighted by 1/t; return it and its largest residual."""
    x, t = np.asarray(x, float), np.asarray(t, float)
    design = np.stack([np.ones_like(x), x], axis=1) / t[:, None]
    (intercept, slope), *_ = np.linalg.lstsq(design, np.ones_like(t), rcond=None)
    residual = float(np.max(np.abs(intercept + slope * x - t) / t))
    return {'intercept_s': float(intercept), 'slope_s': float(slope),
            'max_relative_residual': residual,
            'goal': f'max_relative_residual <= {LINEAR_RESIDUAL_GOAL:g} (linear growth)',
            'goal_met': bool(residual <= LINEAR_RESIDUAL_GOAL)}


def batch_scaling(sizes=(1_000, 10_000, 100_000, 1_000_000, 10_000_000)) -> dict:
    """Return the time per sample of the forward model (1 section, no backbone) per batch."""
    model = _model(1)
    rows, notes = [], []
    for n in sizes:
        if n >= 10_000_000:
            free = _available_memory()
            if free is None or free < BIG_BATCH_MEMORY:
                notes.append(f'{n} samples skipped: {free} bytes of memory available, '
                             f'{BIG_BATCH_MEMORY} needed')
                continue
        q = _lengths(model.geometry, n)
        peak = None
        if n >= 10_000_000:
            tracemalloc.start()
            model.forward(q, backbone=False)
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
        else:
            model.forward(q, backbone=False)
        runs = max(3, min(50, 2_000_000 // n))
        per_sample = statistics.median(_times(lambda: model.forward(q, backbone=False),
                                              runs)) / n
        row = {'samples': n, 'runs': runs, 's_per_sample': per_sample}
        if peak is not None:
            row['peak_traced_bytes'] = peak
        rows.append(row)
    big = [r['s_per_sample'] for r in rows if r['samples'] >= 100_000]
    notes.append('results of 1e6 samples and more (128 MB of transforms) land in fresh, '
                 'page-faulted memory, 1e5 (13 MB) in memory the allocator reuses: part of '
                 'the per-sample difference is that first touch, not the computation')
    n = np.array([r['samples'] for r in rows], float)
    total = np.array([r['s_per_sample'] for r in rows]) * n
    return {'sections': 1, 'batches': rows, 'notes': notes,
            'linear_fit': affine_fit(n, total),
            'linearity': max(big) / min(big) if big else None,
            'linearity_over': [r['samples'] for r in rows if r['samples'] >= 100_000]}


def section_scaling(samples: int = 100_000, max_sections: int = 6, runs: int = 7) -> dict:
    """Return the time per sample for 1 .. max_sections sections, and how linear it is."""
    rows = []
    for k in range(1, max_sections + 1):
        model = _model(k)
        q = _lengths(model.geometry, samples)
        model.forward(q, backbone=False)
        t = statistics.median(_times(lambda: model.forward(q, backbone=False), runs)) / samples
        rows.append({'sections': k, 's_per_sample': t, 's_per_sample_section': t / k})
    k = np.array([r['sections'] for r in rows], float)
    t = np.array([r['s_per_sample'] for r in rows])
    slope, intercept = np.polyfit(k, t, 1)
    per_section = t / k
    steps = np.diff(t)
    return {'samples': samples, 'runs': runs, 'sections': rows,
            'per_section_spread': float(per_section.max() / per_section.min()),
            'increments_s': steps.tolist(),
            'increment_spread': float(steps.max() / steps.min()) if steps.size else None,
            'fit': {'intercept_s': float(intercept), 'slope_s_per_section': float(slope),
                    'max_relative_residual': float(np.max(np.abs(intercept + slope * k - t)
                                                          / t))},
            'linear_fit': affine_fit(k, t),
            'note': 'the first section costs less than each further one (which composes its '
                    'arc with the frame below), so time per section rises toward the slope; '
                    'a constant increment (increment_spread near 1) is linear growth. The '
                    'output is 128 bytes per sample and section: results above ~32 MB come '
                    'from fresh (page-faulted) memory, smaller ones from memory the allocator '
                    'reuses, which makes them cheaper per byte'}


def per_message(sections: int = 3, backbone_samples=(20, 50), calls: int = 2000) -> list:
    """Return the time of one forward call of one sample with the backbone (a message)."""
    out = []
    for n in backbone_samples:
        model = _model(sections, n)
        one = _lengths(model.geometry, 1)[0]
        best = min(statistics.median(_times(lambda: model.forward(one), 1))
                   for _ in range(50))
        loop = min(_times(lambda: [model.forward(one) for _ in range(calls)], 3)) / calls
        out.append({'sections': sections, 'backbone_samples': n,
                    'poses': 1 + sections * n, 's_per_message': loop,
                    's_per_message_best_single': best})
    return out


def main(argv=None) -> dict:
    """Run the benchmark and print the JSON result."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--samples', type=int, default=1_000_000)
    parser.add_argument('--loop-samples', type=int, default=2_000)
    parser.add_argument('--quick', action='store_true',
                        help='smaller batches (no 1e7), for a smoke test')
    args = parser.parse_args(argv)
    sizes = (1_000, 10_000, 100_000) if args.quick else (1_000, 10_000, 100_000, 1_000_000,
                                                         10_000_000)
    result = {
        'vectorised_speedup': [speedup(CableGeometry.paper(), args.samples, args.loop_samples),
                               speedup(CableGeometry.uniform(3), args.samples // 4,
                                       args.loop_samples)],
        'workspace_chunk_memory': chunk_memory(args.samples),
    }
    one = fk_vs_sin(args.samples)
    one['goal'] = f'ratio <= {FK_OVER_SIN_GOAL:g}'
    one['goal_met'] = bool(one['ratio'] <= FK_OVER_SIN_GOAL)
    result['fk_vs_sin'] = one
    result['fk_vs_sin_3_sections'] = fk_vs_sin(args.samples, sections=3)
    result['batch_scaling'] = batch_scaling(sizes)
    result['section_scaling'] = section_scaling(min(100_000, args.samples))
    result['per_message'] = per_message()
    print(json.dumps(result, indent=2))
    if not one['goal_met']:
        print(f'fk_vs_sin: goal missed: FK of {one["samples"]} samples took '
              f'{one["ratio"]:.2f} x one np.sin of as many floats (goal <= '
              f'{FK_OVER_SIN_GOAL:g} x)', file=sys.stderr)
    return result


if __name__ == '__main__':
    main()
