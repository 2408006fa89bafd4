"""``cdsm fk``: JSON layout, units, params files, and every refusal (exit 2, one line)."""

import json
import subprocess
import sys

from conftest import DEFAULT_PARAMS
import numpy as np
from numpy.testing import assert_allclose
import pytest

from cdsm_ros.cli import main


def run(capsys, *argv):
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def test_paper_row_in_mm(capsys):
    status, out, err = run(capsys, 'fk', '--units', 'mm', '90', '70', '85')
    assert status == 0 and err == ''
    doc = json.loads(out)
    assert set(doc) == {'units', 'sections', 'tip', 'backbone'}
    assert doc['units'] == 'mm'
    (section,) = doc['sections']
    assert set(section) == {'arc_length', 'curvature', 'bending_plane', 'bend_angle'}
    assert_allclose(section['arc_length'], 81.6667, atol=1e-4)
    assert_allclose(np.degrees(section['bend_angle']), 34.43, atol=0.005)
    assert_allclose(section['curvature'], section['bend_angle'] / section['arc_length'])
    assert_allclose(doc['tip']['position'], [-17.16, -16.51, 76.84], atol=0.005)
    q = np.array(doc['tip']['orientation'])
    assert_allclose(np.linalg.norm(q), 1.0) and q[3] > 0
    backbone = np.array(doc['backbone'])
    assert backbone.shape == (21, 3)
    assert_allclose(backbone[0], 0, atol=1e-15)
    assert_allclose(backbone[-1], doc['tip']['position'])


def test_metres_agree_with_millimetres(capsys):
    _, out_m, _ = run(capsys, 'fk', '0.09', '0.07', '0.085')
    _, out_mm, _ = run(capsys, 'fk', '--units', 'mm', '90', '70', '85')
    m, mm = json.loads(out_m), json.loads(out_mm)
    assert m['units'] == 'm'
    assert_allclose(np.array(m['tip']['position']) * 1e3, mm['tip']['position'], rtol=1e-12)
    assert_allclose(m['sections'][0]['curvature'] / 1e3, mm['sections'][0]['curvature'])
    assert_allclose(m['sections'][0]['bend_angle'], mm['sections'][0]['bend_angle'])


def test_two_sections_from_params_file(capsys, tmp_path):
    params = tmp_path / 'two.yaml'
    params.write_text(DEFAULT_PARAMS.read_text().replace(
        'section_count: 1', 'section_count: 2').replace(
        'cable_offset: [0.020]', 'cable_offset: [0.020, 0.015]').replace(
        'cable_angles: [1.5707963267948966, 3.6651914291880923, 5.759586531581287]',
        'cable_angles: [1.5708, 3.6652, 5.7596, 0.5236, 2.618, 4.7124]').replace(
        'cable_names: [cable_1, cable_2, cable_3]',
        'cable_names: [c1, c2, c3, c4, c5, c6]'))
    status, out, err = run(capsys, 'fk', '--params', str(params), '--units', 'mm',
                           '80', '85', '90', '165', '170', '160')
    assert status == 0, err
    doc = json.loads(out)
    assert len(doc['sections']) == 2
    assert len(doc['backbone']) == 1 + 2 * 20
    status, out, err = run(capsys, 'fk', '--params', str(params), '90', '70', '85')
    assert status == 2 and out == ''
    assert 'got 3 cable length(s), the robot has 6' in err


@pytest.mark.parametrize('argv, message', [
    (['fk', '0.09', 'abc', '0.085'], "cable length L2 = 'abc' is not a number"),
    (['fk', '0.09', '-0.07', '0.085'], 'cable length L2 = -0.07 m is not allowed'),
    (['fk', '0.09', 'nan', '0.085'], 'cable length L2 = nan m is not allowed'),
    (['fk', '0.09', '0.07'], 'got 2 cable length(s), the robot has 3'),
    (['fk', '--units', 'mm', '250', '25', '25'], 'geometrically impossible'),
    (['fk', '--params', '/nonexistent.yaml', '1', '2', '3'],
     'cannot read params file /nonexistent.yaml'),
])
def test_refusals_exit_2_with_one_line(capsys, argv, message):
    status, out, err = run(capsys, *argv)
    assert status == 2
    assert out == ''
    assert message in err
    assert err.count('\n') == 1 and err.startswith('cdsm fk: error: ')


