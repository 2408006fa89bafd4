"""Spool mapping: motor angles <-> cable lengths, limits and re-zeroing."""

from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
import numpy as np
from numpy.testing import assert_allclose
import pytest

from cdsm_ros.actuation.errors import ConfigError, LimitError
from cdsm_ros.actuation.spool import SpoolMapping


def mapping(**changes):
    values = {'radius': [0.010, 0.012, 0.008], 'winding_sign': [1, -1, 1],
              'rest_length': [0.085, 0.090, 0.080], 'zero_angle': [0.0, 0.5, -0.25],
              'angle_min': [-2.0, -1.5, -3.0], 'angle_max': [2.0, 2.5, 1.0],
              'names': ('m1', 'm2', 'm3')}
    values.update(changes)
    return SpoolMapping(**values)


def test_formula_by_hand():
    m = mapping()
    lengths = m.angles_to_lengths([1.0, 1.5, 0.75])
    # L = L0 - s r (theta - theta0)
    assert_allclose(lengths, [0.085 - 0.010 * 1.0, 0.090 + 0.012 * 1.0, 0.080 - 0.008 * 1.0])


def test_rest_length_at_zero_angle():
    m = mapping()
    assert_allclose(m.angles_to_lengths(m.zero_angle), m.rest_length)


def test_positive_angle_winds_the_cable():
    m = SpoolMapping.uniform(3, 0.01, 0.085, 2.0)
    assert np.all(m.angles_to_lengths([0.1, 0.1, 0.1]) < 0.085)


@settings(max_examples=50, deadline=None)
@given(hnp.arrays(float, st.tuples(st.integers(1, 4), st.just(3)),
                  elements=st.floats(-3.0, 3.0)))
def test_round_trip_vectorised(angles):
    m = mapping()
    lengths = m.angles_to_lengths(angles)
    assert lengths.shape == angles.shape
    assert_allclose(m.lengths_to_angles(lengths), angles, atol=1e-12)


def test_length_rates():
    m = mapping()
    assert_allclose(m.velocities_to_length_rates([1.0, 1.0, -2.0]),
                    [-0.010, 0.012, 0.016])
    assert str(m.velocities_to_length_rates([0.0, 0.0, 0.0])[0]) == '0.0'


def test_check_angles_names_motor_value_and_range():
    m = mapping()
    with pytest.raises(LimitError, match=r'm3 is 1\.5 rad, outside the allowed range '
                                         r'\[-3, 1\] rad'):
        m.check_angles([0.0, 0.0, 1.5])
    with pytest.raises(ValueError, match='m1'):
        m.check_angles([-2.1, 0.0, 0.0])
    assert_allclose(m.check_angles([2.0, -1.5, 1.0]), [2.0, -1.5, 1.0])  # inclusive


def test_check_angles_vectorised_reports_first_bad_motor():
    m = mapping()
    batch = np.zeros((4, 3))
    batch[2, 1] = 9.0
    with pytest.raises(LimitError, match='m2 is 9 rad'):
        m.check_angles(batch)


@pytest.mark.parametrize('bad', [float('nan'), float('inf'), -float('inf')])
def test_check_angles_non_finite(bad):
    with pytest.raises(LimitError, match=f'm2 is not finite: {bad!r} rad'):
        mapping().check_angles([0.0, bad, 0.0])


def test_check_angles_wrong_shape():
    with pytest.raises(LimitError, match=r'shape \(\.\.\., 3\)'):
        mapping().check_angles([0.0, 0.0])
    with pytest.raises(LimitError, match='shape'):
        mapping().check_angles(0.0)


def test_check_lengths_returns_angles_and_names_length():
    m = mapping()
    angles = np.array([0.5, 1.0, -1.0])
    assert_allclose(m.angles_for_lengths(m.angles_to_lengths(angles)), angles)
    with pytest.raises(LimitError, match=r'cable length 0\.2 m for m1 needs the motor angle '
                                         r'-11\.5 rad'):
        m.angles_for_lengths([0.2, 0.09, 0.08])


def test_rezeroed_makes_current_lengths_rest_lengths_and_keeps_the_limits():
    m = mapping()
    now = np.array([1.0, -0.5, 0.5])
    z = m.rezeroed(now)
    assert_allclose(z.angles_to_lengths(now), m.rest_length)
    assert_allclose(z.zero_angle, now)
    assert_allclose(z.angle_min, m.angle_min)
    assert_allclose(z.angle_max, m.angle_max)
    assert_allclose(z.length_min, m.length_min)
    assert_allclose(z.length_max, m.length_max)
    with pytest.raises(LimitError):
        m.rezeroed([0.0, float('nan'), 0.0])


