"""The trial runner node: plays a trial file on the running suite, then stops.

It waits (up to ``start_timeout``) until the actuator subscribes to the command topics the
trial uses, takes the measured ``motor_states`` as the start of the first ramp (the zero
angles if none arrive within ``state_timeout``), then publishes the schedule's setpoint on
``motor_commands`` / ``cable_length_commands`` at ``publish_rate``. Every target was checked
when the file was loaded (limits, spool range, model), so a bad trial never moves a motor.

When the trial has been played (or has failed), :attr:`TrialRunner.done` is true and
:meth:`TrialRunner.wait` returns; ``main`` then shuts down. Nothing calls ``sys.exit`` in a
callback.

Parameters: ``trial_file`` (path), ``publish_rate`` [Hz], ``start_timeout`` [s],
``state_timeout`` [s], ``min_subscribers``, and the ``actuation.*`` / ``robot.*`` parameters
of the limits and the model (same names and defaults as the other nodes).
"""

from __future__ import annotations

from typing import Callable, Dict, List, Optional

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from cdsm_ros.actuation.config import SPEC as ACTUATION_SPEC
from cdsm_ros.kinematics.model import ROBOT_DEFAULTS
from cdsm_ros.ros.node_support import declare
from cdsm_ros.topics import CABLE_LENGTH_COMMANDS, MOTOR_COMMANDS, MOTOR_STATES
from cdsm_ros.trials import CABLE_LENGTHS, load_trial, MOTOR_ANGLES, Schedule, Setpoint
from cdsm_ros.trials import Trial, TrialError, TrialLimits

#: The actuation parameters the limits need (the rest belong to the actuator node).
LIMIT_PARAMS = ('motor_names', 'spool_radius', 'winding_sign', 'rest_length', 'zero_angle',
                'angle_min', 'angle_max', 'velocity_limit')
TOPIC_OF = {MOTOR_ANGLES: MOTOR_COMMANDS, CABLE_LENGTHS: CABLE_LENGTH_COMMANDS}


