"""``cdsm trial``'s ROS part: a trial runner node (and a recorder) on the running suite.

The command line (:mod:`cdsm_ros.cli.trial`) validates the trial, shows the progress and
prints the outcome; this module runs the nodes through :class:`cdsm_ros.ros.runtime.Runtime`:
Ctrl-C or SIGTERM stops the trial at once (the actuator holds the last setpoint) and closes
the bag, at any moment.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping, Optional

from rclpy.context import Context
from rclpy.parameter import Parameter

from cdsm_ros.ros.recorder import Recorder
from cdsm_ros.ros.runtime import Runtime
from cdsm_ros.ros.trial_runner import LIMIT_PARAMS, TrialRunner
from cdsm_ros.trials import Setpoint, Trial

#: Longest wait for the recorder to have every published setpoint [s].
RECORD_DRAIN_TIMEOUT = 5.0


@dataclass
class TrialOutcome:
    """How a trial ended.

    Attributes
    ----------
    ok : bool
        The whole trial was played.
    stopped : str
        What stopped it before its end (``'SIGINT'``, ``'SIGTERM'``, ``'request'``), or ``''``.
    where : str
        Where it was then (``'at step 2/5 ...'``, ``'before the first setpoint'``).
    error : str
        Why it failed (the runner's reason), or ``''``.
    bag : str, optional
        The closed bag (with ``record``; None if the trial failed: the shutdown closed it).
    messages : int
        Messages in the bag.
    """

    ok: bool = False
    stopped: str = ''
    where: str = ''
    error: str = ''
    bag: Optional[str] = None
    messages: int = 0


def play(trial: Trial, params: Mapping[str, Any], *, record: Optional[str] = None,
         storage: str = 'mcap', rate: float = 50.0, timeout: float = 10.0,
         actuator: str = 'actuator_node',
         on_progress: Optional[Callable[[Setpoint], None]] = None,
         before_log: Optional[Callable[[], None]] = None) -> TrialOutcome:
    """Play a validated trial on the running suite; record it into ``record`` if given.

    Parameters
    ----------
    trial : Trial
        Validated against the limits and the model (:func:`cdsm_ros.trials.load_trial`).
    params : mapping
        Flat parameters of the params file: the ``robot.*`` ones and the actuation limits
        go to the runner.
    record : str, optional
        Bag directory to create; the trial starts once the recorder has every topic that has
        a publisher, and the bag is closed once it has every setpoint published (at most
        :data:`RECORD_DRAIN_TIMEOUT` s).
    storage : str
        Bag storage with ``record``.
    rate : float
        Setpoint publish rate [Hz].
    timeout : float
        Longest wait for the actuator to subscribe [s].
    actuator : str
        Node name of the actuator whose ``/diagnostics`` say whether it accepts commands.
    on_progress : callable, optional
        Called with each setpoint published.
    before_log : callable, optional
        Called before the runner logs and once the trial ends, so that a progress line
        rewritten in place is ended first.

    Returns
    -------
    TrialOutcome
    """
    context = Context()
    outcome = TrialOutcome()
    with Runtime('cdsm trial', context=context, logger_name='cdsm') as rt:
        recorder = None
        if record:
            recorder = rt.add(lambda: Recorder(record, storage=storage, context=context))
        keep = {k: v for k, v in params.items()
                if k.startswith('robot.') or k[len('actuation.'):] in LIMIT_PARAMS}
        overrides = [Parameter(k, value=v) for k, v in keep.items()] + [
            Parameter('publish_rate', value=float(rate)),
            Parameter('start_timeout', value=float(timeout)),
            Parameter('actuator_name', value=str(actuator)),
            Parameter('min_subscribers', value=2 if recorder else 1)]

        def recorder_ready() -> bool:
            # Start only once the recorder has every topic that has a publisher.
            recorder.discover()
            return not recorder.missing()
        runner = rt.add(lambda: TrialRunner(
            trial=trial, on_progress=on_progress, before_log=before_log,
            ready=recorder_ready if recorder else None, parameter_overrides=overrides,
            context=context))
        rt.spin(lambda: runner.done, period=0.05)
        if runner.ok and recorder is not None:
            # Every setpoint published reaches the bag before it is closed (the runner has
            # already waited for the actuator's diagnostics after the last one).
            def recorded() -> int:
                return sum(recorder.counts.get(t, 0) for t in runner.command_topics)
            rt.spin(lambda: recorded() >= runner.published, timeout=RECORD_DRAIN_TIMEOUT,
                    period=0.05)
        if before_log is not None:
            before_log()
        outcome.ok = runner.ok
        if rt.stop.requested and not runner.done:
            outcome.stopped = rt.stop.reason
            outcome.where = f'at {runner.last.progress()}' if runner.last is not None else \
                'before the first setpoint'
        elif not runner.ok:
            outcome.error = str(runner.error)
            return outcome      # the shutdown closes the bag
        if recorder is not None:
            outcome.bag = str(recorder.close())
            outcome.messages = sum(recorder.counts.values())
    if not (outcome.ok or outcome.stopped or outcome.error):
        # Stopped before the runner existed (a KeyboardInterrupt off the main thread).
        outcome.stopped, outcome.where = rt.stop.reason, 'before the first setpoint'
    return outcome
