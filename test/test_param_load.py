"""Geometry changes the way `ros2 param load` makes them: one parameter at a time.

`ros2 param load` reads the file, sends its parameters in the file's order in one
SetParameters request, and rclpy's parameter service sets them one by one, each checked on
its own against the parameters before it. The kinematics node stages such a change (see
cdsm_ros/ros/kinematics_node.py): each value valid on its own is accepted, the last
consistent model keeps running while the staged set is inconsistent, and the staged set is
applied whole once it is consistent.
"""

import pytest
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
import yaml

from cdsm_ros.ros.kinematics_node import KinematicsNode

# A params file that turns the default one-section robot into a two-section one.
TWO_SECTIONS_YAML = '''
kinematics_node:
  ros__parameters:
    robot:
      section_count: 2
      cable_offset: [0.020, 0.015]
      cable_angles: [1.5708, 3.6652, 5.7596, 0.5, 2.6, 4.7]
      cable_names: [c1, c2, c3, c4, c5, c6]
      backbone_samples: 10
    base_frame: arm_base
    tip_frame: arm_tip
'''
TWO_LENGTHS = [0.08, 0.085, 0.09, 0.16, 0.17, 0.165]
TWO_NAMES = ['c1', 'c2', 'c3', 'c4', 'c5', 'c6']


def file_parameters(text):
    """Parameters of a params file in the file's order, as ros2 param load flattens them."""
    def flatten(prefix, tree):
        for key, value in tree.items():
            if isinstance(value, dict):
                yield from flatten(f'{prefix}{key}.', value)
            else:
                yield Parameter(prefix + key, value=value)
    (node_params,) = yaml.safe_load(text).values()
    return list(flatten('', node_params['ros__parameters']))


class Client:
    """A node calling the kinematics node's parameter services."""

    def __init__(self, ros):
        self.ros = ros
        self.node = ros.node('param_client')
        self.set = self.node.create_client(SetParameters, '/kinematics_node/set_parameters')
        self.atomic = self.node.create_client(
            SetParametersAtomically, '/kinematics_node/set_parameters_atomically')
        self.lengths = self.node.create_publisher(JointState, 'cable_lengths', 10)
        self.configs = []
        self.node.create_subscription(JointState, 'configuration', self.configs.append, 10)

    def set_each(self, params):
        """One SetParameters call per parameter; return the results."""
        results = []
        for p in params:
            response = self.ros.call(self.set, SetParameters.Request(
                parameters=[p.to_parameter_msg()]))
            results.extend(response.results)
        return results

    def set_all(self, params):
        """One SetParameters call with every parameter (what ros2 param load sends)."""
        return list(self.ros.call(self.set, SetParameters.Request(
            parameters=[p.to_parameter_msg() for p in params])).results)

    def set_atomically(self, params):
        return self.ros.call(self.atomic, SetParametersAtomically.Request(
            parameters=[p.to_parameter_msg() for p in params])).result

    def sections_in_use(self, lengths, names):
        """Feed one cable set; return the section count of the configuration it gives."""
        count = len(self.configs)
        self.ros.spin_until(lambda: self.lengths.get_subscription_count() > 0, 10, 'sub')
        self.lengths.publish(JointState(name=list(names), position=list(lengths)))
        self.ros.spin_until(lambda: len(self.configs) > count, 10, 'configuration')
        return len(self.configs[-1].name) // 4


@pytest.fixture
def setup(ros):
    node = ros.add(KinematicsNode(context=ros.context))
    return node, Client(ros)


def assert_two_sections(node, client):
    assert not node.pending and not node.staged
    assert node.model.geometry.n_sections == 2
    assert node.model.cable_names == TWO_NAMES
    assert node.model.backbone_samples == 10
    assert node.frames.base == 'arm_base' and node.frames.tip == 'arm_tip'
    assert node.get_parameter('robot.section_count').value == 2
    assert client.sections_in_use(TWO_LENGTHS, TWO_NAMES) == 2
    assert client.configs[-1].header.frame_id == 'arm_base'


