"""The unit check of cable lengths: plausible lengths pass, mm given as m are named."""

import subprocess
import sys

import numpy as np
import pytest

from cdsm_ros.kinematics.length_scale import BEND_MAX, check_length_scale, range_for

RANGE = (np.full(3, 0.065), np.full(3, 0.105))
CLI = lambda u: f'--units {u}'      # noqa: E731


@pytest.mark.parametrize('lengths, unit', [
    ([0.09, 0.07, 0.085], 'm'), ([90, 70, 85], 'mm'), ([0.007, 1.0, 0.08], 'm')])
def test_plausible_lengths_pass(lengths, unit):
    assert check_length_scale(lengths, [0.02], RANGE, unit=unit) is None
    assert check_length_scale(lengths, [0.02], bend_angle=[0.6], unit=unit) is None


def test_millimetres_as_metres_against_the_range():
    mistake = check_length_scale([90, 70, 85], [0.02], RANGE)
    assert mistake.message(CLI) == ("cable lengths [90, 70, 85] m are 1000x the robot's range "
                                    '[0.065, 0.105] m: did you mean --units mm?')
    assert mistake.suggested == 'mm' and mistake.cause == 'm->mm:range'


def test_metres_as_millimetres_against_the_range():
    mistake = check_length_scale([0.09, 0.07, 0.085], [0.02], RANGE, unit='mm')
    assert mistake.message(CLI) == ('cable lengths [0.09, 0.07, 0.085] mm are 1/1000 the '
                                    "robot's range [65, 105] mm: did you mean --units m?")


def test_without_a_range_the_cable_offset_and_bend_angle_decide():
    mistake = check_length_scale([90, 70, 85], [0.02], bend_angle=[600.0])
    text = mistake.message()
    assert 'the cable offset d = 0.02 m' in text and 'bend angle of 600 rad' in text
    assert text.endswith('did you mean lengths in mm?')
    # Lengths within 100 d, but a bend of many turns: still named.
    mistake = check_length_scale([1.0, 0.5, 0.8], [0.02], bend_angle=[3 * BEND_MAX])
    assert mistake is not None and 'bend angle' in mistake.text
    assert check_length_scale([1.0, 0.5, 0.8], [0.02]) is None


def test_no_unit_fits_says_so():
    mistake = check_length_scale([5, 5, 5], [0.02], RANGE)
    assert mistake.suggested is None
    assert mistake.message(CLI).endswith('check the unit and the robot parameters')


def test_refused_values_are_left_to_the_model():
    assert check_length_scale([90, float('nan'), 85], [0.02], RANGE) is None
    assert check_length_scale([90, -70, 85], [0.02], RANGE) is None


def test_range_for_needs_one_value_per_cable():
    assert range_for([1, 2, 3, 4, 5, 6], RANGE) is None
    assert range_for([1, 2, 3], None) is None
    lo, hi = range_for([1, 2, 3], RANGE)
    assert lo.shape == (3,) and hi.shape == (3,)


def test_the_kinematics_package_imports_no_actuation_and_no_rclpy():
    code = ('import sys, cdsm_ros.kinematics.length_scale; '
            "print(any(m.startswith(('cdsm_ros.actuation', 'rclpy')) for m in sys.modules))")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == 'False'
