"""Benchmark the actuator's control loop while the workspace computes and a trial runs.

The suite runs as ``bringup`` and ``cdsm run`` run it: the nodes of
:func:`cdsm_ros.ros.bringup.create_nodes` in one process, each on its own executor thread
(:class:`cdsm_ros.ros.runtime.NodeThreadsExecutor`). A probe node (its own executor,
the main thread) records the ``header.stamp`` of every ``motor_states`` message: the stamp
is taken as the actuator publishes a complete measurement (every motor's encoder frame, at
``actuation.encoder_rate``), so its differences are the periods of the published states,
whatever the delivery delay to the probe. The control loop itself (setpoints and safety
checks) runs on a thread of its own: its periods are reported too
(``control_thread_windows``, from :meth:`MotorController.recent_periods`: the intervals
between its ticks, periodic or started by a command).

Windows of the same run: a short baseline (no computation, ``--baseline-seconds``); from a
``~/compute`` request with ``workspace.samples`` at its largest allowed value
(:data:`cdsm_ros.workspace_box.SAMPLES_MAX`) until its answer; then a second baseline as
long as the computation took (same number of periods, so its p99 and longest period compare
fairly: on a shared machine the load of other jobs moves both); then a trial
(``--trial``, default ``config/trials/circle.yaml``) played by a trial runner at the control
rate and recorded by a recorder (both nodes of this process, as ``cdsm trial --record`` runs
them), while the kinematics node computes every tip pose. Reported for each: p50 and
p99 of the period and the longest period, over the nominal ``1 / actuation.control_rate``,
and the periods above two nominal ones, and the load average around the run; goals: p99 <=
1.5 nominal and no period above 2 nominal while computing, and p99 <= 1.5 nominal of the
control thread during the trial (``trial_goal_met``). ``--thread`` adds a last window,
the computation run as it was before the worker process (a thread of this process).
``--control-rate HZ`` sets ``actuation.control_rate`` and ``encoder_rate`` (at most 500 Hz
for 3 motors within the bus-load budget); ``--skip-compute`` runs the trial window alone.

Run: ``.venv/bin/python bench/bench_control_loop.py [--baseline-seconds S] [--samples N]
[--thread] [--control-rate HZ] [--trial FILE] [--skip-compute]``. Prints one JSON.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import random
import tempfile
import threading
import time
from typing import Callable, Dict, List
import uuid

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from cdsm_ros.actuation.config import DEFAULTS
from cdsm_ros.ros.bringup import create_nodes, destroy_nodes
from cdsm_ros.ros.recorder import Recorder
from cdsm_ros.ros.runtime import NodeThreadsExecutor
from cdsm_ros.ros.trial_runner import TrialRunner
from cdsm_ros.trials import load_trial, TrialLimits
from cdsm_ros.workspace_box import compute_from_params, SAMPLES_MAX

TRIAL = Path(__file__).resolve().parent.parent / 'config' / 'trials' / 'circle.yaml'

GOAL_P99 = 1.5        # p99 of the period, in nominal periods
GOAL_MAX = 2.0        # longest period, in nominal periods


class Probe:
    """Record the control callback's stamps of ``motor_states`` [s]."""

    def __init__(self, context: Context) -> None:
        self.node = Node('bench_control_loop_probe', context=context)
        self.stamps: List[float] = []
        self.node.create_subscription(JointState, 'motor_states', self._on_state, 1000)
        self.client = self.node.create_client(Trigger, '/workspace_node/compute')
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)

    def _on_state(self, msg: JointState) -> None:
        self.stamps.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)

    def spin_until(self, done: Callable[[], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not done():
            if time.monotonic() > deadline:
                raise TimeoutError(f'{what}: not done in {timeout} s')
            self.executor.spin_once(timeout_sec=0.01)

    def window(self, run: Callable[[], None]) -> np.ndarray:
        """Return the control periods [s] observed while ``run()`` runs."""
        first = len(self.stamps)
        run()
        return np.diff(np.asarray(self.stamps[first:]))

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def figures(periods: np.ndarray, nominal: float) -> Dict[str, object]:
    """Return p50, p99 and max of ``periods`` over ``nominal``, and the gaps above 2."""
    ratio = periods / nominal
    return {
        'periods': int(periods.size),
        'p50_ms': round(1e3 * float(np.percentile(periods, 50)), 3),
        'p99_ms': round(1e3 * float(np.percentile(periods, 99)), 3),
        'max_ms': round(1e3 * float(periods.max()), 3),
        'p50_over_nominal': round(float(np.percentile(ratio, 50)), 3),
        'p99_over_nominal': round(float(np.percentile(ratio, 99)), 3),
        'max_over_nominal': round(float(ratio.max()), 3),
        'periods_above_2_nominal': int(np.count_nonzero(ratio > GOAL_MAX)),
    }


def meets_goal(window: Dict[str, object]) -> bool:
    """Return True when a window's p99 and longest period are within the goal."""
    return window['p99_over_nominal'] <= GOAL_P99 and window['max_over_nominal'] <= GOAL_MAX


def play_recorded(probe: Probe, trial_path: Path, rate: float, bag: Path,
                  answer: Dict[str, object]) -> Callable[[], None]:
    """Return a window's run: the trial played at ``rate`` Hz and recorded to ``bag``.

    The trial runner and the recorder share the probe's executor (the main thread), as
    ``cdsm trial --record`` runs them on one executor.
    """
    trial = load_trial(trial_path, TrialLimits.from_params({}))

    def run() -> None:
        context = probe.node.context
        recorder = Recorder(str(bag), context=context)
        overrides = [Parameter('publish_rate', value=float(rate)),
                     Parameter('min_subscribers', value=2)]

        def ready() -> bool:
            recorder.discover()
            return not recorder.missing()
        runner = TrialRunner(trial=trial, ready=ready, parameter_overrides=overrides,
                             context=context)
        for node in (recorder, runner):
            probe.executor.add_node(node)
        start = time.monotonic()
        try:
            probe.spin_until(lambda: runner.done, 120, 'the trial')
        finally:
            answer.update(trial=trial_path.name, trial_seconds=round(time.monotonic() - start, 2),
                          trial_ok=runner.ok, trial_error=runner.error or '',
                          setpoints_published=runner.published,
                          messages_recorded=sum(recorder.counts.values()))
            for node in (runner, recorder):
                probe.executor.remove_node(node)
                node.destroy_node()
    return run


def main(argv=None) -> dict:
    """Run the benchmark and print the JSON result."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--baseline-seconds', type=float, default=5.0)
    parser.add_argument('--samples', type=int, default=SAMPLES_MAX,
                        help=f'workspace.samples of the request (default {SAMPLES_MAX})')
    parser.add_argument('--thread', action='store_true',
                        help='also measure the computation on a thread of this process')
    parser.add_argument('--control-rate', type=float, default=DEFAULTS['control_rate'],
                        help='actuation.control_rate and encoder_rate [Hz] (default '
                             f'{DEFAULTS["control_rate"]:g})')
    parser.add_argument('--trial', type=Path, default=TRIAL,
                        help='trial played and recorded in the last window')
    parser.add_argument('--skip-compute', action='store_true',
                        help='no ~/compute windows: a baseline and the trial only')
    args = parser.parse_args(argv)
    rate = float(args.control_rate)
    nominal = 1.0 / rate
    context = Context()
    rclpy.init(context=context, domain_id=random.SystemRandom().randint(1, 101))
    params = {'actuation.channel': f'bench_{uuid.uuid4().hex}',
              'actuation.control_rate': rate, 'actuation.encoder_rate': rate,
              'workspace.compute_on_start': False, 'workspace.samples': args.samples}
    nodes = create_nodes(params, context=context)
    executor = NodeThreadsExecutor(context)
    for node in nodes:
        executor.add_node(node)
    probe = Probe(context)
    spinning = threading.Thread(target=executor.spin, daemon=True)
    spinning.start()
    answer: Dict[str, object] = {}
    try:
        probe.spin_until(lambda: len(probe.stamps) > 100, 30, 'motor_states')   # warm-up
        probe.spin_until(probe.client.service_is_ready, 30, '~/compute')

        def baseline(seconds: float) -> Callable[[], None]:
            def run() -> None:
                end = time.monotonic() + seconds
                probe.spin_until(lambda: time.monotonic() > end, seconds + 1, 'baseline')
            return run

        def worker() -> None:
            future = probe.client.call_async(Trigger.Request())
            start = time.monotonic()
            probe.spin_until(future.done, 300, 'the ~/compute answer')
            answer.update(seconds=round(time.monotonic() - start, 2),
                          success=future.result().success)

        def in_thread() -> None:
            job = threading.Thread(target=compute_from_params,
                                   args=({'workspace.samples': args.samples},))
            start = time.monotonic()
            job.start()
            probe.spin_until(lambda: not job.is_alive(), 300, 'the thread computation')
            answer['thread_seconds'] = round(time.monotonic() - start, 2)

        controller = next(n for n in nodes if n.get_name() == 'actuator_node').controller
        loop: Dict[str, np.ndarray] = {}

        def measured(name: str, run: Callable[[], None]) -> np.ndarray:
            # Both clocks: motor_states (each measurement, as published) and the control
            # loop's own thread (its ticks during the window).
            before = controller.status().ticks
            periods = probe.window(run)
            loop[name] = controller.recent_periods(controller.status().ticks - before)
            return periods

        load_before = os.getloadavg()[0]
        windows = {'baseline': measured('baseline', baseline(args.baseline_seconds))}
        if not args.skip_compute:
            windows['computing_in_worker_process'] = measured('computing_in_worker_process',
                                                              worker)
            windows['baseline_as_long'] = measured('baseline_as_long',
                                                   baseline(float(answer['seconds'])))
        with tempfile.TemporaryDirectory(prefix='bench_control_loop_') as folder:
            windows['trial_recorded'] = measured('trial_recorded', play_recorded(
                probe, args.trial, rate, Path(folder) / 'bag', answer))
        answer['load_average_1min'] = [round(load_before, 2), round(os.getloadavg()[0], 2)]
        if args.thread:
            windows['computing_in_a_thread_before'] = probe.window(in_thread)
    finally:
        executor.shutdown()
        probe.close()
        destroy_nodes(nodes)
        rclpy.try_shutdown(context=context)
    result = {
        'control_rate_hz': rate, 'nominal_period_ms': 1e3 * nominal,
        'workspace_samples': args.samples, 'compute': answer,
        'windows': {name: figures(periods, nominal) for name, periods in windows.items()},
        'control_thread_windows': {name: figures(periods, nominal)
                                   for name, periods in loop.items() if periods.size},
        'goal': f'while computing: p99 <= {GOAL_P99} nominal, no period above {GOAL_MAX}; '
                f'while a trial plays and is recorded: p99 of the control thread <= '
                f'{GOAL_P99} nominal',
    }
    trial = result['control_thread_windows'].get('trial_recorded')
    result['trial_goal_met'] = bool(answer.get('trial_ok')) and trial is not None and \
        trial['p99_over_nominal'] <= GOAL_P99
    if not args.skip_compute:
        during = [result[key]['computing_in_worker_process']
                  for key in ('windows', 'control_thread_windows')
                  if 'computing_in_worker_process' in result[key]]
        quiet = all(meets_goal(result[key]['baseline_as_long'])
                    for key in ('windows', 'control_thread_windows')
                    if 'baseline_as_long' in result[key])
        result['goal_met'] = bool(answer.get('success')) and all(meets_goal(w) for w in during)
        result['baseline_as_long_meets_goal'] = quiet
        result['verdict'] = (
            'goal met' if result['goal_met'] else
            'goal not met' if quiet else
            'goal not met, nor by the baseline of the same length without a computation: the '
            'load of other jobs on this machine dominates (compare the two windows)')
    print(json.dumps(result, indent=2))
    return result


if __name__ == '__main__':
    main()
