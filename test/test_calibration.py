"""cdsm calibrate: the library on samples of the twin's true robot, bags written here, the CLI.

What the recovery compares, and why: the configured robot is config/cdsm.yaml, the true one
config/twin.yaml (offset +5 %, rest lengths +5 %, radii +-5 %, zero angles +3/-2/+4 deg,
tracker 0.6 m away, upside down). With the motor angles measured, a cable is
``L = rest - s r (theta - zero) = (rest + s r zero) - s r theta``: rest and zero enter only
through ``rest + s r zero``, so the fit keeps the configured zero angles and fits the rest
lengths, which must come out as the twin's *equivalent* rest length at the configured zero
``rest_true + s r_true (zero_true - zero_cfg)``; the radii (the slopes), the cable offset
and the tracker pose are compared directly. Each within three standard errors, and the
tip residual after the fit (RMS per coordinate) within 1.5x the tracker's 0.2 mm noise.
"""

import json

from conftest import DEFAULT_PARAMS, REPO
import numpy as np
import pytest

from cdsm_ros.calibration import calibrate, CalibrationError, read_samples
from cdsm_ros.calibration.model import CalibrationModel, Configured, parameters, parse_fit
from cdsm_ros.calibration.model import rotation_vector
from cdsm_ros.calibration.samples import Samples
from cdsm_ros.cli import main
from cdsm_ros.kinematics.jacobians import cable_matrix
from cdsm_ros.kinematics.rotations import matrix_to_quaternion
from cdsm_ros.params.file import load_params
from cdsm_ros.recording.bag_writer import BagWriter, jazzy_typestore
from cdsm_ros.report import make_report
from cdsm_ros.report.bag import read_bag
from cdsm_ros.trials.limits import TrialLimits
from cdsm_ros.twin import pose_to_matrix, TrackerNoise, TrueRobot

TWIN = REPO / 'config' / 'twin.yaml'
NOISE = 2e-4
CONFIGURED = load_params(DEFAULT_PARAMS, 'cdsm')
TRUE = {**CONFIGURED, **load_params(TWIN, 'tracker_sim_node')}
MOTORS = ['motor_1', 'motor_2', 'motor_3']


def hold_angles(arcs=(0.078, 0.085, 0.092), bends=(0.0, 0.3, 0.6), planes=6):
    """Motor angles of the configured model for bends over the workspace, one per hold."""
    limits = TrialLimits.from_params(CONFIGURED)
    a = cable_matrix(limits.model.geometry)
    out = []
    for arc in arcs:
        for theta in bends:
            for phi in np.linspace(0, 2 * np.pi, planes if theta else 1, endpoint=False):
                out.append(limits.spool.lengths_to_angles(
                    a @ [theta * np.cos(phi), theta * np.sin(phi), arc]))
    return np.array(out)


def synthetic_samples(angles, per_hold=20, seed=0):
    twin = TrueRobot.from_params(TRUE)
    noise = TrackerNoise(NOISE, 1e-3, seed)
    held = np.repeat(angles, per_hold, axis=0)
    poses = np.array([noise.apply(t) for t in twin.tip_from_motor_angles(held)])
    hold = np.repeat(np.arange(len(angles)), per_hold)
    return Samples(np.arange(len(held)) * 0.01, held, poses[:, :3, 3],
                   matrix_to_quaternion(poses[:, :3, :3]), hold,
                   [(float(k), k + 1.0) for k in range(len(angles))], [], 'test', 'synthetic')


def equivalent_rest():
    """Return the twin's rest lengths at the configured zero angles (module docstring)."""
    r, s = np.array(TRUE['actuation.spool_radius']), np.array(TRUE['actuation.winding_sign'])
    return (np.array(TRUE['actuation.rest_length'])
            + s * r * (np.array(TRUE['actuation.zero_angle'])
                       - np.array(CONFIGURED['actuation.zero_angle'])))


