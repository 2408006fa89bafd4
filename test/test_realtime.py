"""actuation.thread_priority and switch_interval: what lets a control tick run on time.

thread_priority: the stack's threads (simulated drives, CAN receive, control loop) inherit
SCHED_FIFO from :meth:`ActuationStack.open`, which puts the calling thread back afterwards;
the actuator node's executor thread (its command callbacks send at once) is raised by the
node. Without the privilege (a user other than root, no rtprio limit) the threads run at
normal scheduling and the reason is logged.

switch_interval: while a stack runs, a thread waits for the GIL at most that long (the
shortest of the stacks running in the process); the last close puts the interpreter's back.
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import textwrap
import threading
import uuid

import pytest
from test_shutdown import assert_clean, BIN, Command, new_domain
from waits import wait_until

from cdsm_ros.actuation import ActuationConfig, ActuationStack
from cdsm_ros.actuation.errors import ConfigError
from cdsm_ros.actuation.realtime import set_fifo, thread_policy

REPO = Path(__file__).resolve().parent.parent
PRIORITY = 7


def may_use_fifo() -> bool:
    """Tell whether this process may raise a thread to SCHED_FIFO (tried on a new thread)."""
    result = []
    probe = threading.Thread(target=lambda: result.append(set_fifo(PRIORITY)))
    probe.start()
    probe.join()
    return result == [None]


def stack_threads(priority):
    """Open a simulated stack at ``priority``; return it, its new threads and the caller's."""
    before = {t.ident for t in threading.enumerate()}
    caller = thread_policy()
    stack = ActuationStack(ActuationConfig(channel=f'rt-{uuid.uuid4().hex}',
                                           thread_priority=priority)).open()
    new = [t for t in threading.enumerate() if t.ident not in before]
    return stack, new, caller


def test_the_stack_threads_run_at_the_priority_and_the_caller_is_put_back():
    if not may_use_fifo():
        pytest.skip('this user may not use SCHED_FIFO (see test_without_the_privilege...)')
    stack, new, caller = stack_threads(PRIORITY)
    try:
        assert stack.priority_problem is None
        names = sorted(t.name.split(' ')[0] for t in new)
        assert names == ['Notifier', 'cdsm-control', 'cdsm-motor-sim'], names
        for t in new:
            assert thread_policy(t.native_id) == (os.SCHED_FIFO, PRIORITY), t.name
        assert thread_policy() == caller
        wait_until(lambda: not stack.bus.stale(), 5.0, 'fresh simulated drives')
    finally:
        stack.close()


def test_priority_zero_leaves_the_scheduling_alone():
    stack, new, caller = stack_threads(0)
    try:
        assert stack.priority_problem is None and len(new) == 3
        for t in new:
            assert thread_policy(t.native_id) == caller, t.name
    finally:
        stack.close()


def simulated_stack(**config):
    return ActuationStack(ActuationConfig(channel=f'rt-{uuid.uuid4().hex}', **config)).open()


def test_while_a_stack_runs_a_thread_waits_for_the_gil_at_most_switch_interval():
    """A control tick due waited for the GIL up to CPython's 5 ms (p99 3.3x nominal)."""
    before = sys.getswitchinterval()
    assert before > 0.0005                          # the interpreter's: 0.005
    stack = simulated_stack()                       # the default, 0.0005 s
    try:
        assert sys.getswitchinterval() == pytest.approx(0.0005, abs=1e-6)
    finally:
        stack.close()
    assert sys.getswitchinterval() == pytest.approx(before, abs=1e-6)
    stack.close()                                   # twice: nothing more is put back
    assert sys.getswitchinterval() == pytest.approx(before, abs=1e-6)


def test_two_stacks_in_one_process_the_shortest_interval_holds_until_the_last_closes():
    before = sys.getswitchinterval()
    first = simulated_stack(switch_interval=0.0005)
    second = simulated_stack(switch_interval=0.0002)
    try:
        assert sys.getswitchinterval() == pytest.approx(0.0002, abs=1e-6)
        second.close()
        assert sys.getswitchinterval() == pytest.approx(0.0005, abs=1e-6)
        unchanged = simulated_stack(switch_interval=0.0)
        assert sys.getswitchinterval() == pytest.approx(0.0005, abs=1e-6)
        first.close()
        assert sys.getswitchinterval() == pytest.approx(before, abs=1e-6)
        unchanged.close()
        assert sys.getswitchinterval() == pytest.approx(before, abs=1e-6)
    finally:
        first.close()
        second.close()