def test_bad_params_file_content(capsys, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    robot:\n      cable_offset: [0.02, 0.03]\n')
    status, out, err = run(capsys, 'fk', '--params', str(bad), '90', '70', '85')
    assert status == 2 and out == ''
    assert 'robot.cable_offset has 2 value(s) [0.02, 0.03]' in err
    bad.write_text('/**:\n  ros__parameters: [unclosed\n')
    status, _, err = run(capsys, 'fk', '--params', str(bad), '90', '70', '85')
    assert status == 2 and 'is not valid YAML' in err


def test_help_explains_every_argument():
    out = subprocess.run([sys.executable, '-m', 'cdsm_ros.cli', 'fk', '--help'],
                         capture_output=True, text=True, check=True).stdout
    for word in ('--params', '--units', 'section-major', 'L'):
        assert word in out
    out = subprocess.run([sys.executable, '-m', 'cdsm_ros.cli', '--help'],
                         capture_output=True, text=True, check=True).stdout
    assert 'fk' in out


def test_usage_error_exits_2():
    proc = subprocess.run([sys.executable, '-m', 'cdsm_ros.cli', 'fk', '--units', 'km', '1'],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stdout == ''
    assert "invalid choice: 'km'" in proc.stderr


def test_millimetres_without_units_warn_and_still_compute(capsys):
    status, out, err = run(capsys, 'fk', '90', '70', '85')
    assert status == 0
    assert err == ("warning: cable lengths [90, 70, 85] m are 1000x the robot's range "
                   '[0.065, 0.105] m: did you mean --units mm?\n')
    assert_allclose(json.loads(out)['sections'][0]['arc_length'], 81.6667, atol=1e-4)
    status, out, err = run(capsys, 'fk', '--units', 'mm', '0.09', '0.07', '0.085')
    assert status == 0 and err.endswith('did you mean --units m?\n')
    assert "robot's range [65, 105] mm" in err


def test_unit_warning_follows_the_params_file(capsys, tmp_path):
    params = tmp_path / 'long.yaml'
    params.write_text(DEFAULT_PARAMS.read_text().replace(
        'rest_length: [0.085, 0.085, 0.085]', 'rest_length: [0.5, 0.5, 0.5]'))
    status, out, err = run(capsys, 'fk', '--params', str(params), '0.09', '0.07', '0.085')
    assert status == 0 and err == ''
    # Two sections, three motors: no range per cable, so relative to the cable offset d.
    two = tmp_path / 'two.yaml'
    two.write_text(DEFAULT_PARAMS.read_text().replace(
        'section_count: 1', 'section_count: 2').replace(
        'cable_offset: [0.020]', 'cable_offset: [0.020, 0.015]').replace(
        'cable_angles: [1.5707963267948966, 3.6651914291880923, 5.759586531581287]',
        'cable_angles: [1.5708, 3.6652, 5.7596, 0.5236, 2.618, 4.7124]').replace(
        'cable_names: [cable_1, cable_2, cable_3]',
        'cable_names: [c1, c2, c3, c4, c5, c6]'))
    status, out, err = run(capsys, 'fk', '--params', str(two), '80', '85', '90', '165', '170',
                           '160')
    # The model refuses lengths > 100 m (exit 2); the warning still names the mistake first.
    warning, error = err.splitlines()
    assert status == 2 and 'L4 = 165.0 m is not allowed' in error
    assert 'the cable offset d = 0.02 m' in warning
    assert warning.endswith('did you mean --units mm?')
