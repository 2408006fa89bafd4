"""Every node executable answers --help without starting; its parameter table is the truth.

The executables run as subprocesses in an empty directory with ``ROS_LOG_DIR`` pointing
into it: rclpy's initialisation writes a log file there, so an empty directory afterwards
means nothing was initialised, opened or recorded. The parameter tables are compared with
what the nodes declare, created in-process.
"""

import contextlib
import io
import os
from pathlib import Path
import subprocess
import sys
import uuid

import pytest
from ros_harness import overrides

from cdsm_ros.ros import actuator_node, bringup, kinematics_node, motor_sim_node
from cdsm_ros.ros import recorder, tip_controller, tracker_sim_node, trial_runner
from cdsm_ros.ros import workspace_node
from cdsm_ros.ros.node_support import command_line, declare

BIN = Path(sys.prefix) / 'lib' / 'cdsm_ros'
REPO = Path(__file__).resolve().parent.parent
NODES = ('actuator_node', 'motor_sim_node', 'kinematics_node', 'workspace_node', 'bringup',
         'trial_runner', 'recorder', 'tracker_sim_node', 'tip_controller')
#: A phrase of each usage text that only that node's docstring or table has.
WHAT = {
    'actuator_node': 'motor_commands : std_msgs/Float64MultiArray',
    'motor_sim_node': 'actuation.accel_limit = 200.0',
    'kinematics_node': "frame_prefix = ''",
    'workspace_node': '~/compute',
    'bringup': 'parameters of workspace_node',
    'trial_runner': "trial_file = ''",
    'recorder': 'flush_period = 1.0',
    'tracker_sim_node': 'tracker.base_to_tracker = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]',
    'tip_controller': 'tip_pose_target : geometry_msgs/PoseStamped',
}


def run_all(tmp_path, *argv):
    """Run every node executable with ``argv`` at once; return {name: CompletedProcess}."""
    env = {**os.environ, 'ROS_LOG_DIR': str(tmp_path / 'ros_log')}
    procs = {name: subprocess.Popen([str(BIN / name), *argv], cwd=tmp_path, env=env,
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for name in NODES}
    done = {}
    for name, proc in procs.items():
        try:
            out, err = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate()
            pytest.fail(f'{name} {argv} did not exit: it started; stderr: {err}')
        done[name] = subprocess.CompletedProcess(proc.args, proc.returncode, out, err)
    return done


@pytest.mark.parametrize('flag', ['--help', '-h'])
def test_help_prints_usage_and_starts_nothing(tmp_path, flag):
    for name, res in run_all(tmp_path, flag, '--ros-args', '-p', 'output:=bag').items():
        assert res.returncode == 0, (name, res.stderr)
        assert res.stdout.startswith(f'usage: {name} [-h] [--ros-args'), name
        assert WHAT[name] in res.stdout, (name, res.stdout)
        assert res.stderr == '', (name, res.stderr)
    assert list(tmp_path.iterdir()) == []       # no bag, no ROS log: rclpy never started


def test_unknown_plain_argument_is_one_line_and_status_2(tmp_path):
    for name, res in run_all(tmp_path, 'params.yaml').items():
        assert res.returncode == 2, (name, res.stdout, res.stderr)
        assert res.stderr.splitlines() == [
            f"{name}: error: unrecognized argument 'params.yaml' (ROS arguments go after "
            '--ros-args; --help for the usage)'], name
        assert res.stdout == ''
    assert list(tmp_path.iterdir()) == []


def test_help_table_shows_defaults_units_ranges_and_read_only():
    text = '\n'.join(line.rstrip() for line in _usage('workspace_node').splitlines())
    assert '  workspace.samples = 200000  (in [1, 5000000])\n' in text
    assert '  robot.cable_offset = [0.02]  (each in [0.0001, 1])\n' in text
    assert "  actuator_name = 'actuator_node'  read-only\n" in text
    assert 'voxel edge of the occupancy volume estimate [m]' in text


def _usage(name, module=None):
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert command_line(['--help'], name, module or f'cdsm_ros.ros.{name}') == 0
    return out.getvalue()


def test_arguments_after_ros_args_are_left_to_rclpy():
    assert command_line(['--ros-args', '-p', 'x:=1', '--', 'extra'], 'n', None) is None
    assert command_line([], 'n', None) is None
    assert command_line([sys.argv[0], '--ros-args'], 'n', None) is None   # a whole argv


def declared(node):
    """{name: (value, descriptor)} of a node's own parameters."""
    names = [n for n in node._parameters if n not in ('use_sim_time',
                                                      'start_type_description_service')]
    return {n: (node.get_parameter(n).value, node.describe_parameter(n)) for n in names}


def expected(ros, docs):
    """Declare the documented parameters on a scratch node: {name: (value, descriptor)}."""
    scratch = ros.node(f'scratch_{uuid.uuid4().hex[:8]}')
    for doc in docs:
        declare(scratch, doc.name, doc.default, doc.description, minimum=doc.minimum,
                maximum=doc.maximum, read_only=doc.read_only)
    return declared(scratch)


def same(got, want, overridden=()):
    assert list(got) == list(want)          # the same names, in declaration order
    for name, (value, descriptor) in got.items():
        assert descriptor == want[name][1], name
        if name not in overridden:
            assert value == want[name][0] or list(value) == list(want[name][0]), name


def test_help_tables_are_what_the_nodes_declare(ros, tmp_path):
    channel = {'actuation.channel': f'help_{uuid.uuid4().hex}'}
    sim = ros.add(motor_sim_node.MotorSimNode(
        context=ros.context, parameter_overrides=overrides(channel)))
    same(declared(sim), expected(ros, motor_sim_node.HELP_PARAMETERS['motor_sim_node']),
         channel)
    act = ros.add(actuator_node.ActuatorNode(
        context=ros.context, parameter_overrides=overrides(channel)))
    same(declared(act), expected(ros, actuator_node.HELP_PARAMETERS['actuator_node']),
         channel)
    kin = ros.add(kinematics_node.KinematicsNode(context=ros.context))
    same(declared(kin), expected(ros, kinematics_node.HELP_PARAMETERS['kinematics_node']))
    ws_params = {'workspace.compute_on_start': False}
    ws = ros.add(workspace_node.WorkspaceNode(context=ros.context,
                                              parameter_overrides=overrides(ws_params)))
    same(declared(ws), expected(ros, workspace_node.HELP_PARAMETERS['workspace_node']),
         ws_params)
    trial = {'trial_file': str(REPO / 'config' / 'trials' / 'circle.yaml')}
    runner = ros.add(trial_runner.TrialRunner(context=ros.context,
                                              parameter_overrides=overrides(trial)))
    same(declared(runner), expected(ros, trial_runner.HELP_PARAMETERS['trial_runner']), trial)
    bag = {'output': str(tmp_path / 'bag')}          # the constructor's: the node's default
    rec = ros.add(recorder.Recorder(bag['output'], context=ros.context))
    same(declared(rec), expected(ros, recorder.HELP_PARAMETERS['recorder']), bag)
    tracker = ros.add(tracker_sim_node.TrackerSimNode(context=ros.context))
    same(declared(tracker), expected(ros, tracker_sim_node.HELP_PARAMETERS['tracker_sim_node']))
    tip = ros.add(tip_controller.TipController(context=ros.context))
    same(declared(tip), expected(ros, tip_controller.HELP_PARAMETERS['tip_controller']))
    assert list(bringup.HELP_PARAMETERS) == list(bringup.NODE_NAMES)
