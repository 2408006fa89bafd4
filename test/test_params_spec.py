"""The parameter specs are the one truth: nodes, library, params files and README agree.

Each node is started in a fresh context and every parameter it declares must be an entry of
the tables :data:`cdsm_ros.params.NODES` names for it, declared with that entry's type,
description (with unit) and range; config/cdsm.yaml holds the defaults; the README's tables
are the rendered specs.
"""

from dataclasses import fields
from pathlib import Path
import re
import subprocess
import sys
import uuid

from conftest import DEFAULT_PARAMS, REPO
import pytest
from rcl_interfaces.msg import ParameterType
from ros_harness import overrides

from cdsm_ros.actuation.config import ActuationConfig, DEFAULTS
from cdsm_ros.actuation.errors import ConfigError
from cdsm_ros.params import ACTUATION, FRAMES, NODES, Param, ROBOT, Spec, SPECS, WORKSPACE
from cdsm_ros.params.__main__ import main as params_main
from cdsm_ros.params.docs import markdown, tables_in, with_tables
from cdsm_ros.params.file import load_params
from cdsm_ros.params.nodes import node_param
from cdsm_ros.ros.actuator_node import ActuatorNode
from cdsm_ros.ros.kinematics_node import KinematicsNode
from cdsm_ros.ros.motor_sim_node import MotorSimNode
from cdsm_ros.ros.recorder import Recorder
from cdsm_ros.ros.tip_controller import TipController
from cdsm_ros.ros.tracker_sim_node import TrackerSimNode
from cdsm_ros.ros.trial_runner import TrialRunner
from cdsm_ros.ros.workspace_node import WorkspaceNode

README = REPO / 'README.md'
#: Parameters rclpy declares on every node itself.
RCLPY_OWN = {'use_sim_time', 'start_type_description_service'}
#: The ROS type of each spec type.
ROS_TYPES = {
    'bool': ParameterType.PARAMETER_BOOL, 'int': ParameterType.PARAMETER_INTEGER,
    'float': ParameterType.PARAMETER_DOUBLE, 'str': ParameterType.PARAMETER_STRING,
    'bool[]': ParameterType.PARAMETER_BOOL_ARRAY,
    'int[]': ParameterType.PARAMETER_INTEGER_ARRAY,
    'float[]': ParameterType.PARAMETER_DOUBLE_ARRAY,
    'str[]': ParameterType.PARAMETER_STRING_ARRAY,
}


def _channel():
    return {'actuation.channel': f'spec_{uuid.uuid4().hex}'}


#: How to start each node executable's node alone (context -> node), with what it needs.
STARTS = {
    'actuator_node': lambda ros, tmp: ActuatorNode(
        context=ros.context, parameter_overrides=overrides(_channel())),
    'motor_sim_node': lambda ros, tmp: MotorSimNode(
        context=ros.context, parameter_overrides=overrides(_channel())),
    'kinematics_node': lambda ros, tmp: KinematicsNode(context=ros.context),
    'workspace_node': lambda ros, tmp: WorkspaceNode(
        context=ros.context,
        parameter_overrides=overrides({'workspace.compute_on_start': False})),
    'trial_runner': lambda ros, tmp: TrialRunner(
        context=ros.context, parameter_overrides=overrides(
            {'trial_file': str(REPO / 'config' / 'trials' / 'circle.yaml')})),
    'recorder': lambda ros, tmp: Recorder(str(tmp / 'bag'), context=ros.context),
    'tip_controller': lambda ros, tmp: TipController(context=ros.context),
    'tracker_sim_node': lambda ros, tmp: TrackerSimNode(context=ros.context),
}


def test_every_node_executable_has_its_tables():
    assert set(STARTS) == set(NODES)
    for node, specs in NODES.items():
        names = [n for spec in specs for n in spec]
        assert len(names) == len(set(names)), f'{node}: a name in two of its tables'
    assert {s for specs in NODES.values() for s in specs} == set(SPECS)


