"""The node runtime in-process: the order of the shutdown whatever ends a command.

The executables and ``cdsm`` commands built on it are tested as processes, with signals, in
test_shutdown.py; here :class:`~cdsm_ros.ros.runtime.Runtime` runs in the test process, each
test with a context of its own (no signal is sent: a stop is requested as a handler would).
"""

from __future__ import annotations

import signal
import threading
from typing import List

import pytest
from rclpy.context import Context
from rclpy.node import Node
from rclpy.task import Future

from cdsm_ros.ros.runtime import drives_idle, Runtime


class Recorded(Node):
    """A node that notes when it is destroyed, in a shared list."""

    def __init__(self, name: str, events: List[str], context: Context) -> None:
        super().__init__(name, context=context)
        self.events = events

    def destroy_node(self) -> None:
        self.events.append(f'destroy {self.get_name()}')
        super().destroy_node()


class Drives(Recorded):
    """A node that owns drives: idle once destroyed (as the actuator node's close does)."""

    def __init__(self, *args) -> None:
        super().__init__(*args)
        self.idle = False

    @property
    def drives_idle(self) -> bool:
        return self.idle

    def destroy_node(self) -> None:
        self.idle = True
        super().destroy_node()


def test_a_failed_factory_still_shuts_down_what_was_made(capsys):
    events: List[str] = []
    context = Context()
    handlers = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    with pytest.raises(ValueError, match='bad parameter'):
        with Runtime('cmd', [], context=context) as rt:
            rt.add(lambda: Drives('drives', events, context))
            rt.add(lambda: Recorded('second', events, context))

            def refuse() -> Node:
                raise ValueError('bad parameter')
            rt.add(refuse)
    # Last made first, the context last; the handlers are back (no signal came).
    assert events == ['destroy second', 'destroy drives']
    assert not context.ok()
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == handlers
    assert capsys.readouterr().err.count('cmd: stopped; drives idle') == 1


def test_clean_up_runs_before_the_nodes_go_and_a_failing_one_does_not_stop_them(capfd):
    events: List[str] = []
    context = Context()
    with Runtime('cmd', [], context=context) as rt:
        node = rt.add(lambda: Recorded('job_node', events, context))
        rt.before_shutdown(lambda: events.append('first registered'))

        def broken() -> None:
            events.append('second registered')
            raise RuntimeError('clean-up broke')
        rt.before_shutdown(broken)
        assert node in rt.nodes
    assert events == ['second registered', 'first registered', 'destroy job_node']
    assert 'clean-up before the shutdown failed' in capfd.readouterr().err


def test_spin_ends_on_done_a_future_a_timeout_or_a_stop_request():
    context = Context()
    with Runtime('cmd', [], context=context) as rt:
        rt.add(lambda: Node('idle', context=context))
        assert rt.spin(lambda: True) is True
        future = Future()
        timer = threading.Timer(0.05, future.set_result, (None,))
        timer.start()
        assert rt.spin(future, timeout=60.0) is True
        assert rt.spin(lambda: False, timeout=0.05, period=0.01) is False
        assert not rt.stop.requested
        threading.Timer(0.05, rt.stop.request).start()
        assert rt.spin() is False
        assert rt.stop.requested and rt.stop.reason == 'request'
        timer.join()


def test_an_external_shutdown_or_keyboard_interrupt_is_a_stop():
    context = Context()
    with Runtime('cmd', [], context=context) as rt:
        rt.add(lambda: Node('idle', context=context))
        threading.Timer(0.05, context.try_shutdown).start()
        assert rt.spin() is False
        assert rt.shut_down_elsewhere and rt.stop.requested
    with Runtime('cmd', [], context=Context()) as rt:
        raise KeyboardInterrupt     # not raised again: the shutdown ran, the stop is noted
    assert rt.stop.requested


def test_drives_idle_asks_only_the_nodes_that_own_drives():
    events: List[str] = []
    context = Context()
    with Runtime('cmd', [], context=context) as rt:
        plain = rt.add(lambda: Recorded('plain', events, context))
        owner = rt.add(lambda: Drives('owner', events, context))
        assert drives_idle([plain]) is None
        assert drives_idle([plain, owner]) is False
    assert drives_idle([plain, owner]) is True