def check_recovery(result, bound=3.0):
    """Every compared quantity within ``bound`` standard errors; residual within 1.5x noise."""
    got = {p.name: (v, s)
           for p, v, s in zip(result.parameters, result.values, result.standard_errors)}
    want = {'robot.cable_offset[0]': TRUE['robot.cable_offset'][0]}
    for i, rest in enumerate(equivalent_rest()):
        want[f'actuation.rest_length[{i}]'] = rest
        want[f'actuation.spool_radius[{i}]'] = TRUE['actuation.spool_radius'][i]
    true_pose = pose_to_matrix(TRUE['tracker.base_to_tracker'])
    for i, axis in enumerate('xyz'):
        want[f'tracker.base_to_tracker.{axis}'] = true_pose[i, 3]
    for name, value in want.items():
        fitted, se = got[name]
        assert abs(fitted - value) < bound * se, (name, fitted, value, se)
    # The rotation: the error rotation (tracker frame, as the fitted correction w).
    fitted_pose = pose_to_matrix(result.params['tracker.base_to_tracker'])
    error = rotation_vector(true_pose[:3, :3] @ fitted_pose[:3, :3].T)
    se = [got[f'tracker.base_to_tracker.r{a}'][1] for a in 'xyz']
    assert np.all(np.abs(error) < bound * np.array(se)), (error, se)
    assert result.after.rms < 1.5 * NOISE
    assert result.after.rms < result.before.rms


def test_recovers_the_twin_from_synthetic_samples():
    result = calibrate(synthetic_samples(hold_angles()), CONFIGURED)
    check_recovery(result)
    assert result.sigma == pytest.approx(NOISE, rel=0.1)


@pytest.mark.parametrize('fit', ['cable_offset,cable_angles,rest_length,spool_radius',
                                 'cable_rotation,zero_angle,spool_radius,base_to_tracker'])
def test_analytic_jacobian_matches_finite_differences(fit):
    """Two sections, every group: the analytic columns against central differences."""
    params = {'robot.section_count': 2, 'robot.cable_offset': [0.02, 0.015],
              'robot.cable_angles': [1.5, 3.7, 5.8, 0.5, 2.6, 4.7],
              'actuation.motor_names': [f'm{i}' for i in range(6)],
              'actuation.spool_radius': [0.01] * 6, 'actuation.winding_sign': [1.0] * 6,
              'actuation.rest_length': [0.08, 0.08, 0.08, 0.16, 0.16, 0.16],
              'actuation.zero_angle': [0.0] * 6,
              'tracker.base_to_tracker': [0.1, -0.05, 0.6, 1.0, 0.0, 0.0, 0.0]}
    configured = Configured.from_params(params)
    fitted = parameters(parse_fit(fit, configured), configured)
    model = CalibrationModel(configured, fitted)
    rng = np.random.default_rng(3)
    angles = rng.uniform(-0.5, 0.5, (5, 6))
    x = model.x0 + rng.normal(0, 1e-3, len(fitted)) * np.where(
        [p.unit == 'm' for p in fitted], 1.0, 30.0)
    pred = model.predict(x, angles)
    for k in range(len(fitted)):
        h = 1e-7 if fitted[k].unit == 'm' else 1e-6
        dx = np.zeros_like(x)
        dx[k] = h
        plus, minus = model.predict(x + dx, angles, False), model.predict(x - dx, angles, False)
        numeric = (plus.position - minus.position) / (2 * h)
        assert np.allclose(pred.d_position[:, :, k], numeric, atol=1e-6), fitted[k].name
        spin = rotation_vector(plus.rotation @ np.swapaxes(minus.rotation, 1, 2)) / (2 * h)
        assert np.allclose(pred.d_angle[:, :, k], spin, atol=1e-5), fitted[k].name


