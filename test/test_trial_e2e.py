"""End to end: a short trial on the in-process suite, recorded, read back and reported."""

import json
import os
import re
import subprocess
import sys
import uuid

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from lifecycle_msgs.msg import State
from lifecycle_msgs.srv import GetState

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
import yaml

from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.report import make_report
from cdsm_ros.ros.actuator_node import ActuatorNode
from cdsm_ros.ros.recorder import Recorder
from cdsm_ros.ros.trial_runner import TrialRunner
from cdsm_ros.trials import parse_trial, TrialLimits

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
STEPS = [
    {'cable_lengths': [0.090, 0.070, 0.085], 'ramp_time': 0.3, 'hold_time': 0.5},
    {'bend': {'bend_angle': 0.3, 'bending_plane': 1.0}, 'ramp_time': 0.3, 'hold_time': 0.5},
    {'motor_angles': [0.0, 0.0, 0.0], 'ramp_time': 0.3, 'hold_time': 0.5},
]


@pytest.fixture
def suite(ros):
    ros.suite('e2e', {'workspace.compute_on_start': True})     # as it always was here
    return ros


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def test_trial_recorded_and_reported(suite, tmp_path):
    ros = suite
    limits = TrialLimits.from_params({})
    trial = parse_trial({'steps': STEPS}, limits, 'e2e')
    bag = tmp_path / 'e2e'
    recorder = ros.add(Recorder(str(bag), context=ros.context))
    seen = {'/tip_pose': [], '/motor_states': [], '/motor_commands': []}
    probe = ros.node('probe')
    probe.create_subscription(PoseStamped, 'tip_pose', seen['/tip_pose'].append, 100)
    probe.create_subscription(JointState, 'motor_states', seen['/motor_states'].append, 100)
    probe.create_subscription(Float64MultiArray, 'motor_commands',
                              seen['/motor_commands'].append, 100)

    def ready():
        recorder.discover()
        return not recorder.missing() and '/tip_pose' in recorder.subscribed

    runner = ros.add(TrialRunner(trial=trial, ready=ready, context=ros.context,
                                 parameter_overrides=[]))
    ros.spin_until(lambda: runner.done, timeout=30.0, what='trial played')
    assert runner.ok, runner.error

    # The last setpoint reaches the bag before it is closed.
    def commands_recorded():
        c = recorder.counts
        return c.get('/motor_commands', 0) + c.get('/cable_length_commands', 0)

    ros.spin_until(lambda: commands_recorded() == runner.published,
                   what='every command recorded')
    # The report places measurements in the holds by their stamps: the last hold's must be in
    # the bag too. A loaded machine makes the recorder fall behind (here up to 1 s, 100 cable
    # lengths a second): 150 more recorded after the trial are stamped after its end.
    recorded = recorder.counts.get('/cable_lengths', 0)
    ros.spin_until(lambda: recorder.counts.get('/cable_lengths', 0) >= recorded + 150,
                   what='the measurements of the last hold recorded')
    counts = recorder.counts
    path = recorder.close()

    # rosbags' AnyReader: every command the runner published is there, in order.
    with AnyReader([path], default_typestore=TYPESTORE) as reader:
        msgs = {}
        for conn, t, raw in reader.messages():
            msgs.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
    # A topic recorded without a message (tip_target_error: the tip controller is idle) has
    # a connection but no entry to read back.
    assert {t: len(v) for t, v in msgs.items()} == {t: n for t, n in counts.items() if n}
    assert len(msgs['/motor_commands']) + len(msgs['/cable_length_commands']) \
        == runner.published
    assert len(msgs['/cable_length_commands']) > 0 and len(msgs['/motor_commands']) > 0
    assert np.allclose(msgs['/motor_commands'][-1][1].data, [0.0, 0.0, 0.0])
    # The probe saw the same tip messages (by stamp) as the bag holds while both listened.
    bag_tips = [stamp_ns(m) for _, m in msgs['/tip_pose']]
    probe_tips = [stamp_ns(m) for m in seen['/tip_pose']]
    common = sorted(set(bag_tips) & set(probe_tips))
    assert len(common) > 10 and bag_tips == sorted(bag_tips)

    # mcap's own reader and ROS 2 decoder agree with rosbags.
    with open(path / 'e2e_0.mcap', 'rb') as f:
        decoded = {}
        for _, channel, _, msg in make_reader(
                f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            decoded.setdefault(channel.topic, []).append(msg)
    assert {t: len(v) for t, v in decoded.items()} == {t: n for t, n in counts.items() if n}
    assert [stamp_ns(m) for m in decoded['/tip_pose']] == bag_tips

    # The report's numbers are the numbers of the recorded messages.
    report = make_report(path, tmp_path / 'report')
    summary = json.loads((tmp_path / 'report' / 'summary.json').read_text())
    assert summary['topics']['/motor_states']['count'] == len(msgs['/motor_states'])
    xyz = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z]
                    for _, m in msgs['/tip_pose']])
    assert summary['tip']['path_length_m'] == pytest.approx(
        np.sum(np.linalg.norm(np.diff(xyz, axis=0), axis=1)))
    assert summary['tip']['reach_max_m'] == pytest.approx(np.max(np.linalg.norm(xyz, axis=1)))
    # The trial's schedule is in the bag (once), and the holds are its holds.
    (schedule,) = [json.loads(m.data) for _, m in msgs['/trial/schedule']]
    assert [s['label'] for s in schedule['steps']] == [s.label for s in trial.steps]
    assert summary['holds_from'].startswith('trial/schedule')
    start = (schedule['start_time_ns'] - report.summary['start_time_ns']) * 1e-9
    for hold, step in zip(summary['holds'], schedule['steps']):
        assert hold['begin_s'] == pytest.approx(start + step['hold_begin_s'])
    # Three holds, and at the end of each the robot is where the trial sent it.
    model = RobotModel.from_params({})
    assert len(summary['holds']) == 3
    for hold, step in zip(summary['holds'], trial.steps):
        assert np.allclose(hold['commanded_angles_rad'], step.angles, atol=1e-12)
        assert np.allclose(hold['measured_lengths_m'], step.lengths, atol=2e-4)
        want = model.forward(step.lengths).tip[:3, 3]
        assert np.allclose(hold['tip_m'], want, atol=1e-3)
    assert summary['tracking']['samples'] > 0
    for name in ('tip_trajectory', 'cable_lengths', 'motor_angles', 'tracking_error',
                 'hold_shapes'):
        assert report.plots[name].stat().st_size > 10_000


