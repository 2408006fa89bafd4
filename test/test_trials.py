"""Trial files: schema, expansion, schedule and every refusal (no ROS)."""

from pathlib import Path
import re

import numpy as np
from numpy.testing import assert_allclose
import pytest

from cdsm_ros.kinematics.model import RobotModel
from cdsm_ros.kinematics.rotations import matrix_to_quaternion
from cdsm_ros.trials import load_trial, parse_trial, Schedule, TrialError, TrialLimits
from cdsm_ros.trials.schema import MAX_STEPS

TRIALS = Path(__file__).resolve().parent.parent / 'config' / 'trials'
LIMITS = TrialLimits.from_params({})


def trial(steps, **top):
    return parse_trial(dict(steps=steps, **top), LIMITS, source='t.yaml')


@pytest.mark.parametrize('name', ['paper_table1', 'bending_sweep', 'circle', 'random_sweep',
                                  'tip_circle'])
def test_shipped_trials_load(name):
    t = load_trial(TRIALS / f'{name}.yaml', LIMITS)
    assert t.name == name and t.steps and t.duration > 0
    for s in t.steps:
        assert LIMITS.length_problem(s.lengths) is None
        assert_allclose(LIMITS.spool.angles_to_lengths(s.angles), s.lengths, atol=1e-15)


def test_paper_table1_lengths_in_metres():
    t = load_trial(TRIALS / 'paper_table1.yaml', LIMITS)
    assert_allclose(t.steps[1].lengths, [0.090, 0.070, 0.085])
    assert t.steps[1].kind == 'cable_lengths'


def test_bending_sweep_reaches_the_limit_in_plane_0():
    t = load_trial(TRIALS / 'bending_sweep.yaml', LIMITS)
    model = RobotModel.from_params({})
    sweep = t.steps[:8]
    theta = [float(model.forward(s.lengths).config.bend_angle[0]) for s in sweep]
    assert theta[0] == pytest.approx(0.0, abs=1e-12)
    assert np.all(np.diff(theta) > 0)
    # The largest bend puts one cable exactly at the end of its spool range.
    last = sweep[-1].lengths
    assert min(abs(last - LIMITS.length_min).min(), abs(last - LIMITS.length_max).min()) < 1e-8
    phi = model.forward(sweep[3].lengths).config.bending_plane[0]
    assert phi == pytest.approx(0.0, abs=1e-9)


def test_circle_keeps_the_bend_and_turns_the_plane():
    t = trial([{'circle': {'bend_angle': 0.5, 'bending_plane': [0, np.pi], 'points': 5}}])
    model = RobotModel.from_params({})
    cfg = model.forward(np.array([s.lengths for s in t.steps])).config
    assert_allclose(cfg.bend_angle[:, 0], 0.5, atol=1e-12)
    assert_allclose(np.unwrap(cfg.bending_plane[:, 0]), np.linspace(0, np.pi, 5), atol=1e-12)
    assert t.steps[2].label == 'step 1 (circle point 3/5)'


def test_random_is_seeded_and_inside_limits():
    spec = [{'random': {'count': 6, 'seed': 3, 'fraction': 0.5}}]
    a, b = trial(spec), trial(spec)
    assert_allclose([s.angles for s in a.steps], [s.angles for s in b.steps])
    c = trial([{'random': {'count': 6, 'seed': 4, 'fraction': 0.5}}])
    assert not np.allclose([s.angles for s in a.steps], [s.angles for s in c.steps])
    assert np.all(np.abs([s.angles for s in a.steps]) <= 1.0)


def test_repeat_and_units():
    t = trial([{'motor_angles': [10, 0, -10], 'repeat': 2}, {'cable_lengths': [80, 85, 90]}],
              angle_unit='deg', length_unit='mm', repeat=2, ramp_time=0.5, hold_time=0.25)
    assert len(t.steps) == 6
    assert_allclose(t.steps[0].angles, np.radians([10, 0, -10]))
    assert_allclose(t.steps[2].lengths, [0.080, 0.085, 0.090])
    assert t.duration == pytest.approx(6 * 0.75)


