"""Benchmark the command path and the sensing path against a bare rclpy relay.

Paths (issue 12), each measured in the launch file's process layout unless ``--layout
threads`` (the ``bringup``/``cdsm run`` layout) is asked for:

command path
    ``motor_commands`` (or ``cable_length_commands``) published by a probe process ->
    actuator node -> the control loop's Set_Input_Pos frames, seen by a *sniffer*: a second
    python-can bus on the actuator's ``virtual`` channel, in the actuator's process (the
    virtual bus is in-process only). Every command carries a unique position for motor 1 (a
    ramp), so each frame names the command it carries; the actuator's process also notes when
    its callback got each command. Reported per command rate: the rate published and the rate
    carried by frames, commands *superseded* (seen by the actuator, but replaced by a newer
    one before a frame carried them: expected above the control rate), commands *lost*
    (published, never seen by the actuator), their sum *no_frame*, and the latency from the
    publish call to the first frame carrying the command (the frame's ``timestamp``: the
    virtual bus's send time), p50 and p99, split at the callback (DDS and the executor, then
    the node and the control loop).
sensing path
    encoder frames of the simulated drives -> ``motor_states``/``cable_lengths`` (actuator)
    -> ``tip_pose`` (kinematics node, its own process). The probe matches each
    ``motor_states`` message to the encoder frames it carries (by value, the motors moving),
    and each ``tip_pose`` to its ``motor_states`` (the same stamp). Reported: the rate of
    ``tip_pose``, encoder samples never published (*lost*), ``motor_states`` without a
    ``tip_pose``, and the latency from the newest frame's send to the probe's receipt of
    ``motor_states`` and ``tip_pose`` (and ``cable_lengths`` with ``--stages``: the probe
    then reads it too, which delays the kinematics node's copy), p50 and p99.
relay baseline
    a bare rclpy node in a process of its own (JointState in, PoseStamped out, the stamp
    copied) under ``SingleThreadedExecutor`` and ``EventsExecutor``; latency from the
    probe's publish to its receipt of the answer. Ratios against it are from the same run.
    ``kin``: the kinematics node alone as such a relay (``cable_lengths`` in, ``tip_pose``
    out), the sensing path's last stage.

Configurations: 3 motors / 1 section (control and encoder rate 500 Hz; ``m3``), 9 motors / 3
sections (200 Hz; ``m9``), two 3-motor suites in namespaces ``arm1``/``arm2`` (each its own
processes and CAN channel; ``two`` at 500 Hz, ``two200`` at 200 Hz), and ``trial``: ``cdsm
trial --record`` (its own process) playing ``config/trials/circle.yaml`` at 500 Hz on an
``m3`` suite, with the actuator's control periods meanwhile, twice: at normal scheduling
and with ``actuation.thread_priority`` 50 (``events/fifo50``, see
:mod:`cdsm_ros.actuation.realtime`; without the privilege the actuator logs why and runs at
normal scheduling). Goals (``goals``: ``goal_met``
and one line per configuration in ``verdicts``, with the numbers): 500 Hz with 3 motors and
200 Hz with 9 motors with no lost or superseded command and no lost feedback; p50 of each
path within 3x the relay's (EventsExecutor); control period p99 within 1.5 nominal while the
trial plays. The probe (publisher thread and an EventsExecutor, spun with ``spin_once``: its
``spin()`` busy-loops in rclpy 7.1) is the same instrument for every figure. Each window's
first 0.3 s are not counted. The CPU seconds of each thread of the actuator's process are
reported per window, and each process's CPU share per configuration; ``--profile DIR``
writes a cProfile of every host thread (slower: figures then not comparable).

Bus-load budget (worst-case stuffing, 135 bits per 8-byte frame, 1 Mbit/s,
``actuation.max_bus_load`` 0.5): 3 motors x (500 + 500 + 10) Hz = 40.9 %; 9 x (200 + 200 +
10) Hz = 49.8 %; 9 x 250 Hz would be 62 %, 3 x 1000 Hz 81 %: refused.

Run: ``.venv/bin/python bench/bench_paths.py [--seconds S] [--only
relay,kin,m3,m9,two,two200,trial] [--rates 100,500,1000] [--executors events,single]
[--layout processes|threads] [--stages] [--profile DIR]`` (the default, every subset, about
two minutes). Prints one JSON (``--output FILE`` also writes it).
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import random
import select
import struct
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple
import uuid

if __package__ in (None, ''):       # run as a script: the repository on the path
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

SECTION_ANGLES = (math.pi / 2, 7 * math.pi / 6, 11 * math.pi / 6)
TWO_PI = 2.0 * math.pi
GOAL_RATIO = 3.0            # p50 of a path over the relay's (EventsExecutor)
READY_TIMEOUT = 60.0        # s for a host process to start
RAMP = 1.0                  # rad (motors) swept by the command ramp in one window
LENGTH_RAMP = 0.008         # m swept by a cable_length_commands ramp
REST = 0.085                # m, rest length of a section's cables (each section 85 mm)
LEAD = 0.3                  # s of each window not counted (the stream settles in)
SETTLE = 0.5                # s between windows (the ramp jumps back: let the drives get there)
# Command and state sets of one configuration: control_rate = encoder_rate (Hz).
CONFIGS = {
    'm3': {'motors': 3, 'rate': 500.0, 'suites': 1},
    'm9': {'motors': 9, 'rate': 200.0, 'suites': 1},
    'two': {'motors': 3, 'rate': 500.0, 'suites': 2},
    'two200': {'motors': 3, 'rate': 200.0, 'suites': 2},
}
ROLES = ('relay', 'actuator', 'kinematics', 'suite')
TRIAL = Path(__file__).resolve().parent.parent / 'config' / 'trials' / 'circle.yaml'
PROFILE_DIR = ''            # --profile: the host processes write their profiles here
TRIAL_PRIORITY = 50         # actuation.thread_priority of the trial's second run


# --- parameters -------------------------------------------------------------------------------


def suite_params(motors: int, rate: float, channel: str) -> Dict[str, Any]:
    """Return the parameter overrides of a suite of ``motors`` motors (3 per section)."""
    sections = motors // 3
    return {
        'robot.section_count': sections,
        'robot.cable_offset': [0.02] * sections,
        'robot.cable_angles': [float(a) for a in SECTION_ANGLES] * sections,
        'robot.cable_names': [f'cable_{i + 1}' for i in range(motors)],
        'actuation.channel': channel,
        'actuation.node_ids': list(range(1, motors + 1)),
        'actuation.motor_names': [f'motor_{i + 1}' for i in range(motors)],
        'actuation.spool_radius': [0.01] * motors,
        'actuation.winding_sign': [1.0] * motors,
        # A cable of section k runs through sections 1..k: 85 mm each.
        'actuation.rest_length': [REST * (1 + i // 3) for i in range(motors)],
        'actuation.zero_angle': [0.0] * motors,
        'actuation.angle_min': [-2.0] * motors,
        'actuation.angle_max': [2.0] * motors,
        'actuation.control_rate': float(rate),
        'actuation.encoder_rate': float(rate),
    }


def robot_params(params: Dict[str, Any]) -> Dict[str, Any]:
    """Return the ``robot.*`` part of ``params`` (what the kinematics node reads)."""
    return {k: v for k, v in params.items() if k.startswith('robot.')}


def actuation_params(params: Dict[str, Any]) -> Dict[str, Any]:
    """Return what the actuator node reads: ``actuation.*`` and ``robot.cable_names``."""
    return {k: v for k, v in params.items()
            if k.startswith('actuation.') or k == 'robot.cable_names'}


def make_executor(kind: str, context):
    """Return an rclpy executor: ``single`` (SingleThreadedExecutor) or ``events``."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor(context=context)


