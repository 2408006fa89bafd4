"""CAN bus load budget (worst-case bit stuffing) and its refusal."""

import pytest

from cdsm_ros.actuation import ActuationConfig
from cdsm_ros.actuation.bus_load import (check_bus_load, estimate_load, frame_bits,
                                         motor_traffic, Traffic)
from cdsm_ros.actuation.errors import BusLoadError, ConfigError


def test_frame_bits_match_the_protocol_notes():
    assert frame_bits(8, worst_case=False) == 111
    assert frame_bits(8) == 135
    assert frame_bits(0) == 47 + (34 - 1) // 4
    assert frame_bits(4) == 47 + 32 + (34 + 32 - 1) // 4
    with pytest.raises(ConfigError):
        frame_bits(9)


@pytest.mark.parametrize('bitrate, worst, nominal', [
    (1_000_000, 7407, 9009), (500_000, 3703, 4504), (250_000, 1851, 2252)])
def test_frames_per_second_table(bitrate, worst, nominal):
    # can-protocols.md rounds 3703.7 up to 3,704: floor here (frames that fit).
    assert bitrate // frame_bits(8) == worst
    assert bitrate // frame_bits(8, worst_case=False) == nominal


def test_nine_motors_at_100_hz_is_about_a_quarter_of_1_mbit():
    load = estimate_load(motor_traffic(9, 100.0, 100.0, 10.0), 1_000_000)
    assert load.frames_per_second == 9 * 210
    assert load.fraction == pytest.approx(9 * 210 * 135 / 1e6)
    assert 0.25 < load.fraction < 0.27


def test_default_configuration_budget():
    load = ActuationConfig().bus_load()
    assert load.bits_per_second == 3 * (100 + 100 + 10) * 135
    assert load.fraction == pytest.approx(0.08505)


def test_refused_above_the_limit_with_numbers():
    with pytest.raises(BusLoadError, match=r'CAN bus load 135\.0% of 250000 bit/s .*'
                                           r'exceeds the safe limit of 50%'):
        check_bus_load(5, 200.0, 200.0, 100.0, 250_000)
    assert check_bus_load(5, 200.0, 200.0, 100.0, 1_000_000, max_fraction=0.34).fraction \
        == pytest.approx(0.3375)


def test_limit_is_inclusive():
    load = estimate_load([Traffic('x', 8, 1000.0)], 270_000)
    assert load.fraction == pytest.approx(0.5)
    check_bus_load(1, 1000.0, 0.0, 0.0, 270_000, max_fraction=0.5)


def test_config_refuses_and_the_error_is_a_value_error():
    cfg = ActuationConfig.from_params({'bitrate': 125000, 'control_rate': 500.0,
                                       'encoder_rate': 500.0})
    with pytest.raises(ValueError, match='exceeds the safe limit'):
        cfg.build()


@pytest.mark.parametrize('kwargs', [{'bitrate': 0}, {'max_fraction': 0.0},
                                    {'max_fraction': 1.5}])
def test_invalid_budget_arguments(kwargs):
    args = {'n_motors': 3, 'control_rate': 100.0, 'encoder_rate': 100.0,
            'heartbeat_rate': 10.0, 'bitrate': 1_000_000}
    args.update(kwargs)
    with pytest.raises(ConfigError):
        check_bus_load(**args)