@pytest.mark.parametrize('order', ['file', 'reverse'])
def test_one_call_per_parameter_in_either_order(setup, order):
    node, client = setup
    params = file_parameters(TWO_SECTIONS_YAML)
    assert params[0].name == 'robot.section_count'
    if order == 'reverse':
        params.reverse()
    results = client.set_each(params)
    assert all(r.successful for r in results), [r.reason for r in results]
    assert_two_sections(node, client)


@pytest.mark.parametrize('order', ['file', 'reverse'])
def test_one_request_with_every_parameter_as_ros2_param_load(setup, order):
    node, client = setup
    params = file_parameters(TWO_SECTIONS_YAML)
    if order == 'reverse':
        params.reverse()
    results = client.set_all(params)
    assert all(r.successful for r in results), [r.reason for r in results]
    assert_two_sections(node, client)


def test_halfway_the_old_model_runs_and_says_what_is_pending(setup):
    node, client = setup
    params = file_parameters(TWO_SECTIONS_YAML)
    assert all(r.successful for r in client.set_each(params[:2]))
    # section_count and cable_offset are staged; the model is still the one-section one.
    assert node.model.geometry.n_sections == 1
    assert set(node.staged) == {'robot.section_count', 'robot.cable_offset'}
    assert 'robot.cable_angles has 3 value(s)' in node.pending
    assert "staged ['robot.cable_offset', 'robot.section_count']" in node.pending
    assert client.sections_in_use([0.09, 0.07, 0.085], ['cable_1', 'cable_2', 'cable_3']) == 1
    assert all(r.successful for r in client.set_each(params[2:]))
    assert_two_sections(node, client)


def test_a_set_that_never_becomes_consistent_keeps_the_old_model(setup):
    node, client = setup
    results = client.set_each([Parameter('robot.section_count', value=2),
                               Parameter('robot.cable_angles', value=[0.1, 2.2, 4.3] * 2)])
    assert all(r.successful for r in results)
    assert node.model.geometry.n_sections == 1
    assert 'robot.cable_offset has 1 value(s)' in node.pending
    assert 'the model in use is the last consistent one (1 section(s))' in node.pending
    assert client.sections_in_use([0.09, 0.07, 0.085], ['cable_1', 'cable_2', 'cable_3']) == 1
    # A value wrong on its own is refused, whatever is staged, with the reason.
    (bad,) = client.set_each([Parameter('robot.cable_offset', value=[0.02, -0.01])])
    assert not bad.successful and 'cable_offset[1] = -0.01 m' in bad.reason
    (bad,) = client.set_each([Parameter('robot.cable_names', value=['a', 'b'])])
    assert not bad.successful and 'needs 3 per section' in bad.reason
    assert node.model.geometry.n_sections == 1 and 'robot.cable_offset' not in node.staged
    # Setting the staged values back to the ones in use makes the set consistent again.
    results = client.set_each([Parameter('robot.section_count', value=1),
                               Parameter('robot.cable_angles', value=[0.1, 2.2, 4.3])])
    assert all(r.successful for r in results)
    assert not node.pending and node.model.geometry.n_sections == 1
    assert node.model.geometry.cable_angles.tolist() == [[0.1, 2.2, 4.3]]


def test_the_atomic_path_applies_whole_or_refuses_whole(setup):
    node, client = setup
    params = file_parameters(TWO_SECTIONS_YAML)
    result = client.set_atomically(params[:3])          # cable_names missing: refused whole
    assert not result.successful
    assert 'refused as a whole' in result.reason and 'robot.cable_names' in result.reason
    assert node.model.geometry.n_sections == 1 and not node.staged
    assert node.get_parameter('robot.section_count').value == 1
    result = client.set_atomically(params)
    assert result.successful, result.reason
    assert_two_sections(node, client)
