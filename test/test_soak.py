"""The 30-second soak (``make soak`` runs the long one): faults at random while a trial loops.

No timing assertion: the figures (latencies, control periods, RSS) are printed by the soak
itself; this test checks that every injected fault was detected and recovered from, and
that no command was lost or refused while the robot was healthy.
"""

from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.soak import run_soak  # noqa: E402


def test_short_soak_detects_every_fault_and_loses_no_command():
    report = run_soak(30.0, seed=1, healthy=(1.0, 3.0), report_every=10.0,
                      log=lambda line: print(line))
    faults = report['faults']
    assert faults['injected'] >= 3
    assert faults['detected'] == faults['injected'], faults['events']
    assert faults['recovered'] == faults['injected'], faults['events']
    assert all(e['reason'] for e in faults['events'])
    commands = report['commands']
    assert commands['published_while_healthy'] > 0
    assert commands['lost_while_healthy'] == 0 and commands['refused_while_healthy'] == 0
    assert report['unexpected_safe_states'] == []
    print(report['control_period_s'], report['resources'])