@pytest.mark.parametrize('value', [-0.001, 0.006, float('nan')])
def test_a_switch_interval_outside_0_to_5_ms_is_refused_naming_it(value):
    with pytest.raises(ConfigError, match=r'actuation\.switch_interval must be finite and in '
                                          r'\[0, 0\.005\]'):
        ActuationConfig(switch_interval=value)


@pytest.mark.parametrize('value', [-1, 100, 2.5, True])
def test_a_priority_outside_0_to_99_is_refused_naming_it(value):
    with pytest.raises(ConfigError, match='thread_priority'):
        ActuationConfig(thread_priority=value)


WITHOUT_PRIVILEGE = textwrap.dedent('''
    import logging, os, sys, threading, uuid
    logging.basicConfig(level=logging.WARNING, stream=sys.stdout, format='%(message)s')
    from cdsm_ros.actuation import ActuationConfig, ActuationStack
    from cdsm_ros.actuation.realtime import thread_policy
    before = {t.ident for t in threading.enumerate()}
    stack = ActuationStack(ActuationConfig(channel=f'rt-{uuid.uuid4().hex}',
                                           thread_priority=7)).open()
    new = [t for t in threading.enumerate() if t.ident not in before]
    print('POLICIES', sorted(set(thread_policy(t.native_id) for t in new)), len(new))
    print('PROBLEM', stack.priority_problem)
    stack.close()
    print('IDLE', stack.idle_on_close)
''')


#: Run the argument as a process without the privilege: RLIMIT_RTPRIO 0 and, for root,
#: CAP_SYS_NICE dropped from the bounding set (gone from the program exec'd next).
UNPRIVILEGED = textwrap.dedent('''
    import ctypes, os, resource, sys
    resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
    if os.geteuid() == 0:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(24, 23, 0, 0, 0) != 0:        # PR_CAPBSET_DROP, CAP_SYS_NICE
            print('NO PRCTL', os.strerror(ctypes.get_errno()))
            sys.exit(0)
    os.execv(sys.executable, [sys.executable, '-c', sys.argv[1]])
''')


def test_without_the_privilege_a_warning_and_normal_threads():
    done = subprocess.run([sys.executable, '-c', UNPRIVILEGED, WITHOUT_PRIVILEGE], cwd='/',
                          env=dict(os.environ, PYTHONPATH=str(REPO)),
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    out = done.stdout
    if out.startswith('NO PRCTL'):
        pytest.skip(f'cannot drop CAP_SYS_NICE here: {out}')
    assert f'POLICIES [({os.SCHED_OTHER}, 0)] 3' in out, out
    assert 'SCHED_FIFO priority 7 not set (Operation not permitted)' in out, out
    assert 'rtprio' in out and 'normal scheduling' in out
    assert 'IDLE True' in out, out


def fifo_threads(pid: int):
    """Return {tid: (policy, rt_priority)} of every thread of process ``pid`` (/proc)."""
    out = {}
    for task in Path(f'/proc/{pid}/task').iterdir():
        try:
            fields = task.joinpath('stat').read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue            # the thread ended meanwhile
        # Fields 40 and 41 of proc(5) (rt_priority, policy), counted after "pid (comm)".
        out[int(task.name)] = (int(fields[38]), int(fields[37]))
    return out


def test_actuator_node_process_runs_its_control_threads_at_the_priority():
    if not may_use_fifo():
        pytest.skip('this user may not use SCHED_FIFO')
    argv = [BIN / 'actuator_node', '--ros-args', '-p', f'actuation.thread_priority:={PRIORITY}',
            '-p', f'actuation.channel:=rt-{uuid.uuid4().hex}']
    with Command(argv, new_domain()) as cmd:
        cmd.wait_for(f'threads at SCHED_FIFO {PRIORITY}', 30)
        pid = cmd.proc.pid

        def raised():
            threads = fifo_threads(pid)
            fifo = [tid for tid, p in threads.items() if p == (os.SCHED_FIFO, PRIORITY)]
            # The node's executor thread; control, receive and simulator threads. The main
            # thread (it only watches the stop flag) and the DDS threads keep the normal
            # scheduling.
            return pid not in fifo and len(fifo) >= 4 and len(fifo) < len(threads) and fifo
        wait_until(raised, 20.0, 'the executor thread and the stack threads at SCHED_FIFO')
        cmd.wait_for_handlers()
        cmd.send(signal.SIGINT)
        assert_clean(cmd, 'actuator_node: stopped; drives idle')
