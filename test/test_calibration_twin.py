"""End to end: the shipped calibration trial (shortened) recorded on the twin, then fitted.

The suite runs in-process with the twin (config/twin.yaml: a true robot 5 % off, tracker
noise 0.2 mm); the trial plays with the trial runner, the recorder writes the bag, and
``cdsm calibrate`` must recover what test_calibration.py's docstring says (identifiable
quantities within five standard errors here, not three: see the test; the residual within
1.5x the noise) and write a params file that loads.
"""

import json

from conftest import DEFAULT_PARAMS, REPO
import pytest
from test_calibration import check_recovery, CONFIGURED, NOISE, TWIN
import yaml

from cdsm_ros.cli import main
from cdsm_ros.params.file import load_params
from cdsm_ros.ros.recorder import Recorder
from cdsm_ros.ros.trial_runner import TrialRunner
from cdsm_ros.trials import parse_trial, TrialLimits

TRIAL = REPO / 'config' / 'trials' / 'calibration.yaml'


def test_calibration_trial_on_the_twin_recovers_the_true_robot(ros, tmp_path, capsys):
    # No tip target in a calibration trial: the tip controller's closed loop on the twin's
    # tracker would only load the test's one executor thread (the suite gives each node its
    # own), and late motor states there put tracked tips beside the wrong angles (seen with
    # it: a residual of 0.35 mm against the 0.3 mm bound in 1 of 7 runs; without: 4 of 4
    # passed).
    # The whole suite shares the test's one executor thread, and the full test run loads
    # the machine: drive timeouts of 2 s (not 0.5) and no start-up workspace computation keep
    # a stall from making the robot safe mid-trial (seen once: no heartbeat for 0.54 s).
    # The defaults are config/cdsm.yaml's (CONFIGURED: test_params_spec checks they agree).
    ros.suite('cal', {'tip_measured_topic': '', 'actuation.heartbeat_timeout': 2.0,
                      'actuation.feedback_timeout': 2.0}, twin=str(TWIN))
    spec = yaml.safe_load(TRIAL.read_text())
    spec.update(ramp_time=0.2, hold_time=1.0)            # shorter than the shipped trial
    trial = parse_trial(spec, TrialLimits.from_params(CONFIGURED), 'calibration')
    bag = tmp_path / 'cal'
    recorder = ros.add(Recorder(str(bag), context=ros.context))

    def ready():
        recorder.discover()
        return not recorder.missing() and '/tip_measured' in recorder.subscribed

    runner = ros.add(TrialRunner(trial=trial, ready=ready, context=ros.context,
                                 parameter_overrides=[]))
    ros.spin_until(lambda: runner.done, timeout=90.0, what='calibration trial played')
    assert runner.ok, runner.error
    ros.spin_for(0.2)
    path = recorder.close()
    out = tmp_path / 'fitted.yaml'
    capsys.readouterr()
    assert main(['calibrate', str(path), '--params', str(DEFAULT_PARAMS), '--output',
                 str(out)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary['holds'] == len(trial.steps) and summary['times_from'] == 'header stamps'
    assert summary['residual_after']['rms_m'] < 1.5 * NOISE
    fitted = load_params(out, 'cdsm')
    # The library's result of the same bag, for the standard errors and the comparison.
    from cdsm_ros.calibration import calibrate, read_samples
    from cdsm_ros.report.bag import read_bag
    result = calibrate(read_samples(read_bag(path), CONFIGURED), CONFIGURED)
    # Within 5 standard errors here, not 3: a live run is not the synthetic test's fixed
    # seed, and 13 quantities at 3 each fail about 4 % of runs by chance alone. Measured over
    # 10 runs: (fitted - true) / se has a spread of 1.12 and a largest |z| of 3.9 (CI failed
    # once at 4.1, the tracker's rotation); the configured cable offset, rest lengths
    # and radii are 14 to 35 standard errors from the true ones.
    check_recovery(result, bound=5.0)
    assert fitted['actuation.spool_radius'] == pytest.approx(
        result.params['actuation.spool_radius'], rel=1e-6)
