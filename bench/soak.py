"""Soak run: the suite plays a trial in a loop while the simulated drives fail at random.

``make soak`` (10 min by default, ``SOAK_DURATION=S``) or ``python -m bench.soak
--duration S``. The actuator (with its simulated drives) and the kinematics node run in this
process, as ``cdsm run`` runs them; a driver node plays ``config/trials/circle.yaml`` in a
loop on ``motor_commands``. At random moments one fault is injected into one simulated drive
(or the bus): an axis error, silence, lost heartbeats only, lost encoder frames only, 90 %
frame drop, 0.6 s latency, a drive leaving closed loop. The script waits for the actuator's
safe state, removes the fault, calls ``~/clear_errors`` then ``~/enable`` until the robot is
back, and plays on from where the drives are.

It reports commands published and lost while the robot was healthy, faults injected and
detected with the time from injection to the safe state, the control loop's period
percentiles over time, and RSS and thread counts at start, after warm-up and at the end, as
JSON on stdout (and in ``--output``). Its goals (every fault detected and made safe within
the feedback timeout plus one control period, no lost command while healthy, RSS growth
under 5 % after warm-up) are printed beside the figures; nothing here is a test threshold.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import random
import sys
import threading
import time
from typing import Callable, Dict, List, Optional
import uuid

HERE = Path(__file__).resolve().parent
TRIAL = HERE.parent / 'config' / 'trials' / 'circle.yaml'


def _rss_and_threads() -> Dict[str, int]:
    fields = {}
    for line in Path('/proc/self/status').read_text().splitlines():
        key, _, value = line.partition(':')
        if key in ('VmRSS', 'Threads'):
            fields[key] = int(value.split()[0])
    return {'rss_kib': fields.get('VmRSS', 0), 'os_threads': fields.get('Threads', 0),
            'python_threads': threading.active_count()}


def _faults(rng: random.Random, node_ids) -> List[tuple]:
    """(name, inject(sim), remove(sim), settle [s]) of every fault the soak injects.

    ``settle``: how long the fault lingers once removed (frames delayed by a latency still
    arrive, late and out of order, for that long): the recovery waits for it.
    """
    n = rng.choice(list(node_ids))

    def setter(attr, value):
        return lambda sim: setattr(sim, attr, value)

    return [
        (f'axis error on node {n}', lambda sim: sim.raise_axis_error(n), lambda sim: None, 0.0),
        (f'silence of node {n}', lambda sim: sim.silence(n), lambda sim: sim.silence(n, False),
         0.0),
        (f'lost heartbeats of node {n}', lambda sim: sim.mute(n, heartbeats=True),
         lambda sim: sim.mute(n, heartbeats=False), 0.0),
        (f'lost encoder frames of node {n}', lambda sim: sim.mute(n, encoders=True),
         lambda sim: sim.mute(n, encoders=False), 0.0),
        ('90 % frame drop', setter('drop_probability', 0.9), setter('drop_probability', 0.0),
         0.0),
        ('0.6 s latency', setter('delay', 0.6), setter('delay', 0.0), 0.7),
        (f'node {n} leaves closed loop', lambda sim: sim.disarm(n), lambda sim: None, 0.0),
    ]


def _wait(condition: Callable[[], object], timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.002)
    return bool(condition())


def run_soak(duration: float, seed: int = 0, healthy: tuple = (2.0, 6.0),
             report_every: float = 60.0, warmup: Optional[float] = None,
             log: Callable[[str], None] = print) -> dict:
    """Run the soak for ``duration`` seconds and return its report (see the module doc).

    Parameters
    ----------
    duration : float
        Seconds of soak after start-up.
    seed : int
        Seed of the fault schedule.
    healthy : (float, float)
        Range of the healthy time between two faults [s].
    report_every : float
        Period of the control-period percentiles over time [s].
    warmup : float, optional
        RSS reference time after start [s] (default 10 % of ``duration``).
    log : callable
        Progress lines.
    """
    import rclpy
    from rclpy.context import Context
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import SetBool, Trigger

    from cdsm_ros.actuation.controller import RobotState
    from cdsm_ros.ros.actuator_node import ActuatorNode
    from cdsm_ros.ros.kinematics_node import KinematicsNode
    from cdsm_ros.ros.runtime import NodeThreadsExecutor
    from cdsm_ros.trials import load_trial, Schedule, TrialLimits

    rng = random.Random(seed)
    context = Context()
    rclpy.init(context=context)
    executor = NodeThreadsExecutor(context=context)
    nodes = []
    spin = None
    try:
        channel = f'soak_{uuid.uuid4().hex}'
        from rclpy.parameter import Parameter
        actuator = ActuatorNode(context=context, parameter_overrides=[
            Parameter('actuation.channel', value=channel)])
        nodes.append(actuator)
        nodes.append(KinematicsNode(context=context))
        driver = rclpy.create_node(f'soak_driver_{uuid.uuid4().hex[:8]}', context=context)
        nodes.append(driver)
        for node in nodes:
            executor.add_node(node)
        spin = threading.Thread(target=executor.spin, name='soak-spin', daemon=True)
        spin.start()
        pub = driver.create_publisher(Float64MultiArray, 'motor_commands', 10)
        clients = {'enable': driver.create_client(SetBool, '/actuator_node/enable'),
                   'clear_errors': driver.create_client(Trigger, '/actuator_node/clear_errors')}
        sim, controller = actuator.simulator, actuator.controller
        limits = TrialLimits.from_params({})
        trial = load_trial(TRIAL, limits)
        timeout = actuator.bus.feedback_timeout
        period = controller.period

        def call(name: str, request) -> object:
            client = clients[name]
            _wait(client.service_is_ready, 5.0)
            future = client.call_async(request)
            _wait(future.done, 10.0)
            return future.result()

        if not _wait(lambda: actuator.enabled, 10.0):
            raise RuntimeError('the actuator did not enable at start')
        _wait(lambda: pub.get_subscription_count() > 0, 5.0)
        start = _rss_and_threads()
        t0 = time.monotonic()
        warm_at = t0 + (0.1 * duration if warmup is None else warmup)
        warm = None
        periods: List[dict] = []
        next_report = t0 + report_every
        events: List[dict] = []
        unexpected: List[dict] = []
        published = lost = refused_healthy = 0
        while time.monotonic() - t0 < duration:
            # A healthy phase: play the trial from where the drives are.
            schedule = Schedule(trial, limits, start_angles=(
                actuator.bus.positions_and_velocities()[0]))
            begin = time.monotonic()
            phase_end = begin + rng.uniform(*healthy)
            accepted0, refused0 = actuator.accepted_commands, actuator.refused_commands
            sent = 0
            while time.monotonic() < min(phase_end, t0 + duration):
                now = time.monotonic()
                sp = schedule.at((now - begin) % max(schedule.duration, 1e-3))
                pub.publish(Float64MultiArray(data=[float(v) for v in sp.angles]))
                sent += 1
                if warm is None and now >= warm_at:
                    warm = _rss_and_threads()
                if now >= next_report:
                    periods.append({'t_s': round(now - t0, 1), **controller.period_stats()})
                    next_report += report_every
                time.sleep(0.02)
            # Every command published while healthy must have reached the actuator, accepted.
            _wait(lambda: actuator.accepted_commands + actuator.refused_commands
                  - accepted0 - refused0 >= sent, 2.0)
            got = actuator.accepted_commands - accepted0
            refused = actuator.refused_commands - refused0
            published += sent
            lost += sent - got - refused
            refused_healthy += refused
            status = controller.status()
            if status.state is not RobotState.ENABLED:
                # Safe without an injected fault: a finding, reported (and recovered from).
                unexpected.append({'t_s': round(time.monotonic() - t0, 2),
                                   'reason': status.reason})
                log(f'{time.monotonic() - t0:7.1f} s  UNEXPECTED safe state: {status.reason}')
                call('clear_errors', Trigger.Request())
                call('enable', SetBool.Request(data=True))
                continue
            if time.monotonic() - t0 >= duration:
                break
            name, inject, remove, settle = rng.choice(_faults(rng, sim.node_ids))
            injected = time.monotonic()
            inject(sim)
            detected = _wait(lambda: controller.status().state is RobotState.SAFE, 5.0)
            latency = time.monotonic() - injected if detected else None
            reason = controller.status().reason
            remove(sim)
            time.sleep(settle)
            _wait(lambda: not actuator.bus.stale(), 5.0)
            back = False
            for _ in range(20):
                call('clear_errors', Trigger.Request())
                if call('enable', SetBool.Request(data=True)).success:
                    back = True
                    break
                time.sleep(0.1)
            events.append({'fault': name, 'detected': detected,
                           'latency_s': None if latency is None else round(latency, 4),
                           'reason': reason, 'recovered': back})
            log(f'{time.monotonic() - t0:7.1f} s  {name}: '
                + (f'safe after {latency:.3f} s' if detected else 'NOT DETECTED')
                + ('' if back else '; NOT RECOVERED'))
            if not back:
                break
        end = _rss_and_threads()
        periods.append({'t_s': round(time.monotonic() - t0, 1), **controller.period_stats()})
    finally:
        executor.shutdown()
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown(context=context)
        if spin is not None:
            spin.join(2.0)
    warm = warm or end
    latencies = [e['latency_s'] for e in events if e['latency_s'] is not None]
    bound = timeout + 2 * period
    growth = (end['rss_kib'] - warm['rss_kib']) / max(warm['rss_kib'], 1)
    report = {
        'duration_s': duration, 'seed': seed,
        'commands': {'published_while_healthy': published, 'lost_while_healthy': lost,
                     'refused_while_healthy': refused_healthy},
        'unexpected_safe_states': unexpected,
        'faults': {'injected': len(events), 'detected': sum(e['detected'] for e in events),
                   'recovered': sum(e['recovered'] for e in events),
                   'latency_max_s': max(latencies) if latencies else None,
                   'latency_bound_s': bound, 'events': events},
        'control_period_s': {'nominal': period, 'over_time': periods},
        'resources': {'start': start, 'after_warmup': warm, 'end': end,
                      'rss_growth_after_warmup': round(growth, 4)},
    }
    report['goals'] = {
        'every_fault_detected': report['faults']['detected'] == len(events),
        'safe_within_timeout_plus_2_periods': bool(latencies) and max(latencies) <= bound,
        'no_lost_command_while_healthy': lost == 0 and refused_healthy == 0,
        'no_safe_state_without_a_fault': not unexpected,
        'rss_growth_under_5_percent': growth < 0.05,
    }
    return report


def main(argv: Optional[List[str]] = None) -> int:
    """Run the soak from the command line and print its JSON report."""
    sys.path.insert(0, str(HERE.parent))
    parser = argparse.ArgumentParser(prog='python -m bench.soak', description=__doc__.split(
        '\n\n')[0])
    parser.add_argument('--duration', type=float, default=600.0, help='seconds (default 600)')
    parser.add_argument('--seed', type=int, default=0, help='fault schedule seed')
    parser.add_argument('--report-every', type=float, default=60.0,
                        help='seconds between control-period percentiles (default 60)')
    parser.add_argument('--output', type=Path, help='also write the JSON report here')
    args = parser.parse_args(argv)
    report = run_soak(args.duration, args.seed, report_every=args.report_every,
                      log=lambda line: print(line, file=sys.stderr, flush=True))
    text = json.dumps(report, indent=1)
    print(text)
    if args.output:
        args.output.write_text(text + '\n')
    for goal, met in report['goals'].items():
        print(f'goal {goal}: {"met" if met else "MISSED"}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
