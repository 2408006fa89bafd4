"""Clean shutdowns: SIGINT and SIGTERM at many moments, every command exits 0 and tidy.

Each case starts a command as a subprocess in a ROS domain of its own, sends a signal at one
moment (a delay after the process started handling signals, or once a given output line is
seen) and checks the exit: status 0, one ``<command>: stopped; drives idle`` line on stderr
for the commands that own the drives, no traceback, FATAL or rcl error, and a closed bag
(``metadata.yaml`` written) wherever one was recorded.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import threading
import time
from typing import Dict, List, Optional, Sequence, Tuple

import pytest
import yaml

REPO = Path(__file__).resolve().parent.parent
BIN = Path(sys.prefix) / 'bin'
PARAMS = REPO / 'config' / 'cdsm.yaml'
TRIAL = REPO / 'config' / 'trials' / 'circle.yaml'

#: Output that must never appear in a clean shutdown: tracebacks, rcl errors of a context
#: shut down under running code, and the shutdown's own failure reports. (Not every ERROR
#: line: on a loaded machine the actuator may rightly log that it made the robot safe.)
BAD_OUTPUT = ('Traceback', 'FATAL', 'context is not valid', 'context is invalid',
              'Failed to publish', 'RCLError', 'InvalidHandle', 'Exception in thread',
              'Exception ignored', 'never retrieved', 'executor shutdown failed',
              'destroying a node failed', 'callbacks still running', 'could not send IDLE',
              'NOT confirmed idle')
_SAFE_DOMAINS = [d for d in list(range(1, 102)) + list(range(215, 233))
                 if str(d) != os.environ.get('ROS_DOMAIN_ID')]
_rng = random.SystemRandom()


def new_domain() -> int:
    """Return a ROS domain id for one test (not the session's, in the safe Linux ranges)."""
    return _rng.choice(_SAFE_DOMAINS)


class Command:
    """A subprocess whose stdout and stderr are collected by reader threads.

    Waits are on the collected output with deadlines; nothing blocks on a pipe read. The
    process leads a process group of its own, so a signal can go to the whole group as
    Ctrl-C in a terminal does.
    """

    def __init__(self, argv: Sequence[str], domain: int,
                 env: Optional[Dict[str, str]] = None) -> None:
        full_env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED='1',
                        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', **(env or {}))
        self.argv = [str(a) for a in argv]
        self.started = time.monotonic()
        self.proc = subprocess.Popen(self.argv, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, env=full_env, cwd=str(REPO),
                                     start_new_session=True)
        self._cond = threading.Condition()
        self._data = {'out': [], 'err': []}
        self._open = 2
        self._readers = [
            threading.Thread(target=self._read, args=(self.proc.stdout, 'out'), daemon=True),
            threading.Thread(target=self._read, args=(self.proc.stderr, 'err'), daemon=True)]
        for reader in self._readers:
            reader.start()
        self.events: List[str] = []

    def _read(self, stream, key: str) -> None:
        while True:
            chunk = os.read(stream.fileno(), 65536)
            with self._cond:
                if not chunk:
                    self._open -= 1
                    self._cond.notify_all()
                    return
                self._data[key].append(chunk.decode(errors='replace'))
                self._cond.notify_all()

    @property
    def out(self) -> str:
        """Everything on stdout so far."""
        with self._cond:
            return ''.join(self._data['out'])

    @property
    def err(self) -> str:
        """Everything on stderr so far."""
        with self._cond:
            return ''.join(self._data['err'])

    def describe(self) -> str:
        """Describe the command, what the test did and its output (for assertions)."""
        return (f'$ {" ".join(self.argv)}\nevents: {self.events}\n--- stdout:\n{self.out}'
                f'\n--- stderr:\n{self.err}')

    def wait_for(self, text: str, timeout: float) -> None:
        """Wait until ``text`` is in stdout or stderr; fail (and kill) at the deadline."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                if any(text in ''.join(chunks) for chunks in self._data.values()):
                    break
                left = deadline - time.monotonic()
                if left <= 0 or self._open == 0:
                    self._cond.release()
                    try:
                        self.kill()
                        raise AssertionError(f'{text!r} not seen within {timeout} s\n'
                                             + self.describe())
                    finally:
                        self._cond.acquire()
                self._cond.wait(min(left, 0.1))
        self.events.append(f'saw {text!r} at {time.monotonic() - self.started:.2f} s')

    def handles_signals(self) -> bool:
        """Tell whether the process catches SIGTERM (its own handlers are installed)."""
        try:
            status = Path(f'/proc/{self.proc.pid}/status').read_text()
        except OSError:
            return False
        caught = next(int(line.split()[1], 16) for line in status.splitlines()
                      if line.startswith('SigCgt:'))
        return bool(caught & (1 << (signal.SIGTERM - 1)))

    def wait_for_handlers(self, timeout: float = 20.0) -> None:
        """Wait until the process handles SIGTERM (before that, a signal just kills it)."""
        deadline = time.monotonic() + timeout
        while not self.handles_signals():
            if time.monotonic() > deadline or self.proc.poll() is not None:
                self.kill()
                raise AssertionError(f'the process did not install a SIGTERM handler within '
                                     f'{timeout} s\n' + self.describe())
            time.sleep(0.002)
        self.events.append(f'handlers at {time.monotonic() - self.started:.2f} s')

    def send(self, signum: int, group: bool = False) -> None:
        """Send a signal to the process, or to its process group (and note when)."""
        if group:
            os.killpg(self.proc.pid, signum)
        else:
            self.proc.send_signal(signum)
        self.events.append(f'{signal.Signals(signum).name}{" to the group" if group else ""} '
                           f'at {time.monotonic() - self.started:.2f} s')

    def finish(self, timeout: float = 30.0) -> Tuple[int, str, str]:
        """Wait for the exit; return (status, stdout, stderr). Kill and fail at the deadline."""
        try:
            status = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            raise AssertionError(f'no exit within {timeout} s of the signal\n'
                                 + self.describe()) from None
        for reader in self._readers:
            reader.join(10)
        return status, self.out, self.err

    def kill(self) -> None:
        """Kill the process if it still runs."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)

    def __enter__(self) -> 'Command':
        return self

    def __exit__(self, *exc_info) -> None:
        self.kill()


def stop_at(cmd: Command, moment: str, signals: Sequence[int], timeout: float,
            group: bool = False) -> None:
    """Send ``signals`` at ``moment``: ``'+0.3'`` after the handlers, or an output text.

    A moment like ``'text+0.2'`` waits for the text, then 0.2 s. Signals after the first
    follow 10-300 ms apart (a second Ctrl-C during the shutdown, or as the process exits).
    ``group``: to the process group, as Ctrl-C in a terminal.
    """
    text, _, delay = moment.rpartition('+')
    if text:
        cmd.wait_for(text, timeout)
    else:
        cmd.wait_for_handlers(timeout)
    if delay:
        # A deliberate delay to hit a moment in between, with a little jitter.
        time.sleep(float(delay) + _rng.uniform(0.0, 0.05))
    for i, signum in enumerate(signals):
        if i:
            time.sleep(_rng.uniform(0.01, 0.3))
        cmd.send(signum, group)


def assert_clean(cmd: Command, drives_line: Optional[str] = None,
                 timeout: float = 30.0) -> Tuple[str, str]:
    """Wait for the exit and check it was clean; return (stdout, stderr)."""
    status, out, err = cmd.finish(timeout)
    what = cmd.describe()
    assert status == 0, what
    for bad in BAD_OUTPUT:
        assert bad not in out + err, f'{bad!r} in the output\n{what}'
    if drives_line is not None:
        # A signal while the process still loads stops it before anything was opened
        # (cdsm_ros.entry): then that is the one line instead.
        lines = [drives_line, STARTING]
        assert sum(err.count(line) for line in lines) == 1, \
            f'want one of {lines!r} on stderr\n{what}'
        assert drives_line not in out, what
    return out, err


def assert_closed_bag(bag: Path, cmd: Command) -> dict:
    """Check that ``bag`` was closed: metadata.yaml written; return its information."""
    meta = bag / 'metadata.yaml'
    assert meta.exists(), f'{bag} has no metadata.yaml: {sorted(bag.glob("*"))}\n' \
        + cmd.describe()
    info = yaml.safe_load(meta.read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9
    return info


SIGINT, SIGTERM = signal.SIGINT, signal.SIGTERM
#: What a command stopped while loading says (cdsm_ros.entry).
STARTING = ': stopped while starting ('

# --- cdsm run: start-up, the paper table, serving ---------------------------------------------

RUN_POINTS = [
    ('+0', [SIGINT]),                                   # start-up: rclpy.init, first nodes
    ('+0.25', [SIGTERM]),                               # start-up: creating the nodes
    ('+0.6', [SIGINT]),                                 # start-up / first set
    ('Paper Table 1+0', [SIGTERM]),                     # the table starts
    ('  2   80.00+0', [SIGINT]),                        # mid-table (after row 2)
    ('serving:+0', [SIGTERM]),                          # serving, workspace computing
    ('workspace: reach+0.2', [SIGINT, SIGINT]),         # serving; a second Ctrl-C
]


@pytest.mark.parametrize('moment, signals', RUN_POINTS,
                         ids=[f'{m}-{"+".join(s.name for s in sig)}'
                              for m, sig in RUN_POINTS])
def test_cdsm_run_stops_cleanly(moment, signals):
    with Command([BIN / 'cdsm', 'run', '--params', PARAMS], new_domain()) as cmd:
        stop_at(cmd, moment, signals, timeout=60)
        assert_clean(cmd, 'cdsm run: stopped; drives idle')


def test_cdsm_run_terminal_ctrl_c_while_the_workspace_computes():
    # Ctrl-C in a terminal signals the whole foreground process group.
    with Command([BIN / 'cdsm', 'run', '--params', PARAMS], new_domain()) as cmd:
        stop_at(cmd, '[kinematics_node]+0.2', [SIGINT], timeout=60, group=True)
        assert_clean(cmd, 'cdsm run: stopped; drives idle')


# --- bringup and the actuator node ------------------------------------------------------------

BRINGUP_POINTS = [
    ('+0', [SIGTERM]),
    ('+0.4', [SIGINT]),
    ('[actuator_node]+0', [SIGTERM]),                   # start-up: kinematics, workspace next
    ('workspace: reach+0', [SIGINT]),                   # serving
]


@pytest.mark.parametrize('moment, signals', BRINGUP_POINTS,
                         ids=[f'{m}-{"+".join(s.name for s in sig)}'
                              for m, sig in BRINGUP_POINTS])
def test_bringup_stops_cleanly(moment, signals):
    argv = [BIN / 'bringup', '--ros-args', '--params-file', PARAMS]
    with Command(argv, new_domain()) as cmd:
        stop_at(cmd, moment, signals, timeout=60)
        assert_clean(cmd, 'bringup: stopped; drives idle')


@pytest.mark.parametrize('moment, signals', [('+0', [SIGINT]), ('3 motors on+0.3', [SIGTERM])],
                         ids=['startup-SIGINT', 'running-SIGTERM'])
def test_actuator_node_stops_cleanly(moment, signals):
    with Command([BIN / 'actuator_node'], new_domain()) as cmd:
        stop_at(cmd, moment, signals, timeout=30)
        assert_clean(cmd, 'actuator_node: stopped; drives idle')


# --- cdsm trial --record and cdsm record, alongside a running suite ---------------------------

@pytest.fixture(scope='module')
def suite():
    """Run bringup in a domain of its own for the trials; stop it cleanly at the end.

    It serves every trial and recording of this module, so its drives must not go to their
    safe state on one late frame of a loaded machine (which would fail every later trial):
    the silence timeouts are longer than config/cdsm.yaml's.
    """
    domain = new_domain()
    argv = [BIN / 'bringup', '--ros-args', '--params-file', PARAMS,
            '-p', 'workspace.compute_on_start:=false',
            '-p', 'actuation.feedback_timeout:=5.0', '-p', 'actuation.heartbeat_timeout:=5.0']
    with Command(argv, domain) as cmd:
        cmd.wait_for('[kinematics_node]', 60)
        yield domain
        cmd.send(SIGINT)                                # serving, after trials were played
        assert_clean(cmd, 'bringup: stopped; drives idle')


TRIAL_POINTS = [
    ('+0', [SIGTERM]),                                  # start-up: before the recorder
    ('+0.3', [SIGINT]),                                 # start-up: waiting for the actuator
    ('step 1/+0', [SIGTERM]),                           # the first ramp
    ('step 2/+0', [SIGINT]),                            # mid-trial
    ('step 3/+0', [SIGTERM, SIGTERM]),                  # mid-trial; a second signal
]


@pytest.mark.parametrize('moment, signals', TRIAL_POINTS,
                         ids=[f'{m}-{"+".join(s.name for s in sig)}'
                              for m, sig in TRIAL_POINTS])
def test_trial_record_stops_cleanly(suite, tmp_path, moment, signals):
    bag = tmp_path / 'trial_bag'
    argv = [BIN / 'cdsm', 'trial', TRIAL, '--params', PARAMS, '--record', bag]
    with Command(argv, suite) as cmd:
        stop_at(cmd, moment, signals, timeout=30)
        _, err = assert_clean(cmd)
    if STARTING in err:                 # stopped while loading: no bag was opened
        assert not bag.exists() or (bag / 'metadata.yaml').exists(), cmd.describe()
        return
    assert 'cdsm trial: stopped' in err, cmd.describe()
    info = assert_closed_bag(bag, cmd)
    if moment.startswith('step'):
        assert info['message_count'] > 0, cmd.describe()


RECORD_POINTS = [
    ('+0', [SIGTERM]),
    ('recording to+0.3', [SIGINT]),
    ('recording to+1.2', [SIGTERM, SIGTERM]),           # flushed once; a second signal
]


@pytest.mark.parametrize('moment, signals', RECORD_POINTS,
                         ids=[f'{m}-{"+".join(s.name for s in sig)}'
                              for m, sig in RECORD_POINTS])
def test_record_stops_cleanly(suite, tmp_path, moment, signals):
    bag = tmp_path / 'rec'
    with Command([BIN / 'cdsm', 'record', '-o', bag], suite) as cmd:
        stop_at(cmd, moment, signals, timeout=30)
        out, err = assert_clean(cmd)
    if STARTING in err:                 # stopped while loading: no bag was opened
        assert not bag.exists() or (bag / 'metadata.yaml').exists(), cmd.describe()
        return
    info = assert_closed_bag(bag, cmd)
    result = json.loads(out)
    assert sum(result['counts'].values()) == info['message_count']