@pytest.mark.parametrize('node_name', sorted(STARTS))
def test_every_declared_parameter_is_its_spec_entry(ros, tmp_path, node_name):
    node = ros.add(STARTS[node_name](ros, tmp_path))
    names = set(node.list_parameters([], 0).names) - RCLPY_OWN
    used = set()
    for name in sorted(names):
        param = node_param(node_name, name)        # KeyError: declared but in no table
        used |= {spec.name for spec in NODES[node_name] if name in spec}
        described = node.describe_parameter(name)
        assert described.type == ROS_TYPES[param.type], name
        assert described.description == param.text, name
        if param.has_range and not param.is_array:
            ranges = list(described.integer_range) + list(described.floating_point_range)
            assert [(r.from_value, r.to_value) for r in ranges] == \
                [(param.minimum, param.maximum)], name
        elif param.has_range:
            assert described.additional_constraints == \
                f'each element in [{param.minimum}, {param.maximum}]', name
    assert used == {spec.name for spec in NODES[node_name]}, 'a table declares nothing'


def test_the_default_params_file_holds_the_spec_defaults():
    """config/cdsm.yaml is the suite's defaults: every value is its table's default."""
    params = load_params(DEFAULT_PARAMS, 'cdsm')
    suite = (ROBOT, FRAMES, ACTUATION, WORKSPACE)
    known = {name: spec[name] for spec in suite for name in spec}
    assert set(params) <= set(known), set(params) - set(known)
    for name, value in params.items():
        param = known[name]
        # The file writes 7 pi / 6 with one more digit than repr: equal to an ulp.
        want = pytest.approx(param.value) if param.element_type is float else param.value
        assert value == want, name
        values = value if param.is_array else [value]
        assert all(type(v) is param.element_type for v in values), name   # 100 is no 100.0
    # Every entry is written out, but frame_prefix (its '' default is an example comment).
    assert set(known) - set(params) == {'frame_prefix'}


def test_the_hardware_params_file_has_known_names_of_the_right_types():
    params = load_params(REPO / 'config' / 'cdsm_hardware.yaml', 'cdsm')
    known = {name: spec[name] for spec in SPECS for name in spec}
    for name, value in params.items():
        param = known[name]
        values = value if param.is_array else [value]
        assert all(type(v) is param.element_type for v in values), name
        assert param.in_range(value), name


def test_actuation_config_is_the_actuation_table():
    assert [f.name for f in fields(ActuationConfig) if f.init] == \
        list(ACTUATION.local_names())
    assert DEFAULTS == ACTUATION.defaults(local=True)
    assert ActuationConfig().to_params() == DEFAULTS


@pytest.mark.parametrize('name, value', [
    ('control_rate', 5000.0), ('control_rate', 0.05), ('velocity_limit', 2.0e4),
    ('bitrate', 9_000_000), ('send_timeout', 5.0), ('max_bus_load', 1.5),
    ('diagnostics_period', float('nan')),
])
def test_actuation_config_refuses_what_the_node_refuses(name, value):
    """The library checks the table's range, as rcl does for the node.

    It used to take any positive value: a params file `cdsm` accepted could stop the node.
    """
    allowed = re.escape(ACTUATION['actuation.' + name].range_text())
    with pytest.raises(ConfigError, match=rf'^actuation\.{name} must be finite and in '
                                          rf'{allowed}, got'):
        ActuationConfig(**{name: value})


def test_actuation_config_takes_the_ends_of_each_range():
    for name in ('control_rate', 'accel_limit', 'current_limit'):
        param = ACTUATION['actuation.' + name]
        for end in (param.minimum, param.maximum):
            assert getattr(ActuationConfig(**{name: end}), name) == end


def test_the_readme_tables_are_the_specs():
    text = README.read_text(encoding='utf-8')
    assert tables_in(text) == markdown(), \
        'README.md is stale: run python -m cdsm_ros.params --readme README.md'
    assert params_main(['--check', str(README)]) == 0


