"""The cdsm verbs for a running suite: enable ... clear-errors, status, watch, move.

One suite (bringup's nodes, a virtual CAN channel of its own) runs in this process for the
whole module, spun on background threads. The verbs run in-process through ``main``: most of
them through one shared client (``fast``: a new DDS participant per call costs up to a second
or two of discovery), the others each with a client context of their own as from a shell,
and two as real ``cdsm`` processes.
"""

import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import threading
import time
import uuid

from diagnostic_msgs.msg import DiagnosticArray
import pytest
import rclpy
from rclpy.context import Context

from cdsm_ros.cli import actuator, main, move, status, watch
from cdsm_ros.ros.bringup import create_nodes, destroy_nodes
from cdsm_ros.ros.runtime import NodeThreadsExecutor
from cdsm_ros.ros.suite_client import BUS_KEYS, BUS_STATUS, MOTOR_KEYS, parse_diagnostics
from cdsm_ros.ros.suite_client import SAFETY_KEYS, SAFETY_STATUS, SuiteClient

REPO = Path(__file__).resolve().parent.parent
CDSM = Path(sys.executable).parent / 'cdsm'
MOTORS = ('motor_1', 'motor_2', 'motor_3')


@pytest.fixture(scope='module')
def suite():
    """Keep the suite running (enabled at start) for the whole module."""
    context = Context()
    rclpy.init(context=context)
    # diagnostics_period 0.2 s: move and status wait for diagnostics; the default is 1 s.
    # Drive silences of 2 s, not 0.5: on a loaded machine (two test runs on two cores) the
    # simulated drives' frames can stall that long, and these tests are not about that.
    nodes = create_nodes({'actuation.channel': f'cli_{uuid.uuid4().hex}',
                          'actuation.diagnostics_period': 0.2,
                          'actuation.heartbeat_timeout': 2.0,
                          'actuation.feedback_timeout': 2.0,
                          'workspace.samples': 2000}, context)
    executor = NodeThreadsExecutor(context)
    for node in nodes:
        executor.add_node(node)
    thread = threading.Thread(target=executor.spin, name='suite', daemon=True)
    thread.start()
    try:
        yield nodes
    finally:
        executor.shutdown(timeout_sec=5.0)
        destroy_nodes(nodes)
        rclpy.try_shutdown(context=context)
        thread.join(5.0)


@pytest.fixture(scope='module')
def shared_client(suite):
    client = SuiteClient()
    try:
        yield client
    finally:
        client.close()


@pytest.fixture
def fast(shared_client, monkeypatch):
    """Let the verbs use the shared client for the root namespace (closing nothing)."""
    class Kept:
        def __enter__(self):
            return shared_client

        def __exit__(self, *exc_info):
            pass
    for module in (actuator, move, status, watch):
        real = module.client
        monkeypatch.setattr(module, 'client', lambda ns, real=real: Kept() if ns in ('', '/')
                            else real(ns))


def cdsm(capsys, *argv, strict: bool = False):
    """Run ``cdsm ARGV`` in-process: (status, stdout, stderr).

    The suite runs in this process too, and its Python logging may write on stderr; unless
    ``strict``, only the command's own lines (``cdsm <verb>: ...``) are kept. (The
    subprocess tests see a command's whole stderr.)
    """
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    if not strict:
        err = ''.join(line for line in err.splitlines(True) if line.startswith('cdsm '))
    return status, out, err