def test_cdsm_trial_plays_and_records(suite, tmp_path):
    """``cdsm trial FILE --record DIR`` in its own process, against the suite in this one."""
    ros = suite
    trial_file = tmp_path / 'short.yaml'
    trial_file.write_text(yaml.safe_dump({'ramp_time': 0.2, 'hold_time': 0.3,
                                          'steps': STEPS[:2]}))
    bag = tmp_path / 'cli_bag'
    proc = subprocess.Popen([sys.executable, '-m', 'cdsm_ros.cli', 'trial', str(trial_file),
                             '--record', str(bag), '--timeout', '20'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=dict(os.environ))
    try:
        ros.spin_until(lambda: proc.poll() is not None, timeout=60, what='cdsm trial exit')
    finally:
        if proc.poll() is None:
            proc.kill()
    stdout, stderr = proc.communicate()
    err = stderr.decode()
    assert proc.returncode == 0, err
    assert 'step 2/2 done' in err and f'messages to {bag}' in err
    # The final progress line is ended before the runner's next log line.
    assert re.search(r'step 2/2 done *\n', err), err
    assert not re.search(r'step 2/2 done *\S', err), err
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        last = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(
            connections=[c for c in reader.connections if c.topic == '/cable_length_commands'])]
    assert counts['/cable_length_commands'] > 0 and counts['/tip_pose'] > 0
    assert counts['/motor_states'] > 0 and counts['/backbone'] > 0
    assert counts['/trial/schedule'] == 1
    want = TrialLimits.from_params({}).bend_lengths([0.3], [1.0], [0.085])
    assert np.allclose(last[-1].data, want)


LONG = [{'motor_angles': [0.2, 0.0, 0.0], 'ramp_time': 0.2, 'hold_time': 60.0}]


def actuator(ros, **params):
    """Start an actuator node with the simulator in it, on a virtual channel of its own."""
    values = {'actuation.channel': f'trial_{uuid.uuid4().hex}', 'actuation.simulate': True,
              'actuation.diagnostics_period': 0.1, **params}
    return ros.add(ActuatorNode(context=ros.context, parameter_overrides=[
        Parameter(k, value=v) for k, v in values.items()]))


def runner_for(ros, steps, **params):
    trial = parse_trial({'steps': steps}, TrialLimits.from_params({}), 't.yaml')
    return ros.add(TrialRunner(trial=trial, context=ros.context, parameter_overrides=[
        Parameter(k, value=v) for k, v in params.items()]))


def test_runner_refuses_disabled_drives(ros):
    act = actuator(ros, **{'actuation.enable_on_start': False})
    runner = runner_for(ros, STEPS[:1])
    ros.spin_until(lambda: runner.done, timeout=20.0, what='runner refused')
    assert not runner.ok and runner.published == 0
    assert "'actuator_node' reports its drives disabled" in runner.error
    assert '~/enable' in runner.error and act.refused_commands == 0


