"""Benchmark the MotorBus against plain python-can on the same virtual channel.

Two ratios, each against a baseline measured in the same run (no absolute thresholds):

- receive: frames/s through MotorBus (decode, state update under the lock) over frames/s
  through a bare ``can.Notifier`` with a counting listener;
- send: ``MotorBus.set_positions`` (encode three Set_Input_Pos, send with a timeout) over
  sending three pre-built frames with ``bus.send``.

Run: ``.venv/bin/python bench/bench_motor_bus.py [--frames N]``. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import threading
import time
import uuid

import can

from cdsm_ros.actuation.motor_bus import MotorBus
from cdsm_ros.actuation.protocols import odrive

IDS = (1, 2, 3)


class _Counter(can.Listener):
    def __init__(self, expected: int):
        self.count = 0
        self.expected = expected
        self.done = threading.Event()

    def on_message_received(self, msg: can.Message) -> None:
        self.count += 1
        if self.count >= self.expected:
            self.done.set()

    def on_error(self, exc: Exception) -> None:
        pass


def _frames(n: int):
    return [odrive.encode(IDS[i % 3], odrive.EncoderEstimates(0.001 * i, 0.0))
            for i in range(n)]


def _rx_rate(frames, make_receiver) -> float:
    channel = f'bench-{uuid.uuid4().hex}'
    sender = can.Bus(interface='virtual', channel=channel, receive_own_messages=False)
    done, count, close = make_receiver(channel, len(frames))
    try:
        t0 = time.perf_counter()
        for msg in frames:
            sender.send(msg)
        if not done(60.0):
            raise RuntimeError(f'only {count()} of {len(frames)} frames received')
        return len(frames) / (time.perf_counter() - t0)
    finally:
        close()
        sender.shutdown()


def _baseline_receiver(channel, n):
    bus = can.Bus(interface='virtual', channel=channel, receive_own_messages=False)
    counter = _Counter(n)
    notifier = can.Notifier(bus, [counter], timeout=0.05)

    def close():
        notifier.stop()
        bus.shutdown()
    return counter.done.wait, lambda: counter.count, close


def _motor_bus_receiver(channel, n):
    mb = MotorBus(IDS, interface='virtual', channel=channel, feedback_timeout=60.0)

    def done(timeout):
        deadline = time.perf_counter() + timeout
        while mb.stats().rx_frames < n:
            if time.perf_counter() > deadline:
                return False
            time.sleep(0.0005)
        return True

    def close():
        mb.bus.send = lambda msg, timeout=None: None  # nobody to idle: skip the close frames
        mb.close()
    return done, lambda: mb.stats().rx_frames, close


def _tx_rates(rounds: int):
    channel = f'bench-{uuid.uuid4().hex}'
    mb = MotorBus(IDS, interface='virtual', channel=channel, feedback_timeout=60.0)
    # One receiver on the channel, so that every send really copies the frame to a queue.
    drive = can.Bus(interface='virtual', channel=channel, receive_own_messages=False)
    try:
        prebuilt = [odrive.encode(n, odrive.SetInputPos(0.5)) for n in IDS]
        t0 = time.perf_counter()
        for _ in range(rounds):
            for msg in prebuilt:
                mb.bus.send(msg, timeout=0.01)
        base = rounds / (time.perf_counter() - t0)
        t0 = time.perf_counter()
        for i in range(rounds):
            mb.set_positions((0.001 * i, 0.0, -0.001 * i))
        ours = rounds / (time.perf_counter() - t0)
    finally:
        mb.close()
        drive.shutdown()
    return base, ours


def main(argv=None) -> dict:
    """Run the benchmark and print the JSON result."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--frames', type=int, default=20000, help='frames per receive run')
    parser.add_argument('--rounds', type=int, default=5000, help='set_positions calls')
    parser.add_argument('--repeat', type=int, default=3, help='best of N')
    args = parser.parse_args(argv)
    frames = _frames(args.frames)
    base_rx = max(_rx_rate(frames, _baseline_receiver) for _ in range(args.repeat))
    ours_rx = max(_rx_rate(frames, _motor_bus_receiver) for _ in range(args.repeat))
    tx = [_tx_rates(args.rounds) for _ in range(args.repeat)]
    base_tx, ours_tx = max(t[0] for t in tx), max(t[1] for t in tx)
    result = {
        'receive_frames_per_s': {'baseline_notifier': round(base_rx), 'motor_bus': round(ours_rx),
                                 'ratio': round(ours_rx / base_rx, 3)},
        'send_setpoint_rounds_per_s': {'baseline_prebuilt_send': round(base_tx),
                                       'motor_bus_set_positions': round(ours_tx),
                                       'ratio': round(ours_tx / base_tx, 3)},
        # What the default configuration needs: 3 motors x (100 + 10) Hz feedback, 100 Hz.
        'headroom_vs_default_config': {
            'receive': round(ours_rx / (3 * 110.0), 1), 'send': round(ours_tx / 100.0, 1)},
    }
    print(json.dumps(result, indent=2))
    return result


if __name__ == '__main__':
    main()
