"""Checks of the workspace parameters before any sampling (shared by the node and the CLI)."""

import numpy as np
import pytest

from cdsm_ros.cli import main
from cdsm_ros.kinematics.workspace import boundary_point_count, check_boundary_grid
from cdsm_ros.kinematics.workspace import sample_actuator_box
from cdsm_ros.workspace_box import cable_length_box, compute_from_params, prepare
from cdsm_ros.workspace_box import SAMPLES_MAX

TWO_SECTIONS = {'robot.section_count': 2, 'robot.cable_offset': [0.02, 0.02],
                'robot.cable_angles': [1.5708, 3.6652, 5.7596] * 2,
                'workspace.length_source': 'cable_ranges',
                'workspace.cable_length_min': [0.065] * 6,
                'workspace.cable_length_max': [0.105] * 6}


def test_the_defaults_prepare_the_motor_limit_box():
    s = prepare({})
    assert s.samples == 200_000 and s.boundary_grid == 9 and s.seed == 0
    np.testing.assert_allclose(s.lower, [0.065] * 3)
    np.testing.assert_allclose(s.upper, [0.105] * 3)
    assert s.source == 'actuation.angle_min/max through the spool mapping'


@pytest.mark.parametrize('params, reason', [
    ({'workspace.samples': SAMPLES_MAX + 1},
     f'workspace.samples = {SAMPLES_MAX + 1} is not allowed: an integer in 1..{SAMPLES_MAX}'),
    ({'workspace.samples': 2.5e5}, 'workspace.samples = 250000.0 is not allowed'),
    ({'workspace.seed': -1}, 'workspace.seed = -1 is not allowed: an integer >= 0'),
    ({'workspace.voxel_size': 0.0}, 'workspace.voxel_size = 0.0 m is not allowed'),
    ({'workspace.boundary_grid': 1}, 'workspace.boundary_grid = 1 is not allowed'),
    ({**TWO_SECTIONS, 'workspace.boundary_grid': 64},
     'workspace.boundary_grid = 64 is not allowed for 6 cables: it gives 11919241152 '
     'boundary points, more than 5000000'),          # 64^6 - 62^6
    ({'actuation.angle_max': [9.0, 2.0, 2.0]},
     'actuation.angle_min/max through the spool mapping give cable 1 lengths [-0.005, 0.105]'),
    ({'actuation.spool_radius': [0.01] * 2, 'actuation.winding_sign': [1.0] * 2,
      'actuation.rest_length': [0.085] * 2, 'actuation.zero_angle': [0.0] * 2,
      'actuation.angle_min': [-2.0] * 2, 'actuation.angle_max': [2.0] * 2},
     'describe 2 motor(s) but the robot has 3 cable(s)'),
    ({'workspace.length_source': 'cable_ranges', 'workspace.cable_length_min': [0.0] * 3},
     'workspace.cable_length_min[0] = 0.0 m is not allowed: a cable length must be finite and '
     '> 0'),
])
def test_refusals_name_the_parameter(params, reason):
    with pytest.raises(ValueError) as caught:
        prepare(params)
    assert reason in str(caught.value), str(caught.value)


def test_boundary_counts():
    assert boundary_point_count(3, 9) == 386 == len(sample_actuator_box(
        [1.0] * 3, [2.0] * 3, 1, 0, 9)) - 1
    assert boundary_point_count(3, 0) == 0 and boundary_point_count(7, 9) == 0
    assert check_boundary_grid(64, 3, limit=SAMPLES_MAX) == 64 ** 3 - 62 ** 3
    # A two-section robot's default grid is fine, and its spool lists need not match
    # when the lengths come from cable_ranges.
    assert prepare(TWO_SECTIONS).boundary_grid == 9
    lo, hi, source = cable_length_box(TWO_SECTIONS, 6)
    assert lo.shape == (6,) and source == 'workspace.cable_length_min/max'


def test_the_bound_holds_for_the_cli_too(capsys):
    assert main(['workspace', '--samples', str(SAMPLES_MAX + 1)]) == 2
    err = capsys.readouterr()[1]
    assert f'workspace.samples = {SAMPLES_MAX + 1} is not allowed' in err
    assert err.count('\n') == 1


def test_sampling_refuses_a_bad_grid_before_drawing():
    with pytest.raises(ValueError, match='boundary_grid = 1 is not allowed'):
        sample_actuator_box([1.0] * 3, [2.0] * 3, 10 ** 12, 0, 1)     # no 10^12 draws
    with pytest.raises(ValueError, match='workspace.boundary_grid = 1'):
        compute_from_params({'workspace.boundary_grid': 1})
