"""Numbers in params and trial files: `cdsm` reads them as rcl's params-file parser does."""

import json
import math
import os
from pathlib import Path
import subprocess
import sys

import numpy as np
from numpy.testing import assert_allclose
import pytest

from cdsm_ros.params.file import load_params
from cdsm_ros.params.yaml import read_yaml
from cdsm_ros.trials import load_trial

ROOT = Path(__file__).resolve().parents[1]

#: Spelling -> what both rcl and `cdsm` make of it (a float, an int or the string itself).
AGREE = {
    '1e2': 100.0, '5e-1': 0.5, '1E3': 1000.0, '.5': 0.5, '-2.5e+3': -2500.0, '1.5e3': 1500.0,
    '1.5e-1': 0.15, '1.': 1.0, '+.5': 0.5, '-1e2': -100.0, '1.0e2': 100.0, '010.5': 10.5,
    '100': 100, '-5': -5, '+5': 5, '0': 0, '0x10': 16, '010': 8, '-010': -8,
    '.inf': math.inf, '-.inf': -math.inf,
    '1_000': '1_000', '1:30': '1:30', '0b101': '0b101', '0o17': '0o17', '1e2x': '1e2x',
    '1e': '1e', '1_000.5': '1_000.5',
}
#: Spellings rcl reads as numbers that `cdsm` keeps as strings (refused, never misread).
CDSM_STRICTER = ('inf', '0X1A', '09', '0x1p3')

PROBE = '''
import json, math, sys
import rclpy
from rclpy.node import Node
rclpy.init(args=['--ros-args', '--params-file', sys.argv[1]])
node = Node('probe', automatically_declare_parameters_from_overrides=True)
out = {}
for name, value in node.get_parameters_by_prefix('').items():
    v = value.value
    if isinstance(v, float) and not math.isfinite(v):
        v = {'type': 'float', 'repr': repr(v)}
    elif not isinstance(v, (str, bool, int, float)):
        v = list(v)
    out[name] = v
print(json.dumps(out))
node.destroy_node()
rclpy.shutdown()
'''


def _key(i: int) -> str:
    return f'p{i}'


def _params_file(tmp_path: Path, spellings) -> Path:
    path = tmp_path / 'numbers.yaml'
    lines = ['/**:', '  ros__parameters:']
    lines += [f'    {_key(i)}: {s}' for i, s in enumerate(spellings)]
    lines.append('    vector: [1e-1, 5e-1, .5]')
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return path


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    return type(a) is type(b) and a == b


def _rcl_values(path: Path) -> dict:
    env = dict(os.environ, AMENT_PREFIX_PATH=str(ROOT / '.venv'),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    done = subprocess.run([sys.executable, '-c', PROBE, str(path)], capture_output=True,
                          text=True, timeout=60, env=env, check=True)
    values = json.loads(done.stdout.strip().splitlines()[-1])
    for name, v in values.items():
        if isinstance(v, dict):
            values[name] = float(v['repr'])
    return values


def test_cdsm_reads_numbers_as_rcl_does(tmp_path):
    spellings = list(AGREE) + list(CDSM_STRICTER)
    path = _params_file(tmp_path, spellings)
    rcl = _rcl_values(path)
    cdsm = load_params(path)
    for i, spelling in enumerate(spellings):
        key = _key(i)
        if spelling in CDSM_STRICTER:
            assert isinstance(rcl[key], (int, float)), (spelling, rcl[key])
            assert cdsm[key] == spelling, (spelling, cdsm[key])
            continue
        expected = AGREE[spelling]
        assert _same(rcl[key], expected), ('rcl', spelling, rcl[key])
        assert _same(cdsm[key], expected), ('cdsm', spelling, cdsm[key])
    assert rcl['vector'] == cdsm['vector'] == [0.1, 0.5, 0.5]


@pytest.mark.parametrize('spelling, value', [(s, v) for s, v in AGREE.items()])
def test_read_yaml_numbers(tmp_path, spelling, value):
    path = tmp_path / 'f.yaml'
    path.write_text(f'x: {spelling}\ny: [{spelling}]\n', encoding='utf-8')
    data = read_yaml(path, 'test file', ValueError)
    assert _same(data['x'], value) and _same(data['y'][0], value)


def test_nan_and_quoted_and_bools(tmp_path):
    path = tmp_path / 'f.yaml'
    path.write_text("a: .nan\nb: '1e2'\nc: true\nd: on\ne: ~\n", encoding='utf-8')
    data = read_yaml(path, 'test file', ValueError)
    assert math.isnan(data['a'])
    assert data['b'] == '1e2' and data['c'] is True and data['d'] is True and data['e'] is None


def test_pyyaml_itself_is_unchanged():
    import yaml
    assert yaml.safe_load('a: 5e-1')['a'] == '5e-1'      # only our loader reads rcl's way
    assert yaml.safe_load('a: 1_000')['a'] == 1000


def test_trial_file_accepts_exponents_without_a_dot(tmp_path):
    path = tmp_path / 'exp.yaml'
    path.write_text('ramp_time: 5e-1\nhold_time: 1e0\nsteps:\n'
                    '  - motor_angles: [1e-1, -2E-1, 0]\n'
                    '  - cable_lengths: [8.5e-2, 8.5e-2, 8.5e-2]\n'
                    '    ramp_time: 2.5e+0\n', encoding='utf-8')
    trial = load_trial(path)
    assert [s.ramp_time for s in trial.steps] == [0.5, 2.5]
    assert [s.hold_time for s in trial.steps] == [1.0, 1.0]
    assert_allclose(trial.steps[0].angles, [0.1, -0.2, 0.0])
    assert_allclose(trial.steps[1].lengths, np.full(3, 0.085))


def test_params_file_exponents_reach_the_robot(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    actuation:\n      control_rate: 1e2\n'
                    '      feedback_timeout: 5e-1\n', encoding='utf-8')
    params = load_params(path)
    assert params['actuation.control_rate'] == 100.0
    assert params['actuation.feedback_timeout'] == 0.5