class Spinner:
    """Spin an executor on a thread with ``spin_once`` until :meth:`stop`.

    ``EventsExecutor.shutdown`` from another thread while its ``spin()`` runs never returns
    (Jazzy 7.1): a loop of ``spin_once`` with a flag stops every executor the same way.
    """

    def __init__(self, executor, name: str = 'spin') -> None:
        self.executor = executor
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name=name)
        self._thread.start()

    def _run(self) -> None:
        spin_once, stop = self.executor.spin_once, self._stop
        while not stop.is_set():
            try:
                spin_once(timeout_sec=0.1)
            except Exception:  # noqa: B902 - the context went away: the spin is over
                if stop.is_set():
                    return
                raise

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.executor.shutdown()


# --- host processes ---------------------------------------------------------------------------


class Sniffer:
    """A second bus on a virtual channel: every frame's send time, id and data."""

    def __init__(self, channel: str) -> None:
        import can
        self.bus = can.Bus(interface='virtual', channel=channel, receive_own_messages=False)
        self.frames: List[Tuple[float, int, bytes]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name='sniffer')
        self._thread.start()

    def _run(self) -> None:
        append, recv = self.frames.append, self.bus.recv
        while not self._stop.is_set():
            msg = recv(0.1)
            if msg is not None:
                append((msg.timestamp, msg.arbitration_id, bytes(msg.data)))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.bus.shutdown()

    def records(self) -> Dict[str, List[list]]:
        """Return setpoints and encoder estimates: ``[send time [s], node id, value]``.

        A setpoint's value is its position as raw float32 turns (what the probe's command
        key is), an encoder estimate's the position in rad as the actuator decodes it.
        """
        from cdsm_ros.actuation.protocols import odrive
        setpoints, encoders = [], []
        for stamp, arbitration_id, data in self.frames:
            node, cmd = odrive.split_id(arbitration_id)
            if cmd == odrive.Cmd.SET_INPUT_POS and len(data) >= 4:
                setpoints.append([stamp, node, struct.unpack_from('<f', data)[0]])
            elif cmd == odrive.Cmd.GET_ENCODER_ESTIMATES and len(data) == 8:
                msg = odrive.encode(node, odrive.EncoderEstimates())
                msg.data = bytearray(data)
                _, frame = odrive.decode(msg)
                encoders.append([stamp, node, frame.position])
        return {'setpoints': setpoints, 'encoders': encoders}


class Relay:
    """JointState in (``relay_in``), PoseStamped out (``relay_out``), the stamp copied."""

    def __init__(self, context) -> None:
        from geometry_msgs.msg import PoseStamped
        from rclpy.node import Node
        from sensor_msgs.msg import JointState
        self.node = Node('bench_relay', context=context)
        self._msg = PoseStamped
        self._pub = self.node.create_publisher(PoseStamped, 'relay_out', 10)
        self.node.create_subscription(JointState, 'relay_in', self._on_in, 10)

    def _on_in(self, msg) -> None:
        out = self._msg()
        out.header = msg.header
        out.pose.position.x = msg.position[0] if msg.position else 0.0
        self._pub.publish(out)


def profile_threads() -> Dict[str, Any]:
    """Profile every thread started from now on (cProfile, one profiler per thread)."""
    import cProfile
    profiles: Dict[str, Any] = {}

    def start(frame, event, arg) -> None:
        profile = cProfile.Profile()
        profiles[threading.current_thread().name] = profile
        profile.enable()                # replaces this hook in this thread
    threading.setprofile(start)
    return profiles


def write_profiles(profiles: Dict[str, Any], folder: str, role: str) -> None:
    """Write each thread's profile: the top functions by own time and by cumulative time."""
    import io
    import pstats
    for name, profile in profiles.items():
        out = io.StringIO()
        try:
            stats = pstats.Stats(profile, stream=out)
        except TypeError:               # the thread never ran a profiled call
            continue
        stats.sort_stats('tottime').print_stats(20)
        stats.sort_stats('cumulative').print_stats(30)
        safe = ''.join(c if c.isalnum() else '_' for c in name)[:40]
        Path(folder, f'{role}_{safe}.txt').write_text(out.getvalue())


