"""Benchmark ``~/compute`` end to end against the library call alone, in the same run.

For each sample count: the median wall time of the library call
(:func:`cdsm_ros.workspace_box.compute_from_params`, in this process) and of a
``~/compute`` request to a ``workspace_node`` in this process under rclpy's
``SingleThreadedExecutor`` (what ``ros2 run`` gives), from the request to the answer: the
worker process start (a fresh interpreter importing numpy and scipy), the computation, the
statistics JSON, the point cloud and markers published. Reported: both times, their ratio
and the overhead in seconds (the ratio falls as the computation grows; the overhead is
about constant). Nothing is compared against a fixed time.

Run: ``.venv/bin/python bench/bench_workspace.py [--samples N ...] [--repeats R]``. Prints
one JSON object.
"""

from __future__ import annotations

import argparse
import json
import statistics
import threading
import time
from typing import Dict, List

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from cdsm_ros.ros.workspace_node import WorkspaceNode
from cdsm_ros.workspace_box import compute_from_params


def library_seconds(samples: int, repeats: int) -> List[float]:
    """Wall times [s] of the library computation of ``samples`` samples (after a warm-up)."""
    compute_from_params({'workspace.samples': 1000})       # imports (scipy), caches
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        compute_from_params({'workspace.samples': samples})
        times.append(time.perf_counter() - start)
    return times


def service_seconds(samples: int, repeats: int, domain_id: int) -> List[float]:
    """Wall times [s] of ``~/compute`` requests, from the call to the answer."""
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        node = WorkspaceNode(context=context, parameter_overrides=[
            Parameter('workspace.samples', value=samples),
            Parameter('workspace.compute_on_start', value=False)])
        client_node = rclpy.create_node('bench_workspace_client', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(client_node)
        spinning = threading.Thread(target=executor.spin, daemon=True)
        spinning.start()
        client = client_node.create_client(Trigger, '/workspace_node/compute')
        if not client.wait_for_service(timeout_sec=10.0):
            raise RuntimeError('~/compute did not appear within 10 s')
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            future = client.call_async(Trigger.Request())
            done = threading.Event()
            future.add_done_callback(lambda _f: done.set())
            if not done.wait(600.0):
                raise RuntimeError('~/compute gave no answer within 600 s')
            times.append(time.perf_counter() - start)
            if not future.result().success:
                raise RuntimeError(f'~/compute failed: {future.result().message}')
        executor.shutdown()
        node.destroy_node()
        client_node.destroy_node()
        spinning.join(5.0)
        return times
    finally:
        context.try_shutdown()


def main(argv=None) -> Dict[str, object]:
    """Run the benchmark and print the JSON result."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--samples', type=int, nargs='+', default=[20_000, 200_000, 1_000_000])
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--domain-id', type=int, default=97)
    args = parser.parse_args(argv)
    rows = []
    for samples in args.samples:
        library = statistics.median(library_seconds(samples, args.repeats))
        service = statistics.median(service_seconds(samples, args.repeats, args.domain_id))
        rows.append({'samples': samples, 'library_s': round(library, 4),
                     'service_s': round(service, 4), 'ratio': round(service / library, 3),
                     'overhead_s': round(service - library, 4)})
    result = {'workspace_compute_end_to_end': rows}
    print(json.dumps(result, indent=2))
    return result


if __name__ == '__main__':
    main()
