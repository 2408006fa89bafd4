"""Every accepted input is a sane input: bounds on geometry, lengths, sampling and files.

Magnitude bounds on the cable geometry, the cable lengths and the backbone sampling; the
files the `cdsm` command reads (no alias bombs) and recoveries that find nothing (not silent).
"""

import json
import math
import re

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
from numpy.testing import assert_allclose
import pytest
from rclpy.parameter import Parameter
from ros_harness import overrides

from cdsm_ros.cli import main
from cdsm_ros.kinematics.cables import CABLE_ANGLE_MAX, CABLE_LENGTH_MAX, CABLE_OFFSET_MAX
from cdsm_ros.kinematics.cables import CABLE_OFFSET_MIN, CableGeometry
from cdsm_ros.kinematics.cables import configuration_from_lengths, geometry_from_params
from cdsm_ros.kinematics.model import BACKBONE_SAMPLES_MAX, RobotModel
from cdsm_ros.params import ROBOT
from cdsm_ros.recording import BagWriter, make_qos
from cdsm_ros.ros.kinematics_node import KinematicsNode

PAPER_ANGLES = [math.pi / 2, 7 * math.pi / 6, 11 * math.pi / 6]


def alias_bomb(levels: int = 9, width: int = 9) -> str:
    """Return a billion-laughs YAML text: ``width ** levels`` leaves from about 1.4 kB."""
    lines = ['a0: &a0 ["lol"]']
    for k in range(1, levels + 1):
        lines.append(f'a{k}: &a{k} [' + ', '.join([f'*a{k - 1}'] * width) + ']')
    return '\n'.join(lines)


# --- geometry ------------------------------------------------------------------------------

def test_the_bounds_are_physical():
    assert (CABLE_OFFSET_MIN, CABLE_OFFSET_MAX) == (1e-4, 1.0)
    assert CABLE_ANGLE_MAX == 4 * math.pi
    assert CABLE_LENGTH_MAX == 100.0


@pytest.mark.parametrize('d', [1e-300, 5e-5, 1.5, 1e308])
def test_cable_offset_outside_its_range_is_refused(d):
    # 1e-300 m gave a tip at the origin and 1e308 m a wrong arc length.
    with pytest.raises(ValueError, match=rf'cable_offset\[0\] = {re.escape(repr(d))} m is not '
                                         r'allowed: it must be in \[0.0001, 1\] m'):
        geometry_from_params(1, [d], PAPER_ANGLES)


@pytest.mark.parametrize('d', [1e-4, 1.0])
def test_cable_offset_range_ends_give_the_straight_tip(d):
    model = RobotModel(geometry_from_params(1, [d], PAPER_ANGLES), ['a', 'b', 'c'])
    tip = model.forward([0.1, 0.1, 0.1], backbone=False).tip
    assert_allclose(tip[:3, 3], [0, 0, 0.1], atol=1e-12)


@pytest.mark.parametrize('beta', [1e300, -1e300, 4 * math.pi + 1e-9, -13.0, 100.0])
def test_cable_angle_outside_its_range_is_refused(beta):
    # 1e300 rad was accepted, and then every valid cable-length input was refused.
    with pytest.raises(ValueError, match=rf'cable_angles\[1\] = {re.escape(repr(beta))} rad '
                                         r'\(section 1, cable 2\) is not allowed: .*'
                                         r'\[-12.5664, 12.5664\] rad'):
        geometry_from_params(1, [0.02], [0.0, beta, 3.0])


@pytest.mark.parametrize('angles', [[-4 * math.pi, 2.0, 4.0], [1.0, 3.0, 4 * math.pi]])
def test_cable_angle_range_ends_are_accepted(angles):
    g = geometry_from_params(1, [0.02], angles)
    assert_allclose(g.cable_angles[0], angles)


