"""Scripted trials without ROS: trial files, their validation, expansion and schedule.

See :mod:`cdsm_ros.trials.schema` for the file schema. Typical use::

    limits = TrialLimits.from_params(load_params('config/cdsm.yaml'))
    trial = load_trial('config/trials/circle.yaml', limits)     # TrialError if refused
    schedule = Schedule(trial, limits, start_angles=measured)
    setpoint = schedule.at(t)                                   # what to publish at t [s]
"""

from cdsm_ros.trials.limits import TrialLimits
from cdsm_ros.trials.schedule import Schedule, Setpoint
from cdsm_ros.trials.schema import CABLE_LENGTHS, load_trial, MOTOR_ANGLES, parse_trial
from cdsm_ros.trials.schema import Step, Trial, TrialError

__all__ = ['CABLE_LENGTHS', 'MOTOR_ANGLES', 'Schedule', 'Setpoint', 'Step', 'Trial',
           'TrialError', 'TrialLimits', 'load_trial', 'parse_trial']
