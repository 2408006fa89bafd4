"""``cdsm ik``: reached targets (the fk round trip), poses, misses (exit 3) and refusals."""

import json
import subprocess
import sys

from conftest import DEFAULT_PARAMS
import numpy as np
from numpy.testing import assert_allclose
import pytest

from cdsm_ros.actuation.config import ActuationConfig
from cdsm_ros.cli import main

KEYS = {'units', 'reachable', 'cable_lengths', 'motor_angles', 'sections', 'tip', 'residual',
        'iterations'}
SPOOL = ActuationConfig.from_params({}).spool


def run(capsys, *argv):
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def fk(capsys, units, lengths, *options):
    status, out, err = run(capsys, 'fk', *options, '--units', units, *map(repr, lengths))
    assert status == 0, err
    return json.loads(out)


def test_a_reached_target_round_trips_through_cdsm_fk(capsys):
    status, out, err = run(capsys, 'ik', '--units', 'mm', '20', '0', '80')
    assert status == 0 and err == ''
    doc = json.loads(out)
    assert set(doc) == KEYS
    assert doc['reachable'] is True and doc['units'] == 'mm'
    assert doc['residual']['orientation'] is None
    assert doc['residual']['position'] < 1e-3           # mm (the tolerance is 1e-6 m)
    back = fk(capsys, 'mm', doc['cable_lengths'])
    assert_allclose(back['tip']['position'], [20, 0, 80], atol=doc['residual']['position']
                    + 1e-9)
    # sections and tip are what cdsm fk prints for those lengths.
    assert doc['sections'] == back['sections'] and doc['tip'] == back['tip']
    lengths_m = np.array(doc['cable_lengths']) * 1e-3
    assert_allclose(SPOOL.angles_to_lengths(doc['motor_angles']), lengths_m, atol=1e-12)


def test_metres_and_millimetres_give_the_same_solution(capsys):
    _, out_m, _ = run(capsys, 'ik', '0.02', '0', '0.08')
    _, out_mm, _ = run(capsys, 'ik', '--units', 'mm', '20', '0', '80')
    m, mm = json.loads(out_m), json.loads(out_mm)
    assert_allclose(np.array(m['cable_lengths']) * 1e3, mm['cable_lengths'], rtol=1e-12)
    assert_allclose(m['motor_angles'], mm['motor_angles'], rtol=1e-12)


def test_a_pose_target_is_reached_with_its_orientation(capsys):
    shown = fk(capsys, 'mm', [80.0, 85.0, 90.0])
    quaternion = (np.array(shown['tip']['orientation']) * 3.0).tolist()   # normalised by ik
    status, out, err = run(capsys, 'ik', '--units', 'mm', *map(repr, shown['tip']['position']),
                           '--orientation', *map(repr, quaternion))
    assert status == 0, err
    doc = json.loads(out)
    assert doc['reachable'] and doc['residual']['orientation'] < 1e-6
    assert_allclose(doc['cable_lengths'], [80.0, 85.0, 90.0], atol=1e-3)
    back = fk(capsys, 'mm', doc['cable_lengths'])
    assert_allclose(back['tip']['orientation'], shown['tip']['orientation'], atol=1e-6)


def test_the_start_picks_the_solve_start_and_is_in_the_units(capsys, tmp_path):
    # A two-section robot is redundant for a position: the solution stays near the start.
    params = DEFAULT_PARAMS.read_text().replace(
        'section_count: 1', 'section_count: 2').replace(
        'cable_offset: [0.020]', 'cable_offset: [0.020, 0.015]').replace(
        'cable_angles: [1.5707963267948966, 3.6651914291880923, 5.759586531581287]',
        'cable_angles: [1.5708, 3.6652, 5.7596, 0.5236, 2.618, 4.7124]').replace(
        'cable_names: [cable_1, cable_2, cable_3]', 'cable_names: [c1, c2, c3, c4, c5, c6]')
    for old, new in (('node_ids: [1, 2, 3]', 'node_ids: [1, 2, 3, 4, 5, 6]'),
                     ('motor_names: [motor_1, motor_2, motor_3]',
                      'motor_names: [m1, m2, m3, m4, m5, m6]'),
                     ('[0.010, 0.010, 0.010]', '[0.010, 0.010, 0.010, 0.02, 0.02, 0.02]'),
                     ('winding_sign: [1.0, 1.0, 1.0]', 'winding_sign: [1.0, 1.0, 1.0, 1.0, 1.0, '
                                                       '1.0]'),
                     ('rest_length: [0.085, 0.085, 0.085]',
                      'rest_length: [0.085, 0.085, 0.085, 0.17, 0.17, 0.17]'),
                     ('zero_angle: [0.0, 0.0, 0.0]', 'zero_angle: [0.0, 0.0, 0.0, 0, 0, 0]'),
                     ('angle_min: [-2.0, -2.0, -2.0]', 'angle_min: [-2.0, -2.0, -2.0, -2, -2, '
                                                       '-2]'),
                     ('angle_max: [2.0, 2.0, 2.0]', 'angle_max: [2.0, 2.0, 2.0, 2, 2, 2]')):
        assert old in params
        params = params.replace(old, new)
    two = tmp_path / 'two.yaml'
    two.write_text(params)
    start = [84.0, 86.0, 85.0, 170.0, 165.0, 172.0]
    target = fk(capsys, 'mm', start, '--params', str(two))['tip']['position']
    target = (np.array(target) + [1.0, -1.0, 0.5]).tolist()
    for begin in (start, [80.0, 90.0, 85.0, 160.0, 175.0, 170.0]):
        status, out, err = run(capsys, 'ik', '--params', str(two), '--units', 'mm',
                               *map(repr, target), '--start', *map(repr, begin))
        assert status == 0, err
        doc = json.loads(out)
        assert len(doc['cable_lengths']) == 6 and len(doc['sections']) == 2
        assert np.abs(np.array(doc['cable_lengths']) - begin).max() < 8.0
    status, out, err = run(capsys, 'ik', '--params', str(two), '--units', 'mm', *map(repr, target),
                           '--start', *map(repr, start[:3]))
    assert status == 2 and out == '' and '--start takes 6 values (L1 L2 L3 L4 L5 L6), got 3' in err


