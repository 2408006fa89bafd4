"""Benchmark the tip controller on the twin: the closed loop against the model alone.

The suite runs as ``cdsm run --twin config/twin.yaml`` runs it (the nodes of
:func:`cdsm_ros.ros.bringup.create_nodes` with the twin, one executor thread per node): the
twin's true robot is 5 % off the configured model (cable offset, rest lengths, spool radii)
with zero angles a few degrees off, and its simulated tracker publishes the true tip with
0.2 mm of noise at 100 Hz, 10 ms late. A probe publishes one ``tip_target`` (the README's
(20, 0, 80) mm) and records ``motor_states``; the *true* tip of each state is the twin's
(:class:`cdsm_ros.twin.TrueRobot`), its distance from the target the error that counts.

Two runs of the same target from the same straight start, in the same process:

- ``open_loop`` (the baseline): ``tip_measured_topic`` empty, the model alone;
- ``closed_loop``: the tip controller corrects on ``tip_measured`` (the default gain).

Reported per run: the true error at 0.5, 1, 2 and 5 s after the target, the time from the
target until the error is below 0.5 mm for good, the largest motor speed over
``actuation.velocity_limit`` and the largest step between two cable-length commands over one
control period's travel at the cable speed limit (velocity_limit x spool radius), both at
most 1 with no overshoot. ``cable_command_speed_by_arrival_over_limit`` (reported, not
judged) divides each step by the time between the probe's receipts instead: on a loaded host
receipts bunch (2.55 was seen with every step within the limit and the drives at 0.37 of
theirs), so it measures delivery jitter as much as the commands. ``goal_met``
(issue 13): open-loop error of several millimetres (> 2 mm), closed-loop error below 0.5 mm
within 2 s, no speed above its limit. ``error_ratio_at_2s``: closed over open loop.

Run: ``.venv/bin/python bench/bench_tip_control.py [--seconds S]``. Prints one JSON
object. Each run is in a namespace of its own, in ``ROS_DOMAIN_ID`` (default: a random one
in 150-230, outside the tests' 1-101), localhost only.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import random
import time
from typing import Any, Dict, List, Optional, Sequence, Tuple
import uuid

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
TWIN = REPO / 'config' / 'twin.yaml'
PARAMS = REPO / 'config' / 'cdsm.yaml'
TARGET = (0.02, 0.0, 0.08)
#: The issue's goals: open loop off by several millimetres, closed loop within 0.5 mm in 2 s.
OPEN_LOOP_MIN_ERROR = 2e-3
CLOSED_LOOP_ERROR = 5e-4
CLOSED_LOOP_TIME = 2.0


def _run(closed: bool, seconds: float) -> Dict[str, Any]:
    """Run one target on a fresh suite with the twin; return the errors and speeds."""
    import rclpy
    from rclpy.context import Context
    from geometry_msgs.msg import PointStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from cdsm_ros.actuation.config import ActuationConfig
    from cdsm_ros.params.file import load_params
    from cdsm_ros.ros.bringup import create_nodes, destroy_nodes
    from cdsm_ros.ros.runtime import NodeThreadsExecutor
    from cdsm_ros.twin import TrueRobot

    true = TrueRobot.from_params({**load_params(PARAMS, 'tracker_sim_node'),
                                  **load_params(TWIN, 'tracker_sim_node')})
    config = ActuationConfig.from_params({})
    namespace = f'tipbench_{uuid.uuid4().hex[:8]}'
    context = Context()
    rclpy.init(context=context, args=['--ros-args', '-r', f'__ns:=/{namespace}'])
    overrides: Dict[str, Any] = {'actuation.channel': namespace,
                                 'workspace.compute_on_start': False, 'workspace.samples': 2000}
    if not closed:
        overrides['tip_measured_topic'] = ''    # the baseline: the model alone
    nodes = create_nodes(overrides, context=context, twin=str(TWIN))
    controller = next(n for n in nodes if n.get_name() == 'tip_controller')
    executor = NodeThreadsExecutor(context)
    for node in nodes:
        executor.add_node(node)
    probe = rclpy.create_node('tip_bench_probe', context=context)
    states: List[Tuple[float, List[float], List[float]]] = []
    commands: List[Tuple[float, List[float]]] = []
    probe.create_subscription(JointState, 'motor_states', lambda m: states.append(
        (time.monotonic(), list(m.position), list(m.velocity))), 1000)
    probe.create_subscription(Float64MultiArray, 'cable_length_commands',
                              lambda m: commands.append((time.monotonic(), list(m.data))), 1000)
    target_pub = probe.create_publisher(PointStamped, 'tip_target', 10)
    executor.add_node(probe)

    def spin(duration: float, until=None) -> None:
        end = time.monotonic() + duration
        while time.monotonic() < end and not (until and until()):
            executor.spin_once(timeout_sec=0.01)

    try:
        spin(30.0, lambda: controller._ready() == '' and len(states) > 10)
        msg = PointStamped()
        msg.header.frame_id = 'cdsm_base'
        msg.point.x, msg.point.y, msg.point.z = (float(v) for v in TARGET)
        start = time.monotonic()
        target_pub.publish(msg)
        spin(seconds)
        mode = controller.mode
    finally:
        executor.shutdown(timeout_sec=2.0)
        probe.destroy_node()
        destroy_nodes(nodes)
        rclpy.try_shutdown(context=context)
    after = [(t - start, a, v) for t, a, v in states if t >= start]
    times = np.array([t for t, _, _ in after])
    errors = np.array([np.linalg.norm(true.tip_in_base(np.array(a))[:3, 3] - TARGET)
                       for _, a, _ in after])
    speeds = np.abs(np.array([v for _, _, v in after]))
    cable_limit = config.velocity_limit * float(np.max(config.spool.radius))
    sent = [(t, np.array(c)) for t, c in commands if t >= start]
    # The tip controller moves each cable at most one control period's travel per command:
    # velocity_limit x its spool radius / the controller's control_rate [m].
    max_step = (config.velocity_limit * np.asarray(config.spool.radius, dtype=float)
                / controller.control_rate)
    steps = [(t1 - t0, np.abs(c1 - c0)) for (t0, c0), (t1, c1) in zip(sent, sent[1:])]
    cable_step = max((float(np.max(step / max_step)) for _, step in steps), default=0.0)
    by_arrival = max((float(np.max(step)) / dt for dt, step in steps if dt > 0), default=0.0)

    def error_at(t: float) -> Optional[float]:
        i = int(np.searchsorted(times, t)) - 1
        return float(errors[i]) if i >= 0 else None

    settled = None
    for i in range(len(errors)):
        if np.all(errors[i:] < CLOSED_LOOP_ERROR):
            settled = float(times[i])
            break
    return {'mode': mode, 'states': len(after),
            'error_m_at_s': {f'{t:g}': error_at(t) for t in (0.5, 1.0, 2.0, 5.0)
                             if t <= seconds},
            'final_error_m': float(errors[-1]) if errors.size else None,
            'below_0.5mm_for_good_after_s': settled,
            'motor_speed_over_limit': float(speeds.max() / config.velocity_limit)
            if speeds.size else None,
            'cable_command_step_over_limit': cable_step,
            'cable_command_speed_by_arrival_over_limit': by_arrival / cable_limit}


def main(argv: Optional[Sequence[str]] = None) -> Dict[str, Any]:
    """Run the open- and closed-loop windows; print and return the JSON result."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=6.0,
                        help='how long to follow each target [s] (at least 2)')
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(150, 230)))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    seconds = max(2.0, args.seconds)
    open_loop = _run(False, seconds)
    closed_loop = _run(True, seconds)
    open_2s = open_loop['error_m_at_s'].get('2')
    closed_2s = closed_loop['error_m_at_s'].get('2')
    settled = closed_loop['below_0.5mm_for_good_after_s']
    within = all(r['motor_speed_over_limit'] is not None and r['motor_speed_over_limit']
                 <= 1 + 1e-6 and r['cable_command_step_over_limit'] <= 1 + 1e-6
                 for r in (open_loop, closed_loop))
    result = {
        'target_m': list(TARGET), 'twin': str(TWIN.relative_to(REPO)),
        'open_loop': open_loop, 'closed_loop': closed_loop,
        'error_ratio_at_2s': closed_2s / open_2s if open_2s and closed_2s is not None else None,
        'goal': f'open-loop error > {OPEN_LOOP_MIN_ERROR * 1e3:g} mm; closed loop below '
                f'{CLOSED_LOOP_ERROR * 1e3:g} mm within {CLOSED_LOOP_TIME:g} s for good; '
                'no motor or commanded cable speed above its limit',
        'goal_met': bool(open_loop['final_error_m'] is not None
                         and open_loop['final_error_m'] > OPEN_LOOP_MIN_ERROR
                         and settled is not None and settled <= CLOSED_LOOP_TIME and within),
    }
    print(json.dumps(result, indent=2))
    return result


if __name__ == '__main__':
    main()