def one_line(err: str, prefix: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(prefix), err
    return lines[0]


def enabled(capsys) -> None:
    status, out, err = cdsm(capsys, 'enable')
    assert status == 0, err
    assert out.strip() in ('closed loop', 'already in closed loop')


def moved(capsys, *argv) -> None:
    status, out, err = cdsm(capsys, 'move', *argv)
    assert status == 0, err
    assert out.startswith('reached in ')


# --- the actuator's services -----------------------------------------------------------------


def test_enable_disable_stop_clear_errors(suite, fast, capsys):
    enabled(capsys)
    assert cdsm(capsys, 'enable') == (0, 'already in closed loop\n', '')
    assert cdsm(capsys, 'disable') == (0, 'idle\n', '')
    status, out, err = cdsm(capsys, 'move', '--angles', 0, 0, 0, '--timeout', 5)
    assert (status, out) == (1, '')
    assert one_line(err, 'cdsm move: refused: ') == \
        'cdsm move: refused: drives are disabled: call ~/enable first'
    assert cdsm(capsys, 'enable') == (0, 'closed loop\n', '')
    assert cdsm(capsys, 'stop') == (0, 'Estop sent to every motor\n', '')
    # The safe state is latched: enable is refused with the reason, on stderr.
    status, out, err = cdsm(capsys, 'enable')
    assert (status, out) == (1, '')
    assert 'Estop requested (~/stop)' in one_line(err, 'cdsm enable: refused: the robot is in '
                                                       'its safe state')
    status, out, _ = cdsm(capsys, 'status', '--timeout', 5)
    assert status == 0
    assert 'safety SAFE: Estop requested (~/stop) [ERROR]' in out
    # A tip may or may not arrive while the drives are in doubt: either way status ends with
    # its tip line (no timing threshold here: the grace period is status.py's).
    assert out.splitlines()[-1].startswith(('tip: no tip_pose received', 'tip in '))
    assert cdsm(capsys, 'clear-errors') == \
        (0, 'errors cleared; the drives are idle until ~/enable\n', '')
    enabled(capsys)


def test_no_suite_in_that_namespace(suite, capsys):
    enabled(capsys)                         # a client of its own, as from a shell: it works
    hint = 'Start it with "make run" or ".venv/bin/cdsm run"'
    for verb in ('disable', 'clear-errors'):
        status, out, err = cdsm(capsys, verb, '--namespace', '/nobody', '--timeout', 0.3)
        assert (status, out) == (3, ''), err
        service = {'disable': 'enable', 'clear-errors': 'clear_errors'}[verb]
        line = one_line(err, f'cdsm {verb}: error: no service '
                             f'/nobody/actuator_node/{service} within 0.3 s')
        assert hint in line
    status, out, err = cdsm(capsys, 'status', '--namespace', 'nobody', '--timeout', 1)
    assert (status, out) == (3, '')
    line = one_line(err, 'cdsm status: error: no /diagnostics status from '
                         '/nobody/actuator_node within 1 s')
    assert hint in line
    status, out, err = cdsm(capsys, 'move', '--namespace', '/nobody', '--timeout', 0.3,
                            '--angles', 0, 0, 0)
    assert (status, out) == (3, '')
    assert hint in one_line(err, 'cdsm move: error: /nobody/actuator_node does not subscribe '
                                 'to /nobody/motor_commands (waited 0.3 s)')
    status, out, err = cdsm(capsys, 'watch', 'tip_pose', '--namespace', '/nobody',
                            '--timeout', 0.3)
    assert (status, out) == (3, '')
    assert hint in one_line(err, 'cdsm watch: error: no message on /nobody/tip_pose for 0.3 s')


def test_status_names_the_actuators_of_other_namespaces(shared_client):
    # The shared client's participant knows the suite already: its diagnostics come at once.
    shared_client.actuator = '/nobody/actuator_node'
    try:
        status, _, others = shared_client.status(1.0)       # diagnostics every 0.2 s
        assert status is None and others == ['/actuator_node']
        assert shared_client.no_diagnostics(1.0, others) == (
            'no /diagnostics status from /nobody/actuator_node within 1 s (/diagnostics has '
            '/actuator_node instead: --namespace?)')
    finally:
        shared_client.actuator = '/actuator_node'


@pytest.mark.parametrize('argv, match', [
    (['status', '--namespace', '/1a'], "namespace '/1a' is not a valid ROS namespace: "
                                       'namespace must not have a token that starts with a '
                                       'number'),
    (['enable', '--timeout', '0'], '--timeout 0 is not allowed: it must be in (0, 3600] s'),
    (['status', '--timeout', '-1'], '--timeout -1 is not allowed'),
    (['move', '--angles', '0', 'x', '0'], "angle A2 = 'x' is not a number"),
    (['move', '--lengths', '0.09', 'nan', '0.085'], "cable length L2 = 'nan' is not a finite "
                                                    'number'),
    (['move', '--angles', '0', '0', '0', '--units', 'mm'], '--units mm applies to --lengths'),
    (['move', '--angles', '0', '0', '0', '--tolerance', '0'], '--tolerance 0 is not allowed'),
])
def test_bad_input_is_one_line_and_exit_2(capsys, argv, match):
    status, out, err = cdsm(capsys, *argv, strict=True)
    assert (status, out) == (2, '')
    assert match in one_line(err, f'cdsm {argv[0]}: error: ')


@pytest.mark.parametrize('argv', [['watch', 'nowhere'], ['watch', 'tip_pose', '--count', '0'],
                                  ['move'], ['move', '--angles', '0', '--lengths', '0.09'],
                                  ['move', '--tip', '0', '0']])
def test_argparse_refusals_exit_2(capsys, argv):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    out, err = capsys.readouterr()
    assert exc.value.code == 2 and out == '' and 'Traceback' not in err


# --- status and watch ------------------------------------------------------------------------


def test_status_names_every_motor_the_safety_state_and_the_tip(suite, fast, capsys):
    enabled(capsys)
    moved(capsys, '--lengths', 90, 70, 85, '--units', 'mm')
    status, out, err = cdsm(capsys, 'status')
    assert status == 0 and err == ''
    lines = out.splitlines()
    assert lines[0] == 'actuator /actuator_node: safety ENABLED [OK]'
    for name in MOTORS:
        row = next(line for line in lines if line.startswith(name + ' '))
        assert re.search(r'CLOSED_LOOP_CONTROL\s+0x00000000\s+\d+\.\d{3} s\s+\d+\.\d{3} s', row)
    assert re.search(r'^can bus virtual:cli_\w+: load \d+\.\d\d % of 1000 kbit/s, 0 send '
                     r'failures, \d+ refused commands, drives enabled', out, re.M)
    assert re.search(r'^control loop period p99: \d+\.\d\d ms$', out, re.M)
    # Paper Table 1, row 1, through the motors.
    assert 'tip in cdsm_base: x=-17.16 y=-16.51 z=76.84 mm  (x=-0.017156 y=-0.016508 ' \
           'z=0.076840 m)' in out


def test_watch_count(suite, fast, capsys):
    enabled(capsys)
    moved(capsys, '--angles', 0, 0, 0)
    status, out, err = cdsm(capsys, 'watch', 'tip_pose', '--count', 3)
    assert status == 0 and err == ''
    lines = out.splitlines()
    assert len(lines) == 3
    for line in lines:
        assert re.fullmatch(r'tip_pose  x=-?0\.00 y=-?0\.00 z=85\.00 mm  \((--|\d+\.\d) Hz\)',
                            line), line
    status, out, _ = cdsm(capsys, 'watch', 'motor_states', '--count', 2)
    assert status == 0 and len(out.splitlines()) == 2
    assert re.match(r'motor_states  motor_1=-?0\.0000\d\d motor_2=-?0\.0000\d\d '
                    r'motor_3=-?0\.0000\d\d rad', out)
    # The actuator and the tip controller each publish /diagnostics about once a second: of
    # four messages one at least is the actuator's (a single one was the tip controller's).
    status, out, _ = cdsm(capsys, 'watch', 'diagnostics', '--count', 4)
    assert status == 0
    line = next(x for x in out.splitlines() if x.startswith('diagnostics  /actuator_node: '))
    assert line.startswith('diagnostics  /actuator_node: motor_1 OK closed loop | motor_2 OK')
    assert '| safety OK enabled | can bus OK ok' in line
    for topic, start in [('cable_lengths', 'cable_lengths  cable_1=0.085000 '),
                         ('configuration', 'configuration  section_1/arc_length=0.085 '),
                         ('backbone', 'backbone  21 poses, tip x=')]:
        status, out, _ = cdsm(capsys, 'watch', topic, '--count', 1)
        assert status == 0 and out.startswith(start), out


# --- move ------------------------------------------------------------------------------------


def test_move_reached_and_refused(suite, fast, capsys):
    enabled(capsys)
    status, out, err = cdsm(capsys, 'move', '--angles', 0.5, -0.3, 0)
    assert status == 0, err
    assert re.fullmatch(r'reached in \d+\.\d\d s: motor_1=\S+ motor_2=\S+ motor_3=\S+ rad '
                        r'\(tolerance 0\.001 rad\)\n', out), out
    measured = [float(v) for v in re.findall(r'motor_\d=(\S+)', out)]
    assert measured == pytest.approx([0.5, -0.3, 0.0], abs=1e-3)
    status, out, err = cdsm(capsys, 'move', '--lengths', 80, 85, 90, '--units', 'mm',
                            '--tolerance', 0.02)
    assert status == 0, err
    assert out.startswith('reached in ') and 'cable_1=80' in out and 'mm (tolerance 0.02 mm)' \
        in out
    # Outside the default limits [-2, 2] rad: refused by the actuator, with its reason.
    status, out, err = cdsm(capsys, 'move', '--angles', 2.5, 0, 0)
    assert (status, out) == (1, '')
    assert one_line(err, 'cdsm move: refused: ') == (
        'cdsm move: refused: motor angle of motor_1 is 2.5 rad, outside the allowed range '
        '[-2, 2] rad')
    # The wrong number of values is the caller's mistake: exit 2, nothing published.
    status, out, err = cdsm(capsys, 'move', '--angles', 0, 0)
    assert (status, out) == (2, '')
    assert one_line(err, 'cdsm move: error: ') == (
        'cdsm move: error: got 2 angle(s), the actuator /actuator_node has 3 motors '
        '(motor_1, motor_2, motor_3)')


def test_move_timeout(suite, fast, capsys):
    enabled(capsys)
    # A tolerance no encoder meets: the target is never reached.
    status, out, err = cdsm(capsys, 'move', '--angles', 0.1, 0, 0, '--tolerance', 1e-300,
                            '--timeout', 2)
    assert (status, out) == (3, '')
    assert 'target not reached within 2 s: measured motor_1=0.1' in one_line(
        err, 'cdsm move: error: ')


def test_move_tip_reached_and_refused(suite, fast, capsys):
    enabled(capsys)
    status, out, err = cdsm(capsys, 'move', '--tip', 20, 0, 80, '--units', 'mm')
    assert status == 0, err
    assert re.fullmatch(r'reached in \d+\.\d\d s: tip x=\S+ y=\S+ z=\S+ mm\n', out), out
    tip = [float(v) for v in re.findall(r' [xyz]=(\S+)', out)]
    assert tip == pytest.approx([20.0, 0.0, 80.0], abs=0.1)
    # The kinematics node's tip of the measured lengths, as a user would look at it.
    status, out, _ = cdsm(capsys, 'watch', 'tip_pose', '--count', 1)
    assert status == 0
    ends = [float(v) for v in re.findall(r' [xyz]=(\S+)', out)]
    assert ends == pytest.approx([20.0, 0.0, 80.0], abs=0.1)
    # Outside the workspace: refused with the nearest reachable tip; nothing moved.
    status, out, err = cdsm(capsys, 'move', '--tip', 0.2, 0, 0.08)
    assert (status, out) == (1, '')
    line = one_line(err, 'cdsm move: refused: tip_target: tip target (200.00, 0.00, 80.00) mm '
                         'is outside the workspace: the nearest reachable tip is (')
    assert 'the robot holds where it is' in line
    # Another frame: refused with the reason.
    status, out, err = cdsm(capsys, 'move', '--tip', 0.0, 0.0, 0.08, '--frame', 'world')
    assert (status, out) == (1, '')
    assert "frame 'world' is not the base frame 'cdsm_base'" in one_line(
        err, 'cdsm move: refused: ')


# --- the diagnostics keys the client reads ---------------------------------------------------


def test_every_diagnostics_key_the_client_reads_is_published(suite):
    with SuiteClient() as client:
        got = []
        client.node.create_subscription(DiagnosticArray, '/diagnostics', got.append, 10)
        assert client.spin_until(lambda: got, time.monotonic() + 10)
        statuses = {s.name: {kv.key for kv in s.values} for s in got[0].status}
        prefix = '/actuator_node: '
        for name in MOTORS:
            assert set(MOTOR_KEYS) <= statuses[prefix + name]
        assert set(BUS_KEYS) <= statuses[prefix + BUS_STATUS]
        assert set(SAFETY_KEYS) <= statuses[prefix + SAFETY_STATUS]
        parsed = parse_diagnostics(got[0], '/actuator_node')
        assert [m.name for m in client.wait_diagnostics(5.0).motors] == list(MOTORS)
        assert [m.name for m in parsed.motors] == list(MOTORS)
        for item in (*parsed.motors, parsed.bus, parsed.safety):
            missing = [k for k, v in vars(item).items() if v is None]
            assert not missing, (item, missing)


# --- as processes ----------------------------------------------------------------------------


def test_status_and_watch_ctrl_c_as_processes(suite):
    env = dict(os.environ)          # the test's ROS_DOMAIN_ID and discovery range
    done = subprocess.run([str(CDSM), 'status'], capture_output=True, text=True, env=env,
                          cwd=str(REPO), timeout=30)
    assert done.returncode == 0, done.stderr
    assert 'safety' in done.stdout and all(m in done.stdout for m in MOTORS)
    proc = subprocess.Popen([str(CDSM), 'watch', 'motor_states'], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=str(REPO))
    watchdog = threading.Timer(30.0, proc.kill)    # readline must not block for ever
    watchdog.start()
    try:
        first = proc.stdout.readline()
        assert first.startswith('motor_states  motor_1='), first
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=30)
    finally:
        watchdog.cancel()
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, stderr
    assert 'Traceback' not in stderr


# Last: the zero moves the rest lengths (by the encoder noise) under the tests above.
def test_zero(suite, fast, capsys):
    enabled(capsys)
    moved(capsys, '--angles', 0, 0, 0)
    status, out, err = cdsm(capsys, 'zero')
    assert status == 0, err
    assert out.startswith('zero angles set to motor_1=') and 'do not move' in out


def test_the_cli_modules_do_not_import_rclpy():
    # Layering: cli/ parses, calls and prints; rclpy loads only when a verb talks to ROS.
    code = ('import sys\n'
            'from cdsm_ros.cli import actuator, move, status, suite_common, watch, main\n'
            'for verb in ("enable", "status", "watch", "move"):\n'
            '    try:\n'
            '        main([verb, "--help"])\n'
            '    except SystemExit:\n'
            '        pass\n'
            'assert "rclpy" not in sys.modules, sorted(m for m in sys.modules if "rcl" in m)\n')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          cwd=str(REPO), timeout=60)
    assert done.returncode == 0, done.stderr
