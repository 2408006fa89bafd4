"""Benchmark the vectorised model against a per-sample Python loop measured in the same run.

Ratios (higher is better), no absolute thresholds:

- ``vectorised_speedup``: samples/s of one batched call of ``configuration_with_validity`` +
  ``section_transforms`` over samples/s of the same functions called once per sample (the
  loop a naive implementation would run), for one and for three sections;
- ``workspace_chunk_memory``: peak traced memory of ``compute_workspace`` on N samples over
  the peak for one chunk's worth (the chunking bounds memory; ~1 means flat in N).

Run: ``.venv/bin/python bench/bench_kinematics.py [--samples N]``. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import time
import tracemalloc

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


def main(argv=None) -> dict:
    """Run the benchmark and print the JSON result."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--samples', type=int, default=1_000_000)
    parser.add_argument('--loop-samples', type=int, default=2_000)
    args = parser.parse_args(argv)
    result = {
        'vectorised_speedup': [speedup(CableGeometry.paper(), args.samples, args.loop_samples),
                               speedup(CableGeometry.uniform(3), args.samples // 4,
                                       args.loop_samples)],
        'workspace_chunk_memory': chunk_memory(args.samples),
    }
    print(json.dumps(result, indent=2))
    return result


if __name__ == '__main__':
    main()
