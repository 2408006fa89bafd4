"""Benchmark the suite's executor: control-loop rate of the bringup under two executors.

The four suite nodes run in one process (as ``bringup`` does) for a few seconds under
:class:`cdsm_ros.ros.runtime.NodeThreadsExecutor` (one executor thread per node, the
one the suite uses) and under rclpy's ``MultiThreadedExecutor``; a probe on its own
executor counts ``motor_states`` (published by the actuator's control timer). Reported:
each rate over ``actuation.control_rate`` and the ratio of the two (same run, no
threshold).

Run: ``.venv/bin/python bench/bench_suite_executor.py [--seconds S]``. Prints one JSON.
"""

from __future__ import annotations

import argparse
import json
import threading
import time
import uuid

import rclpy
from rclpy.context import Context
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from cdsm_ros.actuation.config import DEFAULTS
from cdsm_ros.ros.bringup import create_nodes, destroy_nodes
from cdsm_ros.ros.runtime import NodeThreadsExecutor


def control_rate(kind: str, seconds: float) -> float:
    """Return motor_states messages per second with the suite under executor ``kind``."""
    context = Context()
    rclpy.init(context=context, domain_id=(hash(kind) + 7) % 100 + 1)
    nodes = create_nodes({'actuation.channel': f'bench_{uuid.uuid4().hex}',
                          'workspace.compute_on_start': False}, context=context)
    executor = NodeThreadsExecutor(context) if kind == 'node_threads' \
        else MultiThreadedExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
    probe = Node('bench_probe', context=context)
    stamps = []
    probe.create_subscription(JointState, 'motor_states',
                              lambda m: stamps.append(time.monotonic()), 100)
    probe_executor = SingleThreadedExecutor(context=context)
    probe_executor.add_node(probe)
    spinning = threading.Thread(target=executor.spin, daemon=True)
    spinning.start()
    end = time.monotonic() + 1.0 + seconds
    while time.monotonic() < end:
        probe_executor.spin_once(timeout_sec=0.01)
    window = [t for t in stamps if t >= end - seconds]
    if kind == 'node_threads':
        executor.shutdown()
    else:
        context.try_shutdown()
        spinning.join(2.0)
    probe_executor.shutdown()
    probe.destroy_node()
    destroy_nodes(nodes)
    rclpy.try_shutdown(context=context)
    return len(window) / seconds


def main(argv=None) -> dict:
    """Run the benchmark and print the JSON result."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=4.0)
    args = parser.parse_args(argv)
    target = DEFAULTS['control_rate']
    rates = {kind: control_rate(kind, args.seconds)
             for kind in ('node_threads', 'rclpy_multi_threaded')}
    result = {
        'control_rate_hz': target,
        'motor_states_hz': {k: round(v, 1) for k, v in rates.items()},
        'fraction_of_control_rate': {k: round(v / target, 3) for k, v in rates.items()},
        'ratio_node_threads_over_multi_threaded': round(
            rates['node_threads'] / max(rates['rclpy_multi_threaded'], 1e-9), 2),
    }
    print(json.dumps(result, indent=2))
    return result


if __name__ == '__main__':
    main()