def test_refuses_pairs_that_cannot_be_separated():
    samples = synthetic_samples(hold_angles())
    with pytest.raises(CalibrationError, match='rest_length and zero_angle of motor_2.*'
                                               'known length'):
        calibrate(samples, CONFIGURED, 'rest_length,zero_angle[1]')
    with pytest.raises(CalibrationError, match='positions alone cannot tell them apart'):
        calibrate(samples, CONFIGURED, 'cable_rotation,base_to_tracker')
    # With the orientation, the rotation and the tracker are told apart (and 0 is found).
    result = calibrate(samples, CONFIGURED, 'cable_rotation,rest_length,base_to_tracker',
                       orientation_weight=0.2)
    rotation = result.values[0]
    assert abs(rotation) < 3 * result.standard_errors[0]


def test_refuses_a_trial_that_cannot_identify_the_parameters():
    with pytest.raises(CalibrationError, match='too short to identify 13 parameters'):
        calibrate(synthetic_samples(hold_angles()[:3]), CONFIGURED)
    # Bends in one plane only: enough equations but the tracker and the robot trade off.
    planar = hold_angles(arcs=(0.085,), bends=(0.0, 0.2, 0.4, 0.6, 0.8), planes=1)
    with pytest.raises(CalibrationError, match='cannot (identify the chosen|be identified)'):
        calibrate(synthetic_samples(planar), CONFIGURED)


# --- bags written here, through the CLI ---------------------------------------------------