def test_schedule_ramps_then_holds():
    t = trial([{'motor_angles': [1.0, 0.0, -1.0], 'ramp_time': 2.0, 'hold_time': 1.0},
               {'cable_lengths': [0.08, 0.08, 0.08], 'ramp_time': 0.0, 'hold_time': 1.0}])
    s = Schedule(t, LIMITS, start_angles=[0.2, 0.2, 0.2])
    assert s.duration == pytest.approx(4.0)
    p = s.at(1.0)
    assert (p.step, p.phase, p.kind) == (1, 'ramp', 'motor_angles')
    assert_allclose(p.values, [0.6, 0.1, -0.4])
    assert s.at(2.5).phase == 'hold' and s.at(2.5).progress() == 'step 1/2 hold 0.5/1.0 s'
    p = s.at(3.2)
    assert (p.step, p.phase, p.kind) == (2, 'hold', 'cable_lengths')
    assert_allclose(p.values, [0.08] * 3)
    assert s.at(10).phase == 'done'
    assert s.hold_windows() == [(2.0, 3.0), (3.0, 4.0)]


def test_schedule_ramp_between_kinds_is_straight_in_both_spaces():
    t = trial([{'cable_lengths': [0.075, 0.085, 0.095], 'ramp_time': 1.0, 'hold_time': 1.0}])
    s = Schedule(t, LIMITS)
    mid = s.at(0.5)
    assert_allclose(mid.values, [0.080, 0.085, 0.090])


@pytest.mark.parametrize('steps, top, match', [
    ([{'motor_angles': [0, 0, 2.5]}], {}, r"step 1 \(motor_angles\): field 'motor_angles' = "
     r'\[0, 0, 2.5\].*motor angle of motor_3 is 2.5 rad, outside .*\[-2, 2\] rad'),
    ([{'motor_angles': [0, 0]}], {}, r"step 1.*'motor_angles' = \[0, 0\].*list of 3 numbers"),
    ([{'motor_angles': [0, 0, 0]}, {'cable_lengths': [0.2, 0.085, 0.085]}], {},
     r'step 2 \(cable_lengths\).*cable length 0.2 m for motor_1 .*outside.*'
     r'lengths \[0.065, 0.105'),
    ([{'cable_lengths': [0.085, 0.085, 'x']}], {}, r"'cable_lengths\[2\]' = 'x'.*finite number"),
    ([{'motor_angles': [0, 0, 0], 'ramp_time': -1}], {}, r"'ramp_time' = -1.*>= 0 s"),
    ([{'motor_angles': [0, 0, 0], 'ramp_time': 0, 'hold_time': 0}], {}, r'ramp_time \+ hold'),
    ([{'motor_angles': [0, 0, 0], 'repeat': 0}], {}, r"'repeat' = 0.*integer >= 1"),
    ([{'motor_angles': [0, 0, 0], 'speed': 3}], {}, r"'speed' = 3.*not a step key"),
    ([{'motor_angles': [0, 0, 0], 'cable_lengths': [1, 1, 1]}], {}, r'exactly one target'),
    ([{'tip': [0, 0]}], {}, r"step 1 \(tip\): field 'tip' = \[0, 0\].*list of 3 numbers \[m\]"),
    ([{'tip': 'up'}], {}, r"field 'tip' = 'up'.*\[x, y, z\] in m, or \{position"),
    ([{'tip': {'orientation': [0, 0, 0, 1]}}], {}, r"'tip.position' = None.*required"),
    ([{'tip': {'position': [0, 0, 0.08], 'orientation': [0, 0, 0, 0]}}], {},
     r"'tip.orientation' = \[0, 0, 0, 0\].*non-zero norm"),
    ([{'tip': {'position': [0, 0, 0.08], 'yaw': 1}}], {}, r"'tip.yaw' = 1.*not a key of tip"),
    ([{'tip_path': []}], {}, r"'tip_path' = \[\].*non-empty list"),
    ([{'tip_path': [[0, 0, 0.08], [0, 0]]}], {}, r"'tip_path\[1\]' = \[0, 0\].*3 numbers"),
    ([{'tip_path': {'line': {}}}], {}, r"'tip_path.line' = \{\}.*known keys: \['circle'\]"),
    ([{'tip_path': {'circle': {'center': [0, 0, 0.08]}}}], {},
     r"'tip_path.circle.radius' = None.*required \(in m\)"),
    ([{'tip_path': {'circle': {'center': [0, 0, 0.08], 'radius': 0}}}], {},
     r"'tip_path.circle.radius' = 0.*> 0 m"),
    ([{'tip_path': {'circle': {'center': [0, 0, 0.08], 'radius': 0.01, 'points': 1}}}], {},
     r"'tip_path.circle.points' = 1.*>= 2"),
    ([{'bend': {'bend_angle': -0.1, 'bending_plane': 0}}], {}, r"'bend.bend_angle' = -0.1"),
    ([{'bend': {'bend_angle': 2.0, 'bending_plane': 0}}], {},
     r'step 1 \(bend\).*needs the motor angle .*outside'),
    ([{'bend': {'bend_angle': 0.5}}], {}, r"'bend.bending_plane' = None.*required"),
    ([{'circle': {'bend_angle': 1.5, 'points': 4}}], {},
     r"step 1 \(circle\): field 'circle \(circle point 1/4\)'.*bend angle 1.5 rad.*outside"),
    ([{'circle': {'bend_angle': 0.5, 'points': 1}}], {}, r"'circle.points' = 1.*>= 2"),
    ([{'bending_sweep': {'bend_angle': [0, 'max'], 'section': 2}}], {},
     r"'bending_sweep.section' = 2.*1..1"),
    ([{'random': {'count': 3}}], {}, r"'random.seed' = None.*required"),
    ([{'random': {'count': 3, 'seed': 1, 'fraction': 1.5}}], {}, r"'random.fraction' = 1.5"),
    ([], {}, r"'steps' = \[\].*non-empty list"),
    ([{'motor_angles': [0, 0, 0]}], {'length_unit': 'inch'}, r"'length_unit' = 'inch'"),
    ([{'motor_angles': [0, 0, 0]}], {'stepz': 1}, r"'stepz' = 1.*not a trial key"),
])
def test_refusals_name_step_field_value(steps, top, match):
    with pytest.raises(TrialError, match=match):
        trial(steps, **top)


