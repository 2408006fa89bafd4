"""Log and refusal messages: numbers without float noise, the right logger, honest wording."""

import os
from pathlib import Path
import subprocess
import sys

from hypothesis import given
from hypothesis import strategies as st
import numpy as np

from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.numfmt import apart, num
from cdsm_ros.params import ROBOT

BIN = Path(sys.prefix) / 'lib' / 'cdsm_ros'


def test_no_float_noise():
    assert num(0.10500000000000001) == '0.105'
    assert num(-2.49999997982897) == '-2.5'
    assert apart(0.1 + 0.006, 0.065, 0.105) == ['0.106', '0.065', '0.105']
    assert num(-0.0) == '0' and num(float('nan')) == 'nan'


def test_enough_digits_to_show_why():
    assert apart(2.0000001, -2.0, 2.0) == ['2.0000001', '-2', '2']
    assert apart(-2.49999997982897, -2.5) == ['-2.49999998', '-2.5']
    # 6 digits already keep it apart: 2 > 1.999999, as 1.9999996 > 1.9999995.
    assert apart(1.9999996, -2.0, 1.9999995) == ['2', '-2', '1.999999']
    assert apart(2.0, 2.0) == ['2', '2']
    assert apart(float('inf'), 2.0) == ['inf', '2']


finite = st.floats(allow_nan=False, allow_infinity=False)


@given(finite, finite, finite)
def test_printed_relations_are_the_true_ones(value, lo, hi):
    texts = apart(value, lo, hi)
    shown = [float(t) for t in texts]
    for limit, printed in ((lo, shown[1]), (hi, shown[2])):
        assert (shown[0] > printed, shown[0] < printed) == (value > limit, value < limit)
    assert all(len(t.lstrip('-').replace('.', '').split('e')[0].lstrip('0')) <= 17
               for t in texts)


def test_startup_fatal_carries_the_executable_name(tmp_path):
    env = {**os.environ, 'ROS_LOG_DIR': str(tmp_path / 'log')}
    runs = {
        'kinematics_node': ['-p', 'robot.section_count:=2'],
        'workspace_node': ['-p', 'workspace.boundary_grid:=1'],
        'motor_sim_node': ['-p', 'actuation.node_ids:=[1, 2, 99]'],
    }
    procs = {name: subprocess.Popen([str(BIN / name), '--ros-args', *argv], cwd=tmp_path,
                                    env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                    text=True) for name, argv in runs.items()}
    for name, proc in procs.items():
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 1, (name, err)
        fatal = [line for line in err.splitlines() if '[FATAL]' in line]
        assert len(fatal) == 1 and f'] [{name}]: ' in fatal[0], (name, err)
        assert '[cdsm]' not in err


def test_backbone_samples_are_per_section_after_the_base_pose():
    for sections in (1, 2):
        model = RobotModel.from_params({
            'robot.section_count': sections, 'robot.cable_offset': [0.02] * sections,
            'robot.cable_angles': [np.pi / 2, 7 * np.pi / 6, 11 * np.pi / 6] * sections,
            'robot.cable_names': [f'c{i}' for i in range(3 * sections)],
            'robot.backbone_samples': 20})
        backbone = model.forward(np.full(3 * sections, 0.085) *
                                 np.repeat(np.arange(1, sections + 1), 3)).backbone
        assert backbone.shape[0] == 1 + sections * 20
        np.testing.assert_allclose(backbone[0], np.eye(4))           # the base pose first
    assert '1 + section_count * backbone_samples' in \
        ROBOT['robot.backbone_samples'].description
    readme = (Path(__file__).resolve().parent.parent / 'README.md').read_text()
    assert '1 + N x samples poses (21 for one section at the default 20)' in readme
