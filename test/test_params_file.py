"""Params files: the ROS 2 layout read without ROS, defaults in code equal config/cdsm.yaml."""

from conftest import DEFAULT_PARAMS
import pytest

from cdsm_ros.kinematics.model import ROBOT_DEFAULTS, RobotModel
from cdsm_ros.params.file import load_params, ParamsFileError


def test_default_yaml_equals_code_defaults():
    params = load_params(DEFAULT_PARAMS, 'kinematics_node')
    for name, value in ROBOT_DEFAULTS.items():
        assert params[name] == pytest.approx(value), name
    model = RobotModel.from_params(params)
    assert model.geometry.n_sections == 1
    assert model.cable_names == ['cable_1', 'cable_2', 'cable_3']


def test_node_specific_entries_override_wildcard(tmp_path):
    f = tmp_path / 'p.yaml'
    f.write_text('/**:\n  ros__parameters:\n    a: 1\n    b: {c: 2}\n'
                 'kinematics_node:\n  ros__parameters:\n    a: 5\n'
                 '/ns/other:\n  ros__parameters:\n    a: 7\n')
    assert load_params(f, 'kinematics_node') == {'a': 5, 'b.c': 2}
    assert load_params(f, '/ns/other') == {'a': 7, 'b.c': 2}
    assert load_params(f, 'workspace_node') == {'a': 1, 'b.c': 2}


@pytest.mark.parametrize('text, match', [
    ('- 1\n- 2\n', 'must map node names'),
    ('/**:\n  params: {}\n', "entry '/\\*\\*' has no ros__parameters"),
    ('/**:\n  ros__parameters: [1]\n', 'must be a mapping'),
    ('only_this:\n  ros__parameters: {a: 1}\n', "no entry for node 'cdsm'"),
    ('/**: {ros__parameters: {a: [1, 2}\n', r'line \d+ is not valid YAML'),
])
def test_bad_files_are_named(tmp_path, text, match):
    f = tmp_path / 'bad.yaml'
    f.write_text(text)
    with pytest.raises(ParamsFileError, match=match):
        load_params(f, 'cdsm')


def test_missing_file():
    with pytest.raises(ParamsFileError, match='cannot read params file /no/such.yaml'):
        load_params('/no/such.yaml')


def test_aliases_are_refused_with_file_and_line(tmp_path):
    f = tmp_path / 'alias.yaml'
    f.write_text('/**:\n  ros__parameters:\n    a: &x [1.0, 2.0]\n    b: *x\n')
    with pytest.raises(ParamsFileError, match=rf'^params file {f} line 4: YAML alias \*x is not '
                                              r'allowed \(params files and trial files have no '
                                              r'use for them: write the value out\)$'):
        load_params(f)


def test_alias_bomb_is_refused(tmp_path):
    lines = ['/**:', '  ros__parameters:', '    a0: &a0 [1.0]']
    for k in range(1, 10):
        lines.append(f'    a{k}: &a{k} [' + ', '.join([f'*a{k - 1}'] * 9) + ']')
    f = tmp_path / 'bomb.yaml'
    f.write_text('\n'.join(lines) + '\n')
    with pytest.raises(ParamsFileError, match=r'line 4: YAML alias \*a0 is not allowed'):
        load_params(f)


def test_an_anchor_without_alias_is_harmless(tmp_path):
    f = tmp_path / 'anchor.yaml'
    f.write_text('/**:\n  ros__parameters:\n    a: &x [1.0, 2.0]\n')
    assert load_params(f) == {'a': [1.0, 2.0]}
