"""Typed contracts between the nodes: the actuator's statuses, its lifecycle, the workspace JSON.

A key written on one side and read on the other is one dataclass field
(:mod:`cdsm_ros.actuator_status`, :class:`cdsm_ros.kinematics.workspace.WorkspaceStats`):
these tests write with the real writer and read with the real reader, and the trial runner
learns whether the actuator is active from its lifecycle services, not from a string.
"""

import json
from types import SimpleNamespace

from diagnostic_msgs.msg import DiagnosticArray
import pytest
from test_lifecycle import Managed
from test_trial_e2e import actuator, LONG, runner_for

from cdsm_ros.actuation.controller import RobotState
from cdsm_ros.actuator_status import BusStatus, Level, LifecycleState, LifecycleStatus
from cdsm_ros.actuator_status import MotorStatus, NAMED, parse_statuses, SafetyStatus
from cdsm_ros.kinematics.workspace import WorkspaceStats
from cdsm_ros.ros import suite_client, trial_runner
from cdsm_ros.trials.schedule import Phase
from cdsm_ros.workspace_box import compute_from_params

# --- the actuator's statuses -----------------------------------------------------------------


def _as_message(actuator, status):
    """Return a DiagnosticStatus-like object of a typed status (what the readers see)."""
    short = status.name if isinstance(status, MotorStatus) else status.SHORT
    return SimpleNamespace(name=f'{actuator}: {short}', level=bytes([status.level.code]),
                           message=status.message, hardware_id=status.hardware_id,
                           values=[SimpleNamespace(key=k, value=v)
                                   for k, v in status.to_values()])


def test_each_status_reads_back_what_it_writes():
    written = [
        MotorStatus(name='motor_1', level=Level.STALE, message='m', hardware_id='can node 4',
                    node_id=4, axis_state='IDLE', axis_error=0x41, feedback_age_s=float('inf'),
                    heartbeat_age_s=0.25, encoder_age_s=0.5, position_rad=-1.25),
        SafetyStatus(level=Level.ERROR, message='SAFE STATE: x', hardware_id='robot',
                     state=RobotState.SAFE, reason='x', on_fault='idle', policy='p',
                     control_period_p50_s=0.01, control_period_p99_s=0.02,
                     control_period_max_s=0.5),
        BusStatus(level=Level.WARN, message='1 send failures', hardware_id='virtual:c',
                  load_fraction=0.085, bitrate=500000, send_failures=1, unknown_frames=2,
                  bad_frames=3, receive_errors=4, rx_frames=5, tx_frames=6,
                  refused_commands=7, enabled=False),
        LifecycleStatus(level=Level.WARN, message='inactive: ...',
                        state=LifecycleState.INACTIVE),
    ]
    parsed = parse_statuses([_as_message('/arm/act', s) for s in written], '/arm/act')
    assert parsed.motors == (written[0],)
    assert (parsed.safety, parsed.bus, parsed.lifecycle) == tuple(written[1:])
    assert parse_statuses([_as_message('/other', s) for s in written], '/arm/act') is None


def test_a_key_missing_or_unreadable_reads_as_none_not_as_a_default():
    msg = _as_message('/a', BusStatus(refused_commands=3, enabled=True))
    msg.values = [kv for kv in msg.values if kv.key != 'enabled']
    msg.values.append(SimpleNamespace(key='bitrate', value='fast'))
    bus = parse_statuses([msg], '/a').bus
    assert bus.enabled is None and bus.bitrate is None and bus.refused_commands == 3


def test_the_real_actuator_writes_every_key_and_the_readers_read_them(ros):
    node = actuator(ros)
    got = []
    ros.node('contract_probe').create_subscription(DiagnosticArray, '/diagnostics',
                                                   got.append, 10)
    ros.spin_until(lambda: got and any(s.name.endswith(': can bus') for s in got[-1].status),
                   what='the diagnostics of a configured actuator')
    msg = got[-1]
    prefix = '/actuator_node: '
    for status in msg.status:
        short = status.name[len(prefix):]
        cls = NAMED.get(short, MotorStatus)
        # Exactly the dataclass's keys, in its order: nothing written that is not read.
        assert [kv.key for kv in status.values] == list(cls.keys()), short
    for parse in (trial_runner.parse_statuses,
                  lambda m, a: suite_client.parse_diagnostics(DiagnosticArray(status=m), a)):
        parsed = parse(msg.status, '/actuator_node')
        assert [m.name for m in parsed.motors] == ['motor_1', 'motor_2', 'motor_3']
        for item in (*parsed.motors, parsed.bus, parsed.safety, parsed.lifecycle):
            assert not [k for k, v in vars(item).items() if v is None], item
        assert parsed.bus.enabled is True and parsed.bus.refused_commands == 0
        assert parsed.bus.bitrate == node.config.bitrate
        assert parsed.safety.state is RobotState.ENABLED
        assert parsed.lifecycle.state is LifecycleState.ACTIVE
        assert parsed.motors[0].axis_error == 0 and parsed.motors[0].node_id == 1