@pytest.mark.parametrize('sections', [1, 3, 12, 64])
def test_uniform_geometry_keeps_its_angles_in_range(sections):
    g = CableGeometry.uniform(sections)
    assert np.all(np.abs(g.cable_angles) <= CABLE_ANGLE_MAX)
    twisted = np.add.outer(np.arange(sections) * np.pi / 3, PAPER_ANGLES)
    assert_allclose(np.exp(1j * g.cable_angles), np.exp(1j * twisted), atol=1e-12)


angle = st.one_of(st.floats(-13.0, 13.0), st.floats(allow_nan=True, allow_infinity=True))
offset = st.one_of(st.floats(0.0, 1.2), st.floats(allow_nan=True, allow_infinity=True))


@settings(max_examples=300, deadline=None)
@given(offset, angle, angle, angle)
def test_accepted_geometry_gives_the_straight_tip_for_equal_cables(d, b1, b2, b3):
    # The property the tester broke: a geometry the model accepts is a usable one.
    try:
        model = RobotModel(geometry_from_params(1, [d], [b1, b2, b3]), ['a', 'b', 'c'])
    except ValueError:
        return
    result = model.forward([0.1, 0.1, 0.1], backbone=False)
    assert_allclose(result.config.arc_length, [0.1], rtol=1e-9)
    assert_allclose(result.tip[:3, 3], [0, 0, 0.1], atol=1e-6)


# --- cable lengths -------------------------------------------------------------------------

@pytest.mark.parametrize('lengths, shown', [
    ([1e300, 0.085, 0.085], 'L1 = 1e+300 m'),
    ([100.0, 100.5, 100.0], 'L2 = 100.5 m'),
])
def test_cable_lengths_above_the_maximum_are_refused(lengths, shown):
    with pytest.raises(ValueError, match=rf'cable length {re.escape(shown)} is not allowed: '
                                         r'cable lengths must be finite and > 0 and <= 100 m'):
        configuration_from_lengths(lengths, CableGeometry.paper())


def test_cable_length_maximum_is_accepted():
    config = configuration_from_lengths([100.0, 100.0, 100.0], CableGeometry.paper())
    assert_allclose(config.arc_length, [100.0])


def test_batched_refusal_names_the_sample():
    q = np.full((4, 3), 0.085)
    q[2, 1] = 1e6
    with pytest.raises(ValueError, match=r'cable length L2 = 1000000.0 m \(sample \(2,\)\)'):
        configuration_from_lengths(q, CableGeometry.paper())


length = st.one_of(st.floats(0.06, 0.11), st.floats(allow_nan=True, allow_infinity=True))


@settings(max_examples=300, deadline=None)
@given(length, length, length)
def test_accepted_lengths_give_a_finite_pose(l1, l2, l3):
    model = RobotModel(CableGeometry.paper(), ['a', 'b', 'c'])
    try:
        result = model.forward([l1, l2, l3])
    except ValueError:
        return
    assert np.all(np.isfinite(result.tip)) and np.all(np.isfinite(result.backbone))


# --- backbone sampling ---------------------------------------------------------------------

@pytest.mark.parametrize('samples', [BACKBONE_SAMPLES_MAX + 1, 10000])
def test_too_many_backbone_samples_are_refused(samples):
    with pytest.raises(ValueError, match=rf'robot.backbone_samples = {samples} is not allowed: '
                                         rf'it must be an integer in \[1, '
                                         rf'{BACKBONE_SAMPLES_MAX}\]'):
        RobotModel.from_params({'robot.backbone_samples': samples})


@pytest.mark.parametrize('samples', [20.5, 0, -3, 'abc', None, True, float('nan')])
def test_backbone_samples_that_are_not_a_count_are_refused(samples):
    with pytest.raises(ValueError, match=rf'robot.backbone_samples = {re.escape(repr(samples))} '
                                         r'is not allowed: it must be an integer in \[1, '):
        RobotModel.from_params({'robot.backbone_samples': samples})


def test_backbone_samples_maximum_is_accepted():
    model = RobotModel.from_params({'robot.backbone_samples': BACKBONE_SAMPLES_MAX})
    assert model.forward([0.09, 0.07, 0.085]).backbone.shape == (1 + BACKBONE_SAMPLES_MAX, 4, 4)