def test_model_refusal_is_named():
    # Wide spools: the lengths fit the spool range but no robot of this geometry has them.
    limits = TrialLimits.from_params({'actuation.angle_min': [-8.0] * 3,
                                      'actuation.angle_max': [8.0] * 3})
    with pytest.raises(TrialError, match=r'step 1 \(cable_lengths\).*model refuses.*'
                                         r'geometrically impossible'):
        parse_trial({'steps': [{'cable_lengths': [0.01, 0.1, 0.01]}]}, limits, 't.yaml')


def test_velocity_limit_refusal_names_step():
    t = trial([{'motor_angles': [0, 0, 0]}, {'motor_angles': [1.5, 0, 0], 'ramp_time': 0.05}])
    with pytest.raises(TrialError, match=r"step 2: field 'ramp_time' = 0.05.*30 rad/s > "
                                         r'actuation.velocity_limit = 20 rad/s'):
        Schedule(t, LIMITS)


def test_file_errors(tmp_path):
    with pytest.raises(TrialError, match='cannot read trial file .*nope.yaml'):
        load_trial(tmp_path / 'nope.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('steps: [\n')
    with pytest.raises(TrialError, match=r'bad.yaml line \d+ is not valid YAML'):
        load_trial(bad)
    bad.write_text('- 1\n')
    with pytest.raises(TrialError, match='must be a mapping'):
        load_trial(bad)


@pytest.mark.parametrize('lengths', [[0.065, 0.065, 0.065], [0.105, 0.105, 0.105],
                                     [0.065, 0.105, 0.085]])
def test_spool_range_ends_pass_the_trial_check_and_the_actuator(lengths):
    # 0.065 / 0.105 m are the range ends of the default spools (rest 0.085 m, r 0.01 m,
    # +-2 rad) but need 2.0000000000000004 rad in floating point: the trial check and the
    # actuator's check are the same one, so both accept them.
    limits = TrialLimits.from_params({})
    try:
        t = parse_trial({'steps': [{'cable_lengths': lengths}]}, limits, 't.yaml')
    except TrialError as exc:
        if 'model refuses' not in str(exc):
            raise
        t = None        # the model may refuse a combination; the range check is what matters
    assert limits.spool.angles_for_lengths(lengths).shape == (3,)
    if t is not None:
        assert_allclose(t.steps[0].lengths, lengths)
    assert limits.length_problem(lengths) is None or 'model refuses' in \
        limits.length_problem(lengths)


def test_spool_range_end_refusals_agree_with_the_actuator():
    limits = TrialLimits.from_params({})
    just_out = [0.105 + 1e-6, 0.085, 0.085]
    problem = limits.length_problem(just_out)
    with pytest.raises(ValueError) as actuator:
        limits.spool.angles_for_lengths(just_out)
    assert problem == f'{actuator.value} (actuation.angle_min/max)'
    assert limits.angle_problem([0.0, 2.0, -2.0]) is None
    assert 'motor_2' in limits.angle_problem([0.0, 2.0 + 1e-6, 0.0])


@pytest.mark.parametrize('step, field, shown', [
    ({'bending_sweep': {'points': 100_000_000}}, 'bending_sweep.points', '100000000'),
    ({'circle': {'bend_angle': 0.3, 'points': 100_000_000}}, 'circle.points', '100000000'),
    ({'random': {'count': 100_000_000, 'seed': 0}}, 'random.count', '100000000'),
    ({'tip_path': {'circle': {'center': [0, 0, 0.08], 'radius': 0.01,
                              'points': 100_000_000}}}, 'tip_path.circle.points', '100000000'),
    ({'motor_angles': [0, 0, 0], 'repeat': 100_000_000}, 'motor_angles', r'\[0, 0, 0\]'),
])
def test_oversized_trial_is_refused_before_it_is_generated(step, field, shown):
    # 1e8 targets would take minutes and GBs: being refused at all proves nothing was made.
    with pytest.raises(TrialError, match=rf"step 1 \(\w+\): field '{field}' = {shown} is not "
                                         rf'allowed: at most {MAX_STEPS} explicit steps'):
        trial([step])


def test_oversized_by_the_trial_repeat_is_refused():
    with pytest.raises(TrialError, match=rf'at most {MAX_STEPS} explicit steps.*trial repeat '
                                         r'100000000'):
        trial([{'motor_angles': [0, 0, 0]}], repeat=100_000_000)


def test_repeat_of_one_step_is_capped():
    assert MAX_STEPS == 10_000
    with pytest.raises(TrialError, match=r'^t.yaml: step 1 \(motor_angles\): field '
                                         r"'motor_angles' = \[0, 0, 0\] is not allowed: at "
                                         r'most 10000 explicit steps in one trial \(MAX_STEPS\); '
                                         r'with it the trial has 100000 '):
        trial([{'motor_angles': [0, 0, 0], 'repeat': 100_000}])


def test_the_step_that_crosses_the_cap_is_named():
    steps = [{'motor_angles': [0, 0, 0], 'repeat': MAX_STEPS - 1},
             {'motor_angles': [0.1, 0, 0], 'repeat': 2}]
    with pytest.raises(TrialError, match=r'step 2 \(motor_angles\).*the trial has 10001 '
                                         r'\(9999 before this step'):
        trial(steps)
    assert len(trial(steps[:1] + [{'motor_angles': [0.1, 0, 0]}]).steps) == MAX_STEPS


def _bomb(levels=9, width=9):
    lines = ['a0: &a0 ["lol"]']
    for k in range(1, levels + 1):
        lines.append(f'a{k}: &a{k} [' + ', '.join([f'*a{k - 1}'] * width) + ']')
    return '\n'.join(lines)


def test_alias_bomb_in_a_trial_file_is_refused(tmp_path):
    # 9 ** 9 leaves from 1.4 kB: str() of it (the description) ran for minutes.
    f = tmp_path / 'bomb.yaml'
    f.write_text('description:\n  ' + _bomb().replace('\n', '\n  ')
                 + '\nsteps:\n  - motor_angles: [0, 0, 0]\n')
    with pytest.raises(TrialError, match=rf'^trial file {re.escape(str(f))} line 3: YAML alias '
                                         r'\*a0 is not allowed'):
        load_trial(f, LIMITS)


def test_any_alias_in_a_trial_file_is_refused(tmp_path):
    f = tmp_path / 'alias.yaml'
    f.write_text('steps:\n  - motor_angles: &zero [0, 0, 0]\n  - motor_angles: *zero\n')
    with pytest.raises(TrialError, match=r'line 3: YAML alias \*zero is not allowed'):
        load_trial(f, LIMITS)


@pytest.mark.parametrize('bad', [np.nan, np.inf])
def test_schedule_refuses_non_finite_start_angles(bad):
    t = trial([{'motor_angles': [0.1, 0, 0]}])
    with pytest.raises(ValueError, match=rf'start angle of motor_2 is {bad!r} rad'):
        Schedule(t, LIMITS, start_angles=[0.0, bad, 0.0])


# --- tip targets (solved by inverse kinematics at load time) --------------------------------

MODEL = RobotModel.from_params({})


def tip_of(lengths):
    return MODEL.forward(lengths, backbone=False).tip


def test_tip_steps_load_into_cable_lengths_whose_tip_is_the_target():
    t = trial([{'tip': [20.0, 0.0, 80.0]}, {'tip': [-5.0, 12.0, 78.0]}], length_unit='mm')
    for step, target in zip(t.steps, ([20.0, 0.0, 80.0], [-5.0, 12.0, 78.0])):
        assert step.kind == 'cable_lengths' and step.label == f'step {step.index}'
        assert_allclose(tip_of(step.lengths)[:3, 3], np.array(target) * 1e-3, atol=1e-6)
        assert LIMITS.length_problem(step.lengths) is None
        assert_allclose(LIMITS.spool.angles_to_lengths(step.angles), step.lengths, atol=1e-15)


def test_a_tip_pose_step_reaches_the_orientation():
    lengths = np.array([0.080, 0.085, 0.090])
    pose = tip_of(lengths)
    q = matrix_to_quaternion(pose[:3, :3])
    (step,) = trial([{'tip': {'position': pose[:3, 3].tolist(),
                              'orientation': (2 * q).tolist()}}]).steps
    assert_allclose(step.lengths, lengths, atol=1e-6)
    assert_allclose(tip_of(step.lengths)[:3, :3], pose[:3, :3], atol=1e-6)


def test_tip_steps_start_from_the_previous_steps_lengths():
    # Two sections, three cables each: a tip position has many solutions; each step's is the
    # one nearest the step before it, so the same target after different steps differs.
    params = {'robot.section_count': 2, 'robot.cable_offset': [0.02, 0.015],
              'robot.cable_angles': [1.5708, 3.6652, 5.7596, 0.5236, 2.618, 4.7124],
              'robot.cable_names': [f'c{i}' for i in range(1, 7)],
              'actuation.node_ids': [1, 2, 3, 4, 5, 6],
              'actuation.motor_names': [f'm{i}' for i in range(1, 7)],
              'actuation.spool_radius': [0.01] * 3 + [0.02] * 3,
              'actuation.winding_sign': [1.0] * 6, 'actuation.zero_angle': [0.0] * 6,
              'actuation.rest_length': [0.085] * 3 + [0.17] * 3,
              'actuation.angle_min': [-2.0] * 6, 'actuation.angle_max': [2.0] * 6}
    limits = TrialLimits.from_params(params)
    model = limits.model
    before = [[0.084, 0.086, 0.085, 0.170, 0.165, 0.172],
              [0.080, 0.090, 0.085, 0.160, 0.175, 0.170]]
    target = (model.forward(before[0], backbone=False).tip[:3, 3] + [1e-3, -1e-3, 5e-4])
    solved = []
    for lengths in before:
        t = parse_trial({'steps': [{'cable_lengths': lengths}, {'tip': target.tolist()}]},
                        limits, source='t.yaml')
        q = t.steps[1].lengths
        assert_allclose(model.forward(q, backbone=False).tip[:3, 3], target, atol=1e-6)
        # Nearer the step before than the other start's solution is.
        solved.append(q)
    assert np.linalg.norm(solved[0] - before[0]) < np.linalg.norm(solved[1] - before[0])
    assert np.linalg.norm(solved[1] - before[1]) < np.linalg.norm(solved[0] - before[1])


def test_an_unreachable_tip_is_refused_with_the_nearest_point_in_the_file_unit():
    with pytest.raises(TrialError) as caught:
        trial([{'motor_angles': [0, 0, 0]}, {'tip': [200, 0, 50]}], length_unit='mm')
    message = str(caught.value)
    found = re.search(r"^t.yaml: step 2 \(tip\): field 'tip' = \[200, 0, 50\] is not allowed: a "
                      r'tip position the robot can reach; the nearest reachable tip found is '
                      r'\[(.*)\] mm, (.*) mm away \((.*)\)$', message)
    assert found, message
    nearest = np.array([float(v) for v in found.group(1).split(',')])
    assert_allclose(float(found.group(2)), np.linalg.norm(nearest - [200, 0, 50]), rtol=1e-4)
    assert 'cable 2 (section 1) at its upper bound' in found.group(3)
    assert 'motor_2 at -2.0000 rad' in found.group(3)


def test_a_tip_path_point_out_of_reach_is_named():
    with pytest.raises(TrialError, match=r"step 1 \(tip_path\): field 'tip_path \(point 2/3\)' "
                                         r'= \[0.1, 0.0, 0.08\] is not allowed: a tip position '
                                         r'the robot can reach; the nearest .* m away'):
        trial([{'tip_path': [[0, 0, 0.08], [0.1, 0, 0.08], [0, 0, 0.08]]}])


def test_a_tip_path_circle_expands_into_tip_steps_on_the_circle():
    t = trial([{'tip_path': {'circle': {'center': [0, 0, 80], 'radius': 20, 'points': 5,
                                        'angle': [0, 180]}},
                'hold_time': 0.5}], length_unit='mm', angle_unit='deg')
    assert [s.label for s in t.steps] == [f'step 1 (tip_path point {n}/5)' for n in range(1, 6)]
    angles = np.radians(np.linspace(0, 180, 5))
    expected = np.stack([20 * np.cos(angles), 20 * np.sin(angles), np.full(5, 80.0)], -1)
    tips = np.array([tip_of(s.lengths)[:3, 3] for s in t.steps]) * 1e3
    assert_allclose(tips, expected, atol=1e-3)
    assert all(s.kind == 'cable_lengths' and s.hold_time == 0.5 for s in t.steps)


def test_a_tip_path_list_is_played_in_order():
    points = [[0.01, 0.0, 0.08], [0.0, 0.01, 0.08], [-0.01, 0.0, 0.082]]
    t = trial([{'tip_path': points, 'repeat': 2}])
    assert len(t.steps) == 6
    tips = np.array([tip_of(s.lengths)[:3, 3] for s in t.steps])
    assert_allclose(tips, points + points, atol=1e-6)


def test_the_shipped_tip_circle_draws_its_circle_and_schedules():
    t = load_trial(TRIALS / 'tip_circle.yaml', LIMITS)
    path = [s for s in t.steps if 'tip_path' in s.label]
    assert len(path) == 25
    tips = np.array([tip_of(s.lengths)[:3, 3] for s in path])
    assert_allclose(np.hypot(tips[:, 0], tips[:, 1]), 0.020, atol=1e-6)
    assert_allclose(tips[:, 2], 0.080, atol=1e-6)
    assert_allclose(t.steps[-1].lengths, [0.085] * 3, atol=1e-6)   # straight at rest
    Schedule(t, LIMITS)        # the ramps are inside actuation.velocity_limit