class TrialRunner(Node):
    """Play one trial (see the module docstring).

    Parameters
    ----------
    node_name : str
        ROS node name.
    trial : Trial, optional
        An already validated trial (then ``trial_file`` is not read).
    on_progress : callable, optional
        Called with each :class:`~cdsm_ros.trials.Setpoint` published.
    ready : callable, optional
        Extra start condition (e.g. a recorder has subscribed), polled while waiting.
    **kwargs
        Passed to ``rclpy.node.Node``.

    Raises
    ------
    TrialError
        The trial file is refused (no motor has moved).
    """

    def __init__(self, node_name: str = 'trial_runner', trial: Optional[Trial] = None,
                 on_progress: Optional[Callable[[Setpoint], None]] = None,
                 ready: Optional[Callable[[], bool]] = None, **kwargs):
        super().__init__(node_name, **kwargs)
        try:
            self._setup(trial, on_progress, ready)
        except Exception:
            self.destroy_node()       # nothing half-open stays behind a refused trial
            raise

    def _setup(self, trial: Optional[Trial], on_progress, ready) -> None:
        trial_file = declare(self, 'trial_file', '', 'trial YAML to play (config/trials/)',
                             read_only=True)
        self.publish_rate = declare(self, 'publish_rate', 50.0, 'setpoint publish rate [Hz]',
                                    minimum=0.1, maximum=1000.0, read_only=True)
        self.start_timeout = declare(self, 'start_timeout', 10.0, 'longest wait for the '
                                     'actuator to subscribe to the commands [s]',
                                     minimum=0.0, maximum=3600.0)
        self.state_timeout = declare(self, 'state_timeout', 2.0, 'longest wait for '
                                     'motor_states to start the first ramp from [s]',
                                     minimum=0.0, maximum=3600.0)
        self.min_subscribers = declare(self, 'min_subscribers', 1, 'subscribers each command '
                                       'topic needs before the trial starts', minimum=0,
                                       maximum=100)
        params = {}
        for name in LIMIT_PARAMS:
            default, description = ACTUATION_SPEC[name]
            params['actuation.' + name] = declare(self, 'actuation.' + name, default,
                                                  description, read_only=True)
        for name, default in ROBOT_DEFAULTS.items():
            params[name] = declare(self, name, default, f'robot geometry ({name}), see '
                                   'config/cdsm.yaml', read_only=True)
        self.limits = TrialLimits.from_params(params)
        if trial is None:
            if not trial_file:
                raise TrialError('parameter trial_file is empty: name a trial YAML '
                                 '(e.g. config/trials/circle.yaml)')
            trial = load_trial(trial_file, self.limits)
        self.trial = trial
        Schedule(trial, self.limits)          # ramp speeds from the zero angles: refuse early
        self._on_progress = on_progress
        self._ready = ready
        kinds = {s.kind for s in trial.steps}
        self._pubs: Dict[str, object] = {
            kind: self.create_publisher(Float64MultiArray, TOPIC_OF[kind], 10)
            for kind in (MOTOR_ANGLES, CABLE_LENGTHS) if kind in kinds}
        self._measured: Dict[str, float] = {}
        self.create_subscription(JointState, MOTOR_STATES, self._on_states, 10)
        self.schedule: Optional[Schedule] = None
        self.state = 'waiting'
        self.error: Optional[str] = None
        self.last: Optional[Setpoint] = None
        self.published = 0
        self._created = self._now()
        self._subscribed_at: Optional[float] = None
        self._t0 = 0.0
        self._timer = self.create_timer(1.0 / self.publish_rate, self._tick)
        self.get_logger().info(f'trial {trial.name!r}: {len(trial.steps)} steps, '
                               f'{trial.duration:.1f} s; waiting for the actuator')

    # --- state -----------------------------------------------------------------------------

    @property
    def done(self) -> bool:
        """True once the trial has been played or has failed."""
        return self.state in ('done', 'failed')

    @property
    def ok(self) -> bool:
        """True when the whole trial was played."""
        return self.state == 'done'

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_states(self, msg: JointState) -> None:
        self._measured.update(zip(msg.name, msg.position))

    def _fail(self, reason: str) -> None:
        self.state, self.error = 'failed', reason
        self._timer.cancel()
        self.get_logger().error(reason)

    # --- playing ---------------------------------------------------------------------------

    def _subscribed(self) -> bool:
        return all(p.get_subscription_count() >= self.min_subscribers
                   for p in self._pubs.values())

    def _tick(self) -> None:
        now = self._now()
        if self.state == 'waiting':
            self._wait(now)
        if self.state != 'playing':
            return
        sp = self.schedule.at(now - self._t0)
        msg = Float64MultiArray()
        msg.data = [float(v) for v in sp.values]
        self._pubs[sp.kind].publish(msg)
        self.published += 1
        if self.last is None or sp.step != self.last.step:
            self.get_logger().debug(f'{sp.label}: {sp.kind} {msg.data}')
        self.last = sp
        if self._on_progress is not None:
            self._on_progress(sp)
        if sp.phase == 'done':
            self.state = 'done'
            self._timer.cancel()
            self.get_logger().info(f'trial {self.trial.name!r} done: {self.published} '
                                   'setpoints published')

    def _wait(self, now: float) -> None:
        if not (self._subscribed() and (self._ready is None or self._ready())):
            if now - self._created > self.start_timeout:
                topics = ', '.join(TOPIC_OF[k] for k in self._pubs)
                self._fail(f'no actuator after {self.start_timeout:g} s: nothing subscribes '
                           f'to {topics} (is the suite running, in the same ROS_DOMAIN_ID '
                           'and namespace?)')
            return
        if self._subscribed_at is None:
            self._subscribed_at = now
        names = list(self.limits.spool.names)
        have = all(n in self._measured for n in names)
        if not have and now - self._subscribed_at < self.state_timeout:
            return
        start = np.array([self._measured[n] for n in names]) if have else None
        if not have:
            self.get_logger().warning('no motor_states: the first ramp starts from the zero '
                                      'angles')
        try:
            self.schedule = Schedule(self.trial, self.limits, start)
        except TrialError as exc:
            self._fail(str(exc))
            return
        self.state, self._t0 = 'playing', now

    def wait(self, executor, timeout: Optional[float] = None) -> bool:
        """Spin ``executor`` until :attr:`done` (or ``timeout`` s of wall time); return ok."""
        import time
        deadline = None if timeout is None else time.monotonic() + timeout
        while not self.done and (deadline is None or time.monotonic() < deadline):
            executor.spin_once(timeout_sec=0.05)
        return self.ok


def main(args: Optional[List[str]] = None) -> int:
    """Play ``trial_file`` and exit: 0 when played, 1 when refused or failed."""
    rclpy.init(args=args)
    node = None
    status = 1
    try:
        node = TrialRunner()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        status = 0 if node.wait(executor) else 1
    except (KeyboardInterrupt, ExternalShutdownException):
        status = 130
    except (ValueError, RuntimeError, OSError) as exc:
        logger = node.get_logger() if node is not None else rclpy.logging.get_logger('cdsm')
        logger.fatal(f'{exc}')
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status