def test_ros_descriptors_carry_the_library_bounds():
    def bounds(name):
        return ROBOT[name].minimum, ROBOT[name].maximum
    assert bounds('robot.cable_offset') == (CABLE_OFFSET_MIN, CABLE_OFFSET_MAX)
    assert bounds('robot.cable_angles') == (-CABLE_ANGLE_MAX, CABLE_ANGLE_MAX)
    assert bounds('robot.backbone_samples') == (1, BACKBONE_SAMPLES_MAX)


def test_kinematics_node_refuses_out_of_range_geometry_and_sampling(ros):
    node = ros.add(KinematicsNode(context=ros.context))
    described = node.describe_parameters(['robot.cable_offset', 'robot.backbone_samples'])
    assert described[0].additional_constraints == 'each element in [0.0001, 1.0]'
    assert described[1].integer_range[0].to_value == BACKBONE_SAMPLES_MAX
    bad = node.set_parameters([Parameter('robot.backbone_samples', value=10000)])[0]
    assert not bad.successful
    bad = node.set_parameters([Parameter('robot.cable_offset', value=[1e-300])])[0]
    assert not bad.successful and 'cable_offset[0] = 1e-300 m is not allowed' in bad.reason
    bad = node.set_parameters([Parameter('robot.cable_angles', value=[1e300, 2.0, 4.0])])[0]
    assert not bad.successful and 'cable_angles[0] = 1e+300 rad' in bad.reason
    assert node.model.geometry.cable_offset.tolist() == [0.020]
    with pytest.raises(ValueError, match=r'cable_offset\[0\] = 2.0 m is not allowed'):
        KinematicsNode(context=ros.context, parameter_overrides=overrides(
            {'robot.cable_offset': [2.0]}))


# --- files the cdsm command reads ----------------------------------------------------------

def test_trial_check_refuses_an_alias_bomb(capsys, tmp_path):
    bomb = tmp_path / 'bomb.yaml'
    bomb.write_text('description:\n  ' + alias_bomb().replace('\n', '\n  ')
                    + '\nsteps:\n  - motor_angles: [0, 0, 0]\n')
    assert len(bomb.read_bytes()) < 1500
    status = main(['trial', str(bomb), '--check'])
    out, err = capsys.readouterr()
    assert status == 2 and out == ''
    assert re.fullmatch(rf'cdsm trial: error: trial file {re.escape(str(bomb))} line 3: YAML '
                        r'alias \*a0 is not allowed .*\n', err)


def _truncated_bag(tmp_path):
    """Make a bag directory whose storage file is cut inside its first chunk."""
    bag = BagWriter(tmp_path / 'live', 'mcap').open()
    bag.add_topic('/cable_lengths', 'std_msgs/msg/String', [make_qos()])
    for i in range(10):
        bag.write('/cable_lengths', (i + 1) * 10**9, b'\x00\x01\x00\x00' + b'\x05\x00\x00\x00'
                  + b'hello\x00')
    bag.flush()
    data = bag.storage_file.read_bytes()
    bag.close()
    crashed = tmp_path / 'crashed'
    crashed.mkdir()
    (crashed / 'crashed_0.mcap').write_bytes(data[:len(data) // 2])      # inside the chunk
    return crashed


def test_recover_that_finds_nothing_warns_and_fails(capsys, tmp_path):
    crashed = _truncated_bag(tmp_path)
    status = main(['record', '--recover', str(crashed)])
    out, err = capsys.readouterr()
    assert status == 1
    assert json.loads(out)['messages'] == 0
    assert f'cdsm record: warning: no complete message found in {crashed}' in err


def test_recover_help_says_it_fails_when_nothing_is_found(capsys):
    with pytest.raises(SystemExit):
        main(['record', '--help'])
    help_text = ' '.join(capsys.readouterr().out.split())
    assert 'exits with status 1 when no message could be recovered' in help_text