def _host(args) -> int:
    """Run one host process (``--role``) until 'stop' on stdin; answer 'stats' lines."""
    import rclpy
    profiles = profile_threads() if args.profile else None
    from rclpy.context import Context
    from cdsm_ros.ros.runtime import init
    params = json.loads(args.params) if args.params else {}
    context = Context()
    init([], context)
    nodes: List[Any] = []
    sniffer = None
    executors = []
    actuators = []
    arrivals: List[Tuple[float, float]] = []
    try:
        if args.role == 'relay':
            nodes.append(Relay(context).node)
        if args.role in ('actuator', 'suite'):
            from cdsm_ros.ros.actuator_node import ActuatorNode
            from rclpy.parameter import Parameter
            arrivals = record_arrivals(ActuatorNode)
            node = ActuatorNode(context=context, namespace=args.namespace,
                                parameter_overrides=[Parameter(k, value=v) for k, v in
                                                     actuation_params(params).items()])
            nodes.append(node)
            actuators.append(node)
            # Last on the channel: the virtual bus copies each frame to its buses in the
            # order they opened, so the sniffer delays no frame to the drives or the host.
            sniffer = Sniffer(params['actuation.channel'])
        if args.role in ('kinematics', 'suite'):
            from cdsm_ros.ros.kinematics_node import KinematicsNode
            from rclpy.parameter import Parameter
            nodes.append(KinematicsNode(
                context=context, namespace=args.namespace,
                parameter_overrides=[Parameter(k, value=v)
                                     for k, v in robot_params(params).items()]))
        for node in nodes:
            executor = make_executor(args.executor, context)
            executor.add_node(node)
            executors.append(Spinner(executor, node.get_name()))
        _say({'ready': True, 'pid': os.getpid()})
        started = (time.monotonic(), time.process_time())
        marks = [0] * len(actuators)
        for line in sys.stdin:
            what = line.strip()
            if what == 'stats':
                _say({'stats': [_actuator_stats(a) for a in actuators]})
            elif what == 'mark':                # the control ticks from here on: 'periods'
                marks = [a.controller.status().ticks for a in actuators]
                _say({'marked': True})
            elif what == 'periods':
                _say({'periods': [a.controller.recent_periods(
                    a.controller.status().ticks - mark).tolist()
                    for a, mark in zip(actuators, marks)]})
            elif what == 'stop':
                break
        out: Dict[str, Any] = {
            'actuators': [_actuator_stats(a) for a in actuators],
            # The whole process while serving (all its threads, DDS's included).
            'cpu_fraction_of_core': round((time.process_time() - started[1])
                                          / (time.monotonic() - started[0]), 3)}
        for spinner in executors:
            spinner.stop()
        executors = []
        for a in actuators:
            out.setdefault('control_periods', []).append(
                a.controller.recent_periods().tolist())
    finally:
        for spinner in executors:
            spinner.stop()
        for node in reversed(nodes):
            node.destroy_node()
        if sniffer is not None:
            sniffer.close()
        rclpy.try_shutdown(context=context)
    if sniffer is not None:
        out.update(sniffer.records())
        out['arrivals'] = arrivals
    if profiles is not None:
        write_profiles(profiles, args.profile, args.role + (args.namespace or ''))
    Path(args.out).write_text(json.dumps(out))
    _say({'done': True})
    return 0


def thread_cpu() -> Dict[str, float]:
    """CPU seconds of each thread of this process (Python threads by name, the rest summed)."""
    names = {t.native_id: t.name for t in threading.enumerate()}
    tick = os.sysconf('SC_CLK_TCK')
    out: Dict[str, float] = {}
    for tid in os.listdir('/proc/self/task'):
        try:
            fields = Path(f'/proc/self/task/{tid}/stat').read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        name = names.get(int(tid), 'other (DDS, rcl)')
        out[name] = out.get(name, 0.0) + (int(fields[11]) + int(fields[12])) / tick
    return out


def record_arrivals(node_class) -> List[Tuple[float, float]]:
    """Note each command's arrival in the actuator's callback: (time [s], first value)."""
    arrivals: List[Tuple[float, float]] = []
    for name in ('_on_motor_command', '_on_length_command'):
        original = getattr(node_class, name)

        def noted(self, msg, original=original) -> None:
            arrivals.append((time.time(), msg.data[0] if len(msg.data) else math.nan))
            original(self, msg)
        setattr(node_class, name, noted)
    return arrivals


def _actuator_stats(node) -> Dict[str, Any]:
    stats = node.bus.stats()
    return {'accepted': node.accepted_commands, 'refused': node.refused_commands,
            'tx_frames': stats.tx_frames, 'rx_frames': stats.rx_frames,
            'state': node.controller.status().state.value,
            'time': time.time(), 'cpu': thread_cpu()}


def _say(obj: Dict[str, Any]) -> None:
    sys.stdout.write('@@' + json.dumps(obj) + '\n')
    sys.stdout.flush()


class HostProcess:
    """A host process run by the benchmark, spoken to over its stdin and stdout."""

    def __init__(self, role: str, executor: str, params: Dict[str, Any], env: Dict[str, str],
                 namespace: str = '') -> None:
        self.role = role
        self.out = Path(tempfile.mkstemp(prefix=f'bench_paths_{role}_', suffix='.json')[1])
        cmd = [sys.executable, str(Path(__file__).resolve()), '--role', role,
               '--executor', executor, '--params', json.dumps(params), '--out', str(self.out),
               '--namespace', namespace]
        if PROFILE_DIR:
            cmd += ['--profile', PROFILE_DIR]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     env=env, text=True, bufsize=1)

    def read(self, key: str, timeout: float) -> Dict[str, Any]:
        """Return the next protocol line holding ``key`` (other output is ignored)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            ready, _, _ = select.select([self.proc.stdout], [], [], 0.1)
            if not ready:
                if self.proc.poll() is not None:
                    break
                continue
            line = self.proc.stdout.readline()
            if not line:
                break
            if line.startswith('@@'):
                obj = json.loads(line[2:])
                if key in obj:
                    return obj
        raise RuntimeError(f'host {self.role}: no {key!r} within {timeout} s '
                           f'(exit status {self.proc.poll()})')

    def ask(self, what: str, key: str, timeout: float = 10.0) -> Dict[str, Any]:
        self.proc.stdin.write(what + '\n')
        self.proc.stdin.flush()
        return self.read(key, timeout)

    def stop(self) -> Dict[str, Any]:
        try:
            self.ask('stop', 'done', 30.0)
            return json.loads(self.out.read_text())
        finally:
            self.kill()

    def kill(self) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.stdin.close()
            except OSError:
                pass
            try:
                self.proc.wait(10.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5.0)
        self.out.unlink(missing_ok=True)


# --- the probe --------------------------------------------------------------------------------


class Probe:
    """The measuring node (EventsExecutor on a thread): command publisher, state recorder."""

    def __init__(self, context, namespaces: Sequence[str], stages: bool = False) -> None:
        from geometry_msgs.msg import PoseStamped
        from rclpy.node import Node
        from rclpy.qos import QoSProfile
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        self.node = Node(f'bench_probe_{uuid.uuid4().hex[:8]}', context=context)
        depth = QoSProfile(depth=1000)
        self.records: Dict[str, Dict[str, list]] = {}
        self.pubs: Dict[str, Dict[str, Any]] = {}
        self.Float64MultiArray = Float64MultiArray
        self.JointState = JointState
        for ns in namespaces:
            rec: Dict[str, list] = {'motor_states': [], 'cable_lengths': [], 'tip_pose': []}
            self.records[ns] = rec
            base = f'/{ns}/' if ns else '/'
            self.node.create_subscription(JointState, base + 'motor_states',
                                          self._joint(rec['motor_states']), depth)
            if stages:      # a second reader of cable_lengths: it slows the kinematics' copy
                self.node.create_subscription(JointState, base + 'cable_lengths',
                                              self._joint(rec['cable_lengths']), depth)
            self.node.create_subscription(PoseStamped, base + 'tip_pose',
                                          self._stamped(rec['tip_pose']), depth)
            self.pubs[ns] = {t: self.node.create_publisher(Float64MultiArray, base + t, 10)
                             for t in ('motor_commands', 'cable_length_commands')}
        self.relay: list = []
        self.relay_pub = self.node.create_publisher(JointState, '/relay_in', 10)
        self.node.create_subscription(PoseStamped, '/relay_out', self._stamped(self.relay),
                                      depth)
        executor = make_executor('events', context)
        executor.add_node(self.node)
        self._spinner = Spinner(executor, 'probe')

    @staticmethod
    def _joint(out: list) -> Callable:
        def on(msg) -> None:
            out.append((time.time(), msg.header.stamp.sec, msg.header.stamp.nanosec,
                        tuple(msg.position)))
        return on

    @staticmethod
    def _stamped(out: list) -> Callable:
        def on(msg) -> None:
            out.append((time.time(), msg.header.stamp.sec, msg.header.stamp.nanosec))
        return on

    def close(self) -> None:
        self._spinner.stop()
        self.node.destroy_node()


def wait_for(condition: Callable[[], bool], timeout: float, what: str) -> None:
    """Poll ``condition`` every 10 ms until true; raise at the deadline."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise RuntimeError(f'{what}: not within {timeout} s')
        time.sleep(0.01)