def test_runner_fails_when_the_actuator_refuses_commands_while_playing(ros):
    act = actuator(ros)
    runner = runner_for(ros, LONG)
    ros.spin_until(lambda: runner.state == 'playing' and runner.published, timeout=20.0,
                   what='playing')
    probe = ros.node('probe')
    pub = probe.create_publisher(Float64MultiArray, 'motor_commands', 10)
    ros.spin_until(lambda: pub.get_subscription_count() >= 1, what='matched')
    pub.publish(Float64MultiArray(data=[0.0, 0.0, 0.0, 0.0]))     # wrong width: refused
    ros.spin_until(lambda: runner.done, timeout=20.0, what='runner failed')
    assert act.refused_commands >= 1
    assert not runner.ok
    assert "actuator 'actuator_node' refused 1 command(s) while the trial played" in \
        runner.error


def test_runner_fails_when_the_drives_are_stopped_while_playing(ros):
    actuator(ros)
    runner = runner_for(ros, LONG)
    ros.spin_until(lambda: runner.state == 'playing' and runner.published, timeout=20.0,
                   what='playing')
    probe = ros.node('probe')
    stop = ros.call(probe.create_client(Trigger, '/actuator_node/stop'), Trigger.Request())
    assert stop.success, stop.message
    ros.spin_until(lambda: runner.done, timeout=20.0, what='runner failed')
    assert not runner.ok and 'disabled its drives while the trial played' in runner.error


class FakeActuator:
    """Subscribes to the commands, publishes a 'can bus' status and motor_states on demand."""

    def __init__(self, ros, enabled='true'):
        self.node = ros.node('fake_actuator')
        self.node.create_subscription(Float64MultiArray, 'motor_commands', lambda m: None, 10)
        self.states = self.node.create_publisher(JointState, 'motor_states', 10)
        self.diag = self.node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.enabled = enabled
        self.diagnose = False
        self.node.create_timer(0.05, self._tick)
        # The runner asks the actuator's lifecycle state first: this one is active.
        self.node.create_service(GetState, '/actuator_node/get_state', self._get_state)

    def _get_state(self, request, response):
        response.current_state = State(id=State.PRIMARY_STATE_ACTIVE, label='active')
        return response

    def _tick(self):
        if self.diagnose:
            status = DiagnosticStatus(name='/actuator_node: can bus', values=[
                KeyValue(key='enabled', value=self.enabled),
                KeyValue(key='refused_commands', value='0')])
            self.diag.publish(DiagnosticArray(status=[status]))

    def publish_states(self, positions):
        self.states.publish(JointState(name=['motor_1', 'motor_2', 'motor_3'],
                                       position=[float(p) for p in positions]))


def test_runner_refuses_nan_start_angles(ros):
    fake = FakeActuator(ros)
    fake.diagnose = True
    runner = runner_for(ros, LONG, state_timeout=30.0)
    ros.spin_until(lambda: fake.states.get_subscription_count() >= 1, what='matched')

    def nan_sent():
        fake.publish_states([0.0, float('nan'), 0.0])
        return runner.done
    ros.spin_until(nan_sent, timeout=20.0, what='runner refused')
    assert not runner.ok and runner.published == 0
    assert 'motor_states reports motor_2 at nan rad' in runner.error


def test_runner_does_not_start_from_stale_angles(ros):
    fake = FakeActuator(ros)
    runner = runner_for(ros, LONG, state_max_age=0.2, state_timeout=1.0)
    ros.spin_until(lambda: fake.states.get_subscription_count() >= 1, what='matched')
    fake.publish_states([1.0, 1.0, 1.0])
    ros.spin_until(lambda: 'motor_3' in runner._measured, what='state received')
    received = runner._measured['motor_3'][1]
    ros.spin_until(lambda: runner._now() - received > 0.3, what='the state is stale')
    fake.diagnose = True          # now the runner may start: from the zero angles
    ros.spin_until(lambda: runner.schedule is not None or runner.done, timeout=20.0,
                   what='runner started')
    assert runner.error is None
    assert np.array_equal(runner.schedule.start_angles, np.zeros(3))


def test_runner_without_diagnostics_says_so(ros):
    FakeActuator(ros)
    runner = runner_for(ros, LONG, state_timeout=0.5)
    ros.spin_until(lambda: runner.done, timeout=20.0, what='runner refused')
    assert not runner.ok and runner.published == 0
    assert "no /diagnostics status '/actuator_node: can bus'" in runner.error