def test_zeroing_six_times_near_the_limit_never_winds_past_it():
    # The attack of the safety issue: command near the limit, zero, repeat. It used to wind
    # a motor to about 12 rad against angle_max 2.0.
    m = SpoolMapping.uniform(3, 0.01, 0.085, 2.0)
    shortest, longest = m.length_range()
    angles = np.zeros(3)
    for _ in range(6):
        lo, hi = m.angle_range()
        angles = m.check_angles(hi)             # as far as allowed
        m = m.rezeroed(angles)
    assert np.all(angles <= 2.0 + 1e-12)
    with pytest.raises(LimitError, match='outside the allowed range'):
        m.check_angles([2.1, 0.0, 0.0])
    with pytest.raises(LimitError):
        m.angles_for_lengths([shortest[0] - 1e-4, 0.085, 0.085])


def test_a_zero_outside_the_limits_is_refused():
    m = SpoolMapping.uniform(3, 0.01, 0.085, 2.0)
    with pytest.raises(LimitError, match=r'motor_2 is at 2\.5 rad .* move it back inside'):
        m.rezeroed([0.0, 2.5, 0.0])       # an idle motor turned by hand past its limit


@settings(max_examples=100, deadline=None)
@given(st.lists(hnp.arrays(float, 3, elements=st.floats(0.0, 1.0)), min_size=1, max_size=8),
       hnp.arrays(float, 3, elements=st.floats(-10.0, 10.0)))
def test_no_sequence_of_zeros_moves_an_absolute_limit(fractions, command):
    m0 = mapping()
    m = m0
    for f in fractions:
        lo, hi = m.angle_range()
        m = m.rezeroed(lo + f * (hi - lo))
    try:
        theta = m.check_angles(command)
    except LimitError:
        return
    assert np.all(theta >= m0.angle_min - 1e-9) and np.all(theta <= m0.angle_max + 1e-9)
    lengths = m.angles_to_lengths(theta)
    assert np.all(lengths >= m0.length_min - 1e-12) and np.all(lengths <= m0.length_max + 1e-12)


@pytest.mark.parametrize('change, match', [
    ({'radius': [0.01, 0.0, 0.01]}, 'spool_radius must be > 0'),
    ({'winding_sign': [1, 0, 1]}, 'winding_sign must be'),
    ({'rest_length': [0.085, -0.1, 0.08]}, 'rest_length must be > 0'),
    ({'angle_min': [2.0, -1.5, -3.0]}, 'angle_min must be < angle_max'),
    ({'zero_angle': [0.0, 0.0]}, r'zero_angle: expected 3 values'),
    ({'radius': [0.01, float('nan'), 0.01]}, 'finite'),
    ({'names': ('a', 'b')}, 'names'),
    ({'radius': 0.01}, 'scalar'),
])
def test_invalid_geometry(change, match):
    with pytest.raises(ConfigError, match=match):
        mapping(**change)


def test_arrays_are_read_only():
    m = mapping()
    with pytest.raises(ValueError):
        m.radius[0] = 1.0


# --- refusal messages: why, without float noise ------------------------------------------------


def test_refusals_show_enough_digits_and_no_float_noise():
    m = SpoolMapping.uniform(3, 0.01, 0.085, 2.0)
    with pytest.raises(LimitError) as caught:
        m.check_angles([2.0000001, 0.0, 0.0])
    assert 'motor_1 is 2.0000001 rad, outside the allowed range [-2, 2] rad' in \
        str(caught.value)
    with pytest.raises(LimitError) as caught:
        m.angles_for_lengths([0.1 + 0.006, 0.085, 0.085])        # 0.10600000000000001
    assert str(caught.value) == ('cable length 0.106 m for motor_1 needs the motor angle -2.1 '
                                 'rad, outside [-2, 2] rad (lengths [0.065, 0.105] m)')
    with pytest.raises(LimitError) as caught:
        m.rezeroed([-2.000002, 0.0, 0.0])         # past the 1e-6 rad of encoder slack
    assert 'motor_1 is at -2.000002 rad' in str(caught.value)
    assert 'allowed [-2, 2] rad' in str(caught.value)


def test_a_zero_at_the_limit_allows_the_encoder_quantisation():
    m = SpoolMapping.uniform(3, 0.01, 0.085, 2.0)
    m.rezeroed([2.0 + 2e-7, -2.0 - 2e-7, 0.0])          # float32 turns of a drive at 2 rad
    with pytest.raises(LimitError, match='motor_1 is at 2.00001 rad'):
        m.rezeroed([2.00001, 0.0, 0.0])