def paced(rate: float, seconds: float, step: Callable[[int, float], None]) -> int:
    """Call ``step(i, t)`` at ``rate`` Hz for ``seconds`` (no catch-up burst); return count."""
    period = 1.0 / rate
    start = time.perf_counter()
    next_at, i = start, 0
    end = start + seconds
    while next_at < end:
        delay = next_at - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        step(i, (next_at - start) / seconds)
        i += 1
        next_at += period
        now = time.perf_counter()
        if next_at < now - period:      # fell behind by more than a period: skip ahead
            next_at = now
    return i


def turns_key(rad: float) -> float:
    """Return the raw float32 turns a setpoint frame carries for ``rad`` (a command's key)."""
    return float(np.float32(rad / TWO_PI))


# --- statistics -------------------------------------------------------------------------------


def percentiles(values: Sequence[float]) -> Dict[str, Optional[float]]:
    """p50 and p99 of ``values`` [s] in microseconds (None: no value)."""
    if len(values) == 0:
        return {'p50_us': None, 'p99_us': None, 'n': 0}
    arr = np.asarray(values) * 1e6
    return {'p50_us': round(float(np.percentile(arr, 50)), 1),
            'p99_us': round(float(np.percentile(arr, 99)), 1), 'n': int(arr.size)}


def _stamp(sec: int, nanosec: int) -> float:
    return sec + 1e-9 * nanosec


def relay_figures(sent: List[float], got: list) -> Dict[str, Any]:
    """Relay latency: the answer's receipt minus its publish time (carried in the stamp)."""
    lat = [recv - _stamp(s, n) for recv, s, n in got]
    return {'published': len(sent), 'answered': len(got),
            'lost': len(sent) - len(got), 'latency': percentiles(lat)}


def command_figures(sent: List[Tuple[float, float, float]], setpoints: List[list],
                    node_id: int, received: int, rate: float, control_rate: float,
                    arrivals: Sequence[Tuple[float, float]] = ()) -> Dict[str, Any]:
    """Match each command (publish time, key) to the first setpoint frame carrying it.

    Parameters
    ----------
    sent : list of (float, float, float)
        Publish time [s], the float32 turns of motor 1 and the value published for it, per
        command in order.
    arrivals : sequence of (float, float)
        When the actuator's callback got each command [s], and its first value.
    setpoints : list of [float, int, float]
        Sniffed Set_Input_Pos frames: send time [s], node id, float32 turns.
    node_id : int
        The node id of motor 1.
    received : int
        Commands the actuator counted (accepted + refused) in the window; with
        ``arrivals``, the commands its callback saw are counted instead (the window's
        lead-in excluded).
    rate, control_rate : float
        Command and control rates [Hz].
    """
    first: Dict[float, float] = {}
    t0 = sent[0][0] if sent else 0.0
    t1 = sent[-1][0] + 0.2 if sent else 0.0
    frames = 0
    for stamp, node, value in setpoints:
        if node != node_id or not t0 <= stamp <= t1:
            continue
        frames += 1
        first.setdefault(value, stamp)
    arrived = {value: t for t, value in arrivals if t0 - 0.1 <= t <= t1}
    lat, carried, transport, handling = [], 0, [], []
    superseded_gaps = []
    previous = None
    for pub, key, value in sent:
        stamp = first.get(key)
        got = arrived.get(value)
        if got is not None:
            transport.append(got - pub)
        if stamp is not None and stamp >= pub:
            carried += 1
            lat.append(stamp - pub)
            if got is not None:
                handling.append(stamp - got)
        elif got is not None and previous is not None:
            superseded_gaps.append(got - previous)
        if got is not None:
            previous = got
    span = sent[-1][0] - sent[0][0] if len(sent) > 1 else float('nan')
    published = len(sent)
    if arrivals:                        # what the callback saw, else the node's counters
        received = sum(1 for _, _, value in sent if value in arrived)
    return {
        'command_rate_hz': rate, 'control_rate_hz': control_rate,
        'published': published,
        'published_rate_hz': round((published - 1) / span, 1) if span > 0 else None,
        'carried': carried, 'carried_rate_hz': round(carried / span, 1) if span > 0 else None,
        'lost_before_actuator': published - received,
        'superseded': received - carried,
        'no_frame': published - carried,
        'setpoint_frames_motor_1': frames,
        'latency_publish_to_first_frame': percentiles(lat),
        # The two parts: DDS and the executor, then the callback and the control loop.
        'latency_publish_to_callback': percentiles(transport),
        'latency_callback_to_first_frame': percentiles(handling),
        # A superseded command came this soon after the one before it (at the actuator).
        'superseded_arrival_gap': percentiles(superseded_gaps),
    }