def test_an_unreachable_target_exits_3_with_the_nearest_tip_and_the_limit(capsys):
    status, out, err = run(capsys, 'ik', '--units', 'mm', '200', '0', '50')
    assert status == 3 and err == ''
    doc = json.loads(out)
    assert set(doc) == KEYS | {'nearest', 'limit'}
    assert doc['reachable'] is False
    nearest = doc['nearest']
    assert nearest['tip'] == doc['tip'] and nearest['cable_lengths'] == doc['cable_lengths']
    gap = np.linalg.norm(np.array(nearest['tip']['position']) - [200, 0, 50])
    assert_allclose(nearest['distance'], gap, rtol=1e-9)
    assert_allclose(doc['residual']['position'], gap, rtol=1e-9)
    assert gap > 100.0
    assert 'at its upper bound' in doc['limit'] and 'motor_' in doc['limit'], doc['limit']
    # The nearest tip is a real one: cdsm fk of its lengths gives it back.
    assert_allclose(fk(capsys, 'mm', nearest['cable_lengths'])['tip']['position'],
                    nearest['tip']['position'], atol=1e-9)
    lo, hi = SPOOL.length_range()
    lengths = np.array(doc['cable_lengths']) * 1e-3
    assert np.all((lengths >= lo - 1e-12) & (lengths <= hi + 1e-12))


@pytest.mark.parametrize('argv, message', [
    (['ik', '0.02', 'nan', '0.08'], "target Y = 'nan' is not allowed: it must be finite"),
    (['ik', '0.02', 'abc', '0.08'], "target Y = 'abc' is not a number"),
    (['ik', '0.02', '0.08'], 'target takes 3 values (X Y Z), got 2: 0.02 0.08'),
    (['ik', '0.02', '0', '0.08', '1'], 'target takes 3 values (X Y Z), got 4'),
    (['ik', '0.02', '0', '0.08', '--orientation', '0', '0', '1'],
     '--orientation takes 4 values (QX QY QZ QW), got 3'),
    (['ik', '0.02', '0', '0.08', '--orientation', '0', '0', '0', '0'],
     '--orientation [0.0, 0.0, 0.0, 0.0] is not allowed: a quaternion (x, y, z, w) of zero '
     'norm'),
    (['ik', '0.02', '0', '0.08', '--orientation', '0', 'inf', '0', '1'],
     "--orientation QY = 'inf' is not allowed: it must be finite"),
    (['ik', '0.02', '0', '0.08', '--start', '0.08', '0.09'],
     '--start takes 3 values (L1 L2 L3), got 2'),
    (['ik', '0.02', '0', '0.08', '--start', '0.08', 'NaN', '0.09'],
     "--start L2 = 'NaN' is not allowed: it must be finite"),
    (['ik', '20', '0', '80', '--start', '80', '85', '90'],
     '--start L1 = 80 m is not allowed: the cable length range of motor_1 is [0.065, 0.105] m'),
    (['ik', '--units', 'km', '0.02', '0', '0.08'],
     "--units 'km' is not allowed: one of ['m', 'mm']"),
    (['ik', '--params', '/nonexistent.yaml', '0.02', '0', '0.08'],
     'cannot read params file /nonexistent.yaml'),
])
def test_refusals_exit_2_with_one_line_and_nothing_on_stdout(capsys, argv, message):
    status, out, err = run(capsys, *argv)
    assert status == 2
    assert out == ''
    assert message in err
    assert err.count('\n') == 1 and err.startswith('cdsm ik: error: ')


def test_the_command_line_exits_3_and_2():
    cdsm = [sys.executable, '-m', 'cdsm_ros.cli', 'ik']
    miss = subprocess.run(cdsm + ['0.2', '0', '0.05'], capture_output=True, text=True)
    assert miss.returncode == 3 and json.loads(miss.stdout)['reachable'] is False
    bad = subprocess.run(cdsm + ['0.2', '0'], capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stdout == '' and bad.stderr.count('\n') == 1
    out = subprocess.run(cdsm + ['--help'], capture_output=True, text=True, check=True).stdout
    for word in ('--params', '--units', '--orientation', '--start', 'X Y Z', 'Exit 0'):
        assert word in out