def write_bag(path, angles, hold_time=0.6, ramp_time=0.3, shift=0.0, pose_hook=None,
              tracker=True, storage='mcap'):
    """motor_states at 100 Hz (ramps then holds) and tip_measured of the twin at 100 Hz."""
    store = jazzy_typestore()
    js = store.types['sensor_msgs/msg/JointState']
    ps = store.types['geometry_msgs/msg/PoseStamped']
    header, stamp = store.types['std_msgs/msg/Header'], store.types['builtin_interfaces/msg/Time']
    pose_t, point, quat = (store.types[f'geometry_msgs/msg/{n}']
                           for n in ('Pose', 'Point', 'Quaternion'))
    twin, noise = TrueRobot.from_params(TRUE), TrackerNoise(NOISE, 1e-3, 1)
    t0 = 1_700_000_000_000_000_000
    times, states = [], []
    current = np.zeros(3)
    t = 0.0
    for target in angles:
        for k in range(int(ramp_time * 100)):
            times.append(t)
            states.append(current + (target - current) * (k + 1) / int(ramp_time * 100))
            t += 0.01
        for _ in range(int(hold_time * 100)):
            times.append(t)
            states.append(target)
            t += 0.01
        current = target

    def hdr(seconds):
        ns = t0 + int(round(seconds * 1e9))
        return header(stamp=stamp(sec=ns // 10 ** 9, nanosec=ns % 10 ** 9), frame_id='')

    with BagWriter(path, storage) as bag:
        bag.add_topic('/motor_states', 'sensor_msgs/msg/JointState')
        if tracker:
            bag.add_topic('/tip_measured', 'geometry_msgs/msg/PoseStamped')
        for i, (t, a) in enumerate(zip(times, states)):
            msg = js(header=hdr(t), name=MOTORS, position=np.array(a, float),
                     velocity=np.zeros(0), effort=np.zeros(0))
            ns = t0 + int(round(t * 1e9))
            bag.write('/motor_states', ns, store.serialize_cdr(msg, js.__msgtype__))
            if not tracker:
                continue
            pose = noise.apply(twin.tip_from_motor_angles(a))
            xyz, q = pose[:3, 3], matrix_to_quaternion(pose[:3, :3])
            if pose_hook is not None:
                xyz, q = pose_hook(i, xyz, q)
            msg = ps(header=hdr(t + shift), pose=pose_t(position=point(*xyz),
                                                        orientation=quat(*q)))
            bag.write('/tip_measured', ns + 5_000_000 + int(shift * 1e9),
                      store.serialize_cdr(msg, ps.__msgtype__))
    return path


def run_cli(capsys, *args):
    status = main(['calibrate', *map(str, args)])
    out = capsys.readouterr()
    return status, out.out, out.err


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_cli_calibrates_a_bag_writes_a_params_file_and_plots(tmp_path, capsys, storage):
    angles = hold_angles(bends=(0.0, 0.35, 0.7), planes=5)
    bag = write_bag(tmp_path / 'bag', angles, storage=storage)
    out, plots = tmp_path / 'fitted.yaml', tmp_path / 'plots'
    status, stdout, err = run_cli(capsys, bag, '--params', DEFAULT_PARAMS, '--output', out,
                                  '--plot', plots)
    assert status == 0, err
    summary = json.loads(stdout)
    assert summary['residual_after']['rms_m'] < 1.5 * NOISE
    assert summary['notes'][0].startswith('holds: motor angles still')
    text = out.read_text()
    assert f'from the bag {bag}' in ' '.join(text.splitlines()[:2]).replace('# ', '')
    fitted = load_params(out, 'cdsm')
    assert fitted['robot.cable_offset'] == [summary['parameters'][0]['fitted']]
    assert {k: v for k, v in fitted.items() if k not in summary['params']} == \
        {k: v for k, v in CONFIGURED.items() if k not in summary['params']}
    TrialLimits.from_params(fitted)                     # the suite's libraries take it
    for name in ('calibration_residual_per_hold.png', 'calibration_tips.png'):
        assert (plots / name).stat().st_size > 10_000
    # cdsm report on the same bag: the measured-vs-model tip error per hold.
    report = make_report(bag, tmp_path / 'report', fitted)
    tracked = report.summary['tracker']
    assert tracked['topic'] == '/tip_measured'
    assert tracked['rms_m'] < 1.5 * NOISE * np.sqrt(3)
    assert len(tracked['holds']) == len(angles)
    assert all(h['rms_m'] < 1e-3 for h in tracked['holds'])


def poses_nan(i, xyz, q):
    return np.full(3, np.nan), q


def poses_still(i, xyz, q):
    return np.array([0.1, 0.0, 0.5]), np.array([0.0, 0.0, 0.0, 1.0])


@pytest.mark.parametrize('case, kwargs, message', [
    ('no tracker', {'tracker': False}, "has no tracker topic 'tip_measured'"),
    ('too short', {'count': 2}, 'too short to identify 13 parameters'),
    ('never moves', {'pose_hook': poses_still}, 'the tracked tip never moves'),
    ('NaN poses', {'pose_hook': poses_nan}, 'is NaN, infinite'),
    ('no overlap', {'shift': 1000.0}, 'do not overlap'),
])
def test_cli_bad_bags_get_a_message_and_no_file(tmp_path, capsys, case, kwargs, message):
    count = kwargs.pop('count', None)
    angles = hold_angles(bends=(0.0, 0.35), planes=4)[:count]
    bag = write_bag(tmp_path / 'bag', angles, **kwargs)
    out = tmp_path / 'fitted.yaml'
    status, stdout, err = run_cli(capsys, bag, '--output', out, '--plot', tmp_path / 'p')
    assert status == 2, case
    assert message in err, err
    assert not out.exists() and not (tmp_path / 'p').exists()
    assert stdout == ''


def test_read_samples_uses_the_holds_only(tmp_path):
    angles = hold_angles(bends=(0.0, 0.35), planes=4)
    bag = read_bag(write_bag(tmp_path / 'bag', angles, hold_time=0.6, ramp_time=0.3))
    samples = read_samples(bag, CONFIGURED)
    assert len(samples.windows) == len(angles)
    # Every sample is inside a hold, after the settling, at its hold's angles.
    assert np.allclose(samples.angles, angles[samples.hold], atol=1e-12)
    assert len(samples) <= len(angles) * 41       # 0.4 s of each hold, both ends in


def test_cli_defaults_are_the_library_s():
    from cdsm_ros.calibration import DEFAULT_FIT, GROUPS
    from cdsm_ros.cli import calibrate as cli
    assert cli.GROUPS == GROUPS and cli.DEFAULT_FIT == ','.join(DEFAULT_FIT)