def sensing_figures(encoders: List[list], rec: Dict[str, list], node_ids: Sequence[int],
                    t0: float, t1: float) -> Dict[str, Any]:
    """Match states to the encoder frames they carry, tip poses to their states.

    Encoder samples: per motor, runs of equal consecutive values count once (a drive at
    rest repeats itself). A ``motor_states`` message carries, per motor, the latest frame
    with its value sent before the message's stamp; its latency is counted from the newest
    of those frames.
    """
    per_node: Dict[int, Dict[float, List[float]]] = {n: {} for n in node_ids}
    samples: Dict[int, List[float]] = {n: [] for n in node_ids}
    last: Dict[int, Optional[float]] = dict.fromkeys(node_ids)
    for stamp, node, value in encoders:
        if node not in per_node or not t0 - 0.1 <= stamp <= t1:
            continue
        per_node[node].setdefault(value, []).append(stamp)
        if value != last[node]:
            samples[node].append(value)
            last[node] = value
    published: Dict[int, set] = {n: set() for n in node_ids}
    newest: Dict[Tuple[int, int], float] = {}
    lat_states = []
    states = [r for r in rec['motor_states'] if t0 <= r[0] <= t1]
    for recv, sec, nsec, positions in states:
        stamp = _stamp(sec, nsec)
        if len(positions) != len(node_ids):
            continue
        times = []
        for node, value in zip(node_ids, positions):
            published[node].add(value)
            cands = [t for t in per_node[node].get(value, ()) if t <= stamp + 1e-3]
            if cands:
                times.append(max(cands))
        if len(times) == len(node_ids):
            newest[(sec, nsec)] = max(times)
            lat_states.append(recv - max(times))
    # Samples sent in the window, but for the last 50 ms (still on their way at its end).
    lost = sum(1 for n in node_ids for v in samples[n]
               if v not in published[n] and t0 <= per_node[n][v][0] <= t1 - 0.05)
    total = sum(1 for n in node_ids for v in samples[n]
                if t0 <= per_node[n][v][0] <= t1 - 0.05)

    def stage(records) -> Tuple[list, int]:
        lat, unmatched = [], 0
        for r in records:
            frame = newest.get((r[1], r[2]))
            if frame is None:
                unmatched += 1
            else:
                lat.append(r[0] - frame)
        return lat, unmatched

    cables = [r for r in rec['cable_lengths'] if t0 <= r[0] <= t1]
    tips = [r for r in rec['tip_pose'] if t0 <= r[0] <= t1]
    lat_cables, _ = stage(cables)
    lat_tips, _ = stage(tips)
    tip_stamps = {(r[1], r[2]) for r in tips}
    span = t1 - t0
    return {
        'encoder_samples': total, 'encoder_samples_lost': lost,
        'motor_states': len(states), 'motor_states_rate_hz': round(len(states) / span, 1),
        'tip_poses': len(tips), 'tip_pose_stamps': len({(r[1], r[2]) for r in tips}),
        'tip_pose_rate_hz': round(len(tips) / span, 1),
        # The last 50 ms: their tip poses may arrive after the window.
        'motor_states_without_tip_pose': sum(1 for r in states if (r[1], r[2]) not in
                                             tip_stamps and r[0] <= t1 - 0.05),
        'latency_frame_to_motor_states': percentiles(lat_states),
        'latency_frame_to_cable_lengths': percentiles(lat_cables),
        'latency_frame_to_tip_pose': percentiles(lat_tips),
    }


# --- runs -------------------------------------------------------------------------------------


def _env(domain: int) -> Dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONDONTWRITEBYTECODE='1', RCUTILS_COLORIZED_OUTPUT='0')
    env.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    repo = str(Path(__file__).resolve().parent.parent)
    env['PYTHONPATH'] = repo + os.pathsep + env.get('PYTHONPATH', '')
    return env


def run_relay(probe: Probe, executor: str, env, rate: float, seconds: float) -> Dict[str, Any]:
    """Measure the relay under ``executor`` at ``rate`` Hz for ``seconds``."""
    host = HostProcess('relay', executor, {}, env)
    try:
        host.read('ready', READY_TIMEOUT)
        wait_for(lambda: probe.relay_pub.get_subscription_count() > 0, 30, 'relay discovery')
        msg = probe.JointState(name=['a'], position=[0.0])
        sent: List[float] = []

        def step(i: int, frac: float) -> None:
            t = time.time()
            msg.header.stamp.sec = int(t)
            msg.header.stamp.nanosec = int((t - int(t)) * 1e9)
            sent.append(t)
            probe.relay_pub.publish(msg)
        paced(rate, 0.5, step)                  # warm-up: discovery of the answer
        time.sleep(0.2)
        sent.clear()
        probe.relay.clear()
        paced(rate, seconds, step)
        time.sleep(0.3)
        result = relay_figures(sent, list(probe.relay))
        result.update(executor=executor, rate_hz=rate)
        return result
    finally:
        host.stop()


def run_kinematics_relay(probe: Probe, executor: str, env, rate: float,
                         seconds: float) -> Dict[str, Any]:
    """Measure the kinematics node alone: cable_lengths from the probe -> tip_pose.

    The sensing path's last stage, as a relay: compare it with the bare relay.
    """
    ns = 'kin'
    params = suite_params(3, rate, 'unused')
    host = HostProcess('kinematics', executor, params, env, ns)
    try:
        host.read('ready', READY_TIMEOUT)
        pub = probe.node.create_publisher(probe.JointState, f'/{ns}/cable_lengths', 10)
        wait_for(lambda: pub.get_subscription_count() > 0, 30, 'kinematics discovery')
        msg = probe.JointState(name=['cable_1', 'cable_2', 'cable_3'])
        sent: List[float] = []
        tips = probe.records[ns]['tip_pose']

        def step(i: int, frac: float) -> None:
            msg.position = [REST - 0.002 + 0.004 * frac, REST, REST + 0.001]
            t = time.time()
            msg.header.stamp.sec = int(t)
            msg.header.stamp.nanosec = int((t - int(t)) * 1e9)
            sent.append(t)
            pub.publish(msg)
        paced(rate, 0.5, step)
        time.sleep(0.2)
        sent.clear()
        tips.clear()
        paced(rate, seconds, step)
        time.sleep(0.3)
        result = relay_figures(sent, list(tips))
        result.update(executor=executor, rate_hz=rate)
        probe.node.destroy_publisher(pub)
        return result
    finally:
        host.stop()