def test_the_runner_takes_the_actuators_typed_statuses(ros):
    actuator(ros)
    runner = runner_for(ros, LONG)
    ros.spin_until(lambda: runner.state is trial_runner.RunnerState.PLAYING,
                   timeout=20.0, what='playing')
    assert runner.actuator_lifecycle is LifecycleState.ACTIVE
    assert runner._status.bus.enabled is True and runner.last.phase in (Phase.RAMP, Phase.HOLD)
    assert runner.state == 'playing'            # the enums are strs for old readers


# --- the lifecycle, as the trial runner sees it ----------------------------------------------


@pytest.mark.parametrize('steps, state, hint', [
    ([], 'unconfigured', 'ros2 lifecycle set /actuator_node configure, then activate'),
    (['configure'], 'inactive', 'ros2 lifecycle set /actuator_node activate'),
])
def test_the_runner_refuses_an_actuator_that_is_not_active(ros, steps, state, hint):
    m = Managed(ros)
    try:
        assert all(m.change(s) for s in steps)
        runner = runner_for(ros, LONG)
        ros.spin_until(lambda: runner.done, timeout=20.0, what='runner refused')
        assert not runner.ok and runner.published == 0
        assert f"actuator 'actuator_node' is {state} (lifecycle state), not active" in \
            runner.error and hint in runner.error, runner.error
    finally:
        m.close()


def test_the_trial_fails_when_the_actuator_is_deactivated_while_it_plays(ros):
    m = Managed(ros)
    try:
        assert m.change('configure') and m.change('activate')
        m.wait_drives(True, 'active')
        runner = runner_for(ros, LONG)
        ros.spin_until(lambda: runner.state is trial_runner.RunnerState.PLAYING and
                       runner.published, timeout=20.0, what='playing')
        assert m.change('deactivate')
        ros.spin_until(lambda: runner.done, timeout=20.0, what='runner failed')
        assert not runner.ok
        assert 'left the active lifecycle state while the trial played' in runner.error
    finally:
        m.close()


# --- the workspace statistics ----------------------------------------------------------------

#: The JSON of ``~/compute`` and ``cdsm workspace``, as it was before the statistics were
#: typed: every key, in order, with the type of its value.
WORKSPACE_JSON = {
    'samples': {'interior': 'int', 'boundary': 'int', 'total': 'int', 'valid': 'int',
                'impossible': 'int'},
    'sampling': {'method': 'str', 'rng': 'str', 'seed': 'int', 'boundary_grid': 'int',
                 'source': 'str', 'cable_length_min': 'list', 'cable_length_max': 'list'},
    'units': {'length': 'str', 'volume': 'str'},
    'reach': 'float', 'reach_point': 'list',
    'ellipsoid': {'definition': 'str', 'center': 'list', 'semi_axes': 'list',
                  'volume': 'float'},
    'mvee': {'definition': 'str', 'tolerance': 'float', 'hull_vertices': 'int',
             'center': 'list', 'matrix': 'list2', 'semi_axes': 'list', 'rotation': 'list2',
             'volume': 'float', 'iterations': 'int', 'converged': 'bool'},
    'convex_hull': {'volume': 'float', 'faces': 'int'},
    'voxels': {'voxel_size': 'float', 'occupied': 'int', 'volume': 'float'},
    'bounds': {'min': 'list', 'max': 'list'},
    'elapsed_s': 'float',
}


def _shape(value):
    if isinstance(value, dict):
        return {k: _shape(v) for k, v in value.items()}
    if isinstance(value, list):
        return 'list2' if value and isinstance(value[0], list) else 'list'
    return type(value).__name__


@pytest.fixture(scope='module')
def workspace():
    return compute_from_params({'workspace.samples': 300, 'workspace.seed': 1,
                                'workspace.boundary_grid': 3})


def test_the_workspace_json_keeps_its_keys_order_and_types(workspace):
    text = json.dumps(workspace.stats)
    shape = _shape(json.loads(text))
    assert shape == WORKSPACE_JSON
    assert json.dumps(shape) == json.dumps(WORKSPACE_JSON)          # the order too
    typed = WorkspaceStats.from_json(json.loads(text))
    assert json.dumps(typed.to_json()) == text and typed == workspace.statistics
    assert typed.reach == workspace.stats['reach'] and typed.samples.valid > 0
    assert typed.mvee.volume > typed.convex_hull.volume > 0


def test_a_renamed_workspace_key_is_refused_by_name(workspace):
    data = json.loads(json.dumps(workspace.stats))
    data['convex_hull']['vol'] = data['convex_hull'].pop('volume')
    with pytest.raises(ValueError, match=r"HullStats: unknown keys \['vol'\], missing keys "
                                         r"\['volume'\]"):
        WorkspaceStats.from_json(data)