def test_the_readme_command_rewrites_a_stale_table(tmp_path, capsys):
    stale = tmp_path / 'README.md'
    fresh = README.read_text(encoding='utf-8')
    stale.write_text(fresh.replace('| `actuation.bitrate` |', '| `actuation.bitrat` |'),
                     encoding='utf-8')
    assert params_main(['--check', str(stale)]) == 1
    assert 'stale' in capsys.readouterr().err
    assert params_main(['--readme', str(stale)]) == 0
    assert stale.read_text(encoding='utf-8') == with_tables(fresh) == fresh
    assert params_main(['--markdown']) == 0
    assert capsys.readouterr().out.endswith(markdown())


def test_every_table_entry_is_in_the_readme():
    text = tables_in(README.read_text(encoding='utf-8'))
    for spec in SPECS:
        for name in spec:
            assert f'| `{name}` |' in text, name


@pytest.mark.parametrize('kwargs, match', [
    ({'type': 'double'}, "unknown type 'double'"),
    ({'default': 100}, 'is not of type float'),
    ({'type': 'float[]', 'default': (1.0, 2)}, 'is not of type float'),
    ({'type': 'float[]', 'default': ()}, 'non-empty tuple'),
    ({'type': 'int', 'default': True}, 'is not of type int'),
    ({'minimum': 0.0, 'maximum': 1.0}, 'outside its range'),
    ({'length': 'one per motor'}, 'a length rule needs an array'),
    ({'type': 'str', 'default': 'x', 'minimum': 0}, 'a range needs a numeric type'),
])
def test_a_bad_entry_is_refused_at_import(kwargs, match):
    entry = {'name': 'x.rate', 'type': 'float', 'default': 100.0, 'description': 'rate',
             'unit': 'Hz', **kwargs}
    with pytest.raises(ValueError, match=match):
        Param(**entry)


def test_a_spec_refuses_a_foreign_or_repeated_name():
    rate = Param('x.rate', 'float', 1.0, 'rate')
    with pytest.raises(ValueError, match="does not start with 'y.'"):
        Spec('y', 'y.', [rate])
    with pytest.raises(ValueError, match='there twice'):
        Spec('x', 'x.', [rate, rate])


def test_spec_lookups():
    assert ACTUATION.full('bitrate') == ACTUATION.full('actuation.bitrate') == \
        'actuation.bitrate'
    assert ACTUATION.local('actuation.bitrate') == 'bitrate'
    assert [p.name for p in ROBOT.select(['backbone_samples', 'robot.section_count'])] == \
        ['robot.backbone_samples', 'robot.section_count']
    with pytest.raises(KeyError, match='not a parameter of actuation'):
        ACTUATION.full('bitrat')
    assert ACTUATION['actuation.control_rate'].text == \
        'control loop rate (safety checks; setpoints per second on average: commands go out ' \
        'at once within it) [Hz]'
    defaults = ROBOT.defaults()
    defaults['robot.cable_offset'].append(1.0)        # a copy: the table stays as it is
    assert ROBOT['robot.cable_offset'].default == (0.02,)
    assert Path(DEFAULT_PARAMS).is_file()


def test_an_integer_range_end_is_exact():
    seed = WORKSPACE['workspace.seed']
    assert seed.in_range(2 ** 63 - 1) and not seed.in_range(2 ** 63)    # no float rounding
    assert not seed.in_range(-1) and not ROBOT['robot.cable_offset'].in_range([0.02, 2.0])


def test_the_params_package_loads_without_rclpy():
    """A library: ``cdsm`` and the specs' users need no ROS (a fresh interpreter checks)."""
    code = ('import sys, cdsm_ros.params, cdsm_ros.params.docs, cdsm_ros.params.file; '
            'sys.exit(any(m == "rclpy" or m.startswith("rclpy.") for m in sys.modules))')
    assert subprocess.run([sys.executable, '-c', code], cwd=REPO).returncode == 0