class Suite:
    """One suite's host processes (actuator with simulator and sniffer; kinematics)."""

    def __init__(self, motors: int, rate: float, executor: str, layout: str, env,
                 namespace: str = '', overrides: Optional[Dict[str, Any]] = None) -> None:
        self.motors, self.rate, self.namespace = motors, rate, namespace
        self.params = {**suite_params(motors, rate, f'bench_{uuid.uuid4().hex}'),
                       **(overrides or {})}
        self.hosts: List[HostProcess] = []
        if layout == 'threads':
            self.actuator = HostProcess('suite', executor, self.params, env, namespace)
            self.hosts.append(self.actuator)
        else:
            self.actuator = HostProcess('actuator', executor, self.params, env, namespace)
            self.hosts = [self.actuator, HostProcess('kinematics', executor, self.params, env,
                                                     namespace)]
        from cdsm_ros.actuation.spool import SpoolMapping
        # The spool of suite_params: turns a cable length command into motor 1's key.
        p = {k.split('.', 1)[1]: np.asarray(v, float) for k, v in self.params.items()
             if k.startswith('actuation.') and k.split('.', 1)[1] in (
                 'spool_radius', 'winding_sign', 'rest_length', 'zero_angle', 'angle_min',
                 'angle_max')}
        self.spool = SpoolMapping(radius=p['spool_radius'], winding_sign=p['winding_sign'],
                                  rest_length=p['rest_length'], zero_angle=p['zero_angle'],
                                  angle_min=p['angle_min'], angle_max=p['angle_max'],
                                  names=tuple(self.params['actuation.motor_names']))

    def ready(self) -> None:
        for host in self.hosts:
            host.read('ready', READY_TIMEOUT)

    def stats(self) -> Dict[str, Any]:
        return self.actuator.ask('stats', 'stats')['stats'][0]

    def stop(self) -> Dict[str, Any]:
        """Stop the hosts; return the actuator's data, with each host's CPU share."""
        out: Dict[str, Any] = {}
        cpu = {}
        for host in self.hosts:
            data = host.stop()
            cpu[host.role] = data.get('cpu_fraction_of_core')
            if host is self.actuator:
                out = data
        out['process_cpu_fraction_of_core'] = cpu
        return out

    def kill(self) -> None:
        for host in self.hosts:
            host.kill()


def command_values(motors: int, frac: float, topic: str) -> List[float]:
    """Commands of a ramp at ``frac`` (0..1) of a window: motor angles [rad] or lengths [m]."""
    if topic == 'cable_length_commands':
        return [REST * (1 + k // 3) - 0.004 + LENGTH_RAMP * frac + 0.0002 * k
                for k in range(motors)]
    return [-0.5 + RAMP * frac + 0.05 * k for k in range(motors)]


def live(probe: Probe, suites: List[Suite]) -> None:
    """Wait until every suite answers: commands discovered, tip poses, drives enabled."""
    for suite in suites:
        suite.ready()
    for suite in suites:
        ns = suite.namespace
        wait_for(lambda: all(p.get_subscription_count() > 0
                             for p in probe.pubs[ns].values()), 30, 'command discovery')
        wait_for(lambda: len(probe.records[ns]['tip_pose']) > 10, 30, 'tip_pose')
        wait_for(lambda: suite.stats()['state'] == 'enabled', 30, 'drives enabled')
        base = f'/{ns}/' if ns else '/'
        for topic in ('motor_states', 'tip_pose'):
            # The graph can lag the messages (0 publishers of a topic just heard from).
            wait_for(lambda: probe.node.count_publishers(base + topic) > 0, 10,
                     f'the publisher of {base + topic} in the graph')
            count = probe.node.count_publishers(base + topic)
            if count != 1:
                raise RuntimeError(f'{count} publishers of {base + topic} in this ROS domain: '
                                   'another run shares it')


def run_suites(probe: Probe, suites: List[Suite], rates: Sequence[float], seconds: float,
               length_window: bool) -> Dict[str, Any]:
    """Run the command windows on every suite at once and return the raw figures."""
    live(probe, suites)
    windows = [('motor_commands', r) for r in rates]
    if length_window:
        windows.append(('cable_length_commands', suites[0].rate))
    plan = []
    for topic, rate in windows:
        sent: Dict[str, List[Tuple[float, float, float]]] = {s.namespace: [] for s in suites}
        before = {s.namespace: s.stats() for s in suites}
        msgs = {s.namespace: probe.Float64MultiArray() for s in suites}

        lead = LEAD * rate

        def step(i: int, frac: float, topic=topic, sent=sent, msgs=msgs, lead=lead) -> None:
            for suite in suites:
                values = command_values(suite.motors, frac, topic)
                key = turns_key(values[0] if topic == 'motor_commands' else
                                float(suite.spool.angles_for_lengths(values)[0]))
                msg = msgs[suite.namespace]
                msg.data = values
                t = time.time()
                probe.pubs[suite.namespace][topic].publish(msg)
                if i >= lead:
                    sent[suite.namespace].append((t, key, values[0]))
        paced(rate, LEAD + seconds, step)
        t1 = time.time()
        t0 = t1 - seconds
        time.sleep(0.2)
        after = {s.namespace: s.stats() for s in suites}
        plan.append({'topic': topic, 'rate': rate, 't0': t0, 't1': t1, 'sent': sent,
                     'before': before, 'after': after})
        # Back to the ramp's start, then let the drives settle there.
        for suite in suites:
            probe.pubs[suite.namespace]['motor_commands'].publish(
                probe.Float64MultiArray(data=command_values(suite.motors, 0.0,
                                                            'motor_commands')))
        time.sleep(SETTLE)
    data = {s.namespace: s.stop() for s in suites}
    return {'plan': plan, 'data': data}


def period_figures(periods: Sequence[float], rate: float) -> Optional[Dict[str, Any]]:
    """Control periods [s] over the nominal ``1 / rate``: p50, p99, max, and their count."""
    arr = np.asarray(periods, dtype=float) * rate
    if arr.size == 0:
        return None
    return {'p50_over_nominal': round(float(np.percentile(arr, 50)), 3),
            'p99_over_nominal': round(float(np.percentile(arr, 99)), 3),
            'max_over_nominal': round(float(arr.max()), 3), 'periods': int(arr.size)}


def run_trial(probe: Probe, executor: str, env, rate: float, trial: Path,
              priority: int = 0) -> Dict[str, Any]:
    """Play ``trial`` with ``cdsm trial --record`` (its own process) on a 3-motor suite.

    ``priority``: the actuator's ``actuation.thread_priority`` (0: normal scheduling).
    Reported: the control loop's periods during the trial (the actuator's own thread), the
    setpoint frames per second, and the sensing path meanwhile.
    """
    suite = Suite(3, rate, executor, 'processes', env,
                  overrides={'actuation.thread_priority': priority})
    try:
        live(probe, [suite])
        suite.actuator.ask('mark', 'marked')
        cdsm = Path(sys.executable).parent / 'cdsm'
        with tempfile.TemporaryDirectory(prefix='bench_paths_trial_') as folder:
            t0 = time.time()
            done = subprocess.run([str(cdsm), 'trial', str(trial), '--record',
                                   str(Path(folder) / 'bag'), '--rate', f'{rate:g}'],
                                  env=env, capture_output=True, text=True, timeout=180)
            t1 = time.time()
        periods = suite.actuator.ask('periods', 'periods', 30.0)['periods'][0]
        data = suite.stop()
    finally:
        suite.kill()
    ids = suite.params['actuation.node_ids']
    # The trial waits for the actuator and ramps from where the drives are: its first
    # second is not counted.
    frames = [f for f in data['setpoints'] if f[1] == ids[0] and t0 + 1.0 <= f[0] <= t1]
    control = period_figures(periods, rate)
    return {
        'trial': trial.name, 'rate_hz': rate, 'executor': executor,
        'thread_priority': priority,
        'exit_status': done.returncode, 'seconds': round(t1 - t0, 2),
        'stderr_tail': done.stderr.strip().splitlines()[-2:],
        'setpoint_frames_per_s_motor_1': round(len(frames) / max(t1 - t0 - 1.0, 1e-9), 1),
        'control_period': control,
        'control_p99_within_1.5x': bool(control and control['p99_over_nominal'] <= 1.5),
        'sensing': sensing_figures(data['encoders'], probe.records[''], ids, t0 + 1.0, t1),
    }


def suite_figures(raw: Dict[str, Any], suites: List[Suite], probe: Probe) -> Dict[str, Any]:
    """Figures per suite and window from :func:`run_suites`' raw data."""
    out: Dict[str, Any] = {}
    for suite in suites:
        ns = suite.namespace
        data = raw['data'][ns]
        ids = suite.params['actuation.node_ids']
        windows = []
        for w in raw['plan']:
            before, after = w['before'][ns], w['after'][ns]
            received = (after['accepted'] + after['refused']
                        - before['accepted'] - before['refused'])
            fig = command_figures(w['sent'][ns], data['setpoints'], ids[0], received,
                                  w['rate'], suite.rate, data.get('arrivals', ()))
            fig['topic'] = w['topic']
            fig['refused'] = after['refused'] - before['refused']
            span = after['time'] - before['time']
            fig['actuator_process_cpu'] = {
                name: round((after['cpu'].get(name, 0.0) - before['cpu'].get(name, 0.0))
                            / span, 3) for name in after['cpu']}
            fig['sensing'] = sensing_figures(data['encoders'], probe.records[ns], ids,
                                             w['t0'], w['t1'])
            windows.append(fig)
        out[ns or '/'] = {
            'motors': suite.motors, 'control_rate_hz': suite.rate,
            'encoder_rate_hz': suite.rate, 'windows': windows,
            'control_period': period_figures(data.get('control_periods', [[]])[0],
                                             suite.rate),
            # Each process over its whole life (all windows): what the suite asks of the CPU.
            'process_cpu_fraction_of_core': data.get('process_cpu_fraction_of_core'),
        }
    return out


def goals(result: Dict[str, Any]) -> Dict[str, Any]:
    """Check the goals of issue 12 against the figures, each with its numbers."""
    relay = result.get('relay', {}).get('events')
    relay_p50 = relay['latency']['p50_us'] if relay else None
    out: Dict[str, Any] = {'relay_events_p50_us': relay_p50, 'ratio_limit': GOAL_RATIO}
    verdicts: List[str] = []
    for name, config in result.get('configs', {}).items():
        for layout_exec, suites in config.items():
            for ns, suite in suites.items():
                key = f'{name}/{layout_exec}/{ns}'
                rate = suite['control_rate_hz']
                at_rate = [w for w in suite['windows'] if w['command_rate_hz'] == rate
                           and w['topic'] == 'motor_commands']
                if not at_rate:
                    continue
                w = at_rate[0]
                s = w['sensing']
                entry = {
                    'rate_hz': rate, 'motors': suite['motors'],
                    'commands_no_frame': w['no_frame'],
                    'encoder_samples_lost': s['encoder_samples_lost'],
                    'motor_states_without_tip_pose': s['motor_states_without_tip_pose'],
                    'command_p50_us': w['latency_publish_to_first_frame']['p50_us'],
                    'sensing_p50_us': s['latency_frame_to_tip_pose']['p50_us'],
                }
                entry['sustained_no_loss'] = (w['no_frame'] == 0
                                              and s['encoder_samples_lost'] == 0
                                              and s['motor_states_without_tip_pose'] == 0)
                if relay_p50:
                    for path in ('command', 'sensing'):
                        p50 = entry[f'{path}_p50_us']
                        entry[f'{path}_over_relay'] = (round(p50 / relay_p50, 2)
                                                       if p50 is not None else None)
                    entry['p50_within_3x_relay'] = all(
                        entry[f'{p}_over_relay'] is not None
                        and entry[f'{p}_over_relay'] <= GOAL_RATIO
                        for p in ('command', 'sensing'))
                entry['goal_met'] = bool(entry['sustained_no_loss']
                                         and entry.get('p50_within_3x_relay', False))
                out[key] = entry
                verdicts.append(_verdict(key, entry))
    for kind, trial in result.get('trial', {}).items():
        control = trial['control_period'] or {}
        verdicts.append(
            f'trial/{kind} at {trial["rate_hz"]:g} Hz: control period p99 '
            f'{control.get("p99_over_nominal")} x nominal (<= 1.5): '
            + ('met' if trial['control_p99_within_1.5x'] else 'MISSED'))
    out['verdicts'] = verdicts
    return out


def _verdict(key: str, entry: Dict[str, Any]) -> str:
    """One line per configuration: each goal, its numbers, met or MISSED."""
    def mark(ok: bool) -> str:
        return 'met' if ok else 'MISSED'
    parts = [f'{key} at {entry["rate_hz"]:g} Hz: commands without a frame '
             f'{entry["commands_no_frame"]}, encoder samples lost '
             f'{entry["encoder_samples_lost"]}, states without a tip pose '
             f'{entry["motor_states_without_tip_pose"]}: {mark(entry["sustained_no_loss"])}']
    for path in ('command', 'sensing'):
        ratio = entry.get(f'{path}_over_relay')
        if f'{path}_over_relay' not in entry:       # --only without relay: nothing to judge
            parts.append(f'{path} p50 {entry[f"{path}_p50_us"]} us (no relay in this run: '
                         'not judged)')
            continue
        parts.append(f'{path} p50 {entry[f"{path}_p50_us"]} us = {ratio} x relay (<= '
                     f'{GOAL_RATIO:g}): {mark(ratio is not None and ratio <= GOAL_RATIO)}')
    return '; '.join(parts)


def main(argv=None) -> dict:
    """Run the benchmark (or, with ``--role``, one of its host processes)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=3.0, help='length of each window')
    parser.add_argument('--only', default='relay,kin,m3,m9,two,two200,trial',
                        help='subset: relay, kin (the kinematics node as a relay), m3 (3 '
                             'motors), m9 (9 motors), two (2 suites, 500 Hz), two200 (2 '
                             'suites, 200 Hz), trial (the control loop while cdsm trial '
                             '--record plays)')
    parser.add_argument('--rates', default='100,500,1000',
                        help='command rates [Hz]; each suite adds its own control rate')
    parser.add_argument('--executors', default='events,single',
                        help='host executors for m3 (the others use the first; every rate '
                             'for the first, the control rate for the others)')
    parser.add_argument('--layout', default='processes', choices=('processes', 'threads'))
    parser.add_argument('--trial', default=str(TRIAL),
                        help='trial of the "trial" subset (cdsm trial --record, 500 Hz)')
    parser.add_argument('--relay-rate', type=float, default=500.0)
    parser.add_argument('--output', help='also write the JSON here')
    parser.add_argument('--stages', action='store_true',
                        help='also subscribe cable_lengths (its latency; one more reader)')
    parser.add_argument('--profile', default='',
                        help='folder: every host process writes a cProfile of each of its '
                             'threads there (slows them down: figures not comparable)')
    parser.add_argument('--role', choices=ROLES, help=argparse.SUPPRESS)
    parser.add_argument('--executor', default='events', help=argparse.SUPPRESS)
    parser.add_argument('--params', default='', help=argparse.SUPPRESS)
    parser.add_argument('--out', help=argparse.SUPPRESS)
    parser.add_argument('--namespace', default='', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.role:
        raise SystemExit(_host(args))
    import rclpy
    from rclpy.context import Context
    from cdsm_ros.ros.runtime import init

    global PROFILE_DIR
    if args.profile:
        Path(args.profile).mkdir(parents=True, exist_ok=True)
        PROFILE_DIR = str(Path(args.profile).resolve())
    only = set(args.only.split(','))
    rates = [float(r) for r in args.rates.split(',') if r]
    executors = args.executors.split(',')
    # Above the test suite's domains (1..101, test/conftest.py): runs beside it never meet.
    domain = random.SystemRandom().randint(150, 230)
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env = _env(domain)
    context = Context()
    init([], context)
    namespaces = ['', 'arm1', 'arm2', 'kin']
    probe = Probe(context, namespaces, stages=args.stages)
    started = time.monotonic()
    result: Dict[str, Any] = {'seconds_per_window': args.seconds, 'layout': args.layout,
                              'load_average_1min_before': round(os.getloadavg()[0], 2),
                              'relay': {}, 'configs': {}}
    try:
        if 'relay' in only:
            for kind in ('single', 'events'):
                result['relay'][kind] = run_relay(probe, kind, env, args.relay_rate,
                                                  args.seconds)
        if 'trial' in only:
            result['trial'] = {
                f'{kind}{f"/fifo{priority}" if priority else ""}': run_trial(
                    probe, kind, env, CONFIGS['m3']['rate'], Path(args.trial), priority)
                for kind in executors[:1] for priority in (0, TRIAL_PRIORITY)}
            for rec in probe.records[''].values():
                rec.clear()
        if 'kin' in only:
            result['kinematics_relay'] = {
                kind: run_kinematics_relay(probe, kind, env, args.relay_rate, args.seconds)
                for kind in ('single', 'events')}
        for name in CONFIGS:
            if name not in only:
                continue
            config = CONFIGS[name]
            result['configs'][name] = {}
            for kind in (executors if name == 'm3' else executors[:1]):
                spaces = [''] if config['suites'] == 1 else ['arm1', 'arm2']
                suites = [Suite(config['motors'], config['rate'], kind, args.layout, env, ns)
                          for ns in spaces]
                try:
                    # Every rate for the first executor; the others at the control rate.
                    cmd_rates = sorted(set(rates) | {config['rate']})
                    if config['suites'] > 1 or kind != executors[0]:
                        cmd_rates = [config['rate']]
                    raw = run_suites(probe, suites, cmd_rates, args.seconds,
                                     length_window=name == 'm3' and kind == executors[0])
                    result['configs'][name][f'{args.layout}/{kind}'] = suite_figures(
                        raw, suites, probe)
                finally:
                    for suite in suites:
                        suite.kill()
                for ns in spaces:
                    for rec in probe.records[ns].values():
                        rec.clear()
    finally:
        probe.close()
        rclpy.try_shutdown(context=context)
    result['probe_cpu_fraction_of_core'] = round(
        time.process_time() / max(time.monotonic() - started, 1e-9), 3)
    result['goals'] = goals(result)
    result['load_average_1min_after'] = round(os.getloadavg()[0], 2)
    result['wall_seconds'] = round(time.monotonic() - started, 1)
    text = json.dumps(result, indent=2)
    print(text)
    if args.output:
        Path(args.output).write_text(text + '\n')
    return result


if __name__ == '__main__':
    main()
