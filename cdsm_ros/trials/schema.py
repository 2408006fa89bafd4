"""Trial files: a YAML list of targets, each with a ramp and a hold, checked before a run.

File schema (``config/trials/*.yaml``)
--------------------------------------
::

    name: circle                # optional, default: the file name without .yaml
    description: ...            # optional
    length_unit: m              # m | mm, unit of every length in the file (default m)
    angle_unit: rad             # rad | deg, unit of every angle in the file (default rad)
    ramp_time: 1.0              # s, default ramp of each step (linear from the last target)
    hold_time: 1.0              # s, default hold of each step (target kept constant)
    repeat: 1                   # play the whole step list this many times (>= 1)
    steps:                      # at least one; each has exactly one target key:
      - motor_angles: [a1, a2, a3]        # one per motor, published on motor_commands
      - cable_lengths: [L1, L2, L3]       # one per cable, on cable_length_commands
      - bend:                             # a PCC configuration -> cable lengths
          bend_angle: 0.3                 #   theta per section (a scalar: every section)
          bending_plane: 0.0              #   phi per section
          arc_length: 0.085               #   l per section (default: the rest arc length)
      - bending_sweep:                    # theta from..to in one bending plane
          bend_angle: [0.0, max]          #   'max': the largest the limits allow
          bending_plane: 0.0
          points: 10                      #   >= 2 targets, both ends included
          section: 1                      #   which section bends (the others stay straight)
      - circle:                           # constant theta, phi from..to
          bend_angle: 0.5                 #   or 'max' (largest allowed in every plane)
          bending_plane: [0.0, 6.283185307179586]
          points: 24                      #   >= 2, both ends included
      - random:                           # uniform motor angles inside the limits
          count: 10
          seed: 0
          fraction: 1.0                   #   of the angle range, around its middle (0, 1]
      - tip: [x, y, z]                    # a tip position (base frame) -> cable lengths
      - tip:                              # or a tip pose
          position: [x, y, z]
          orientation: [qx, qy, qz, qw]   #   quaternion, normalised (not all zero)
      - tip_path: [[x, y, z], ...]        # tip positions in order, one step each (>= 1)
      - tip_path:                         # or a circle of tip positions
          circle:
            center: [x, y, z]
            radius: 0.01                  #   > 0, in the plane z = center[2]
            angle: [0.0, 6.283185307179586]   # from..to around the center, from the base x
            points: 24                    #   axis toward y; >= 2, both ends included
      # every step may also set ramp_time, hold_time (s) and repeat (>= 1)

The bend targets above are the model's exact actuator-space inverse
(:func:`~cdsm_ros.kinematics.cables.lengths_from_configuration`). Tip targets are solved here,
when the file is loaded (before anything moves), by :func:`cdsm_ros.tip_ik.solve_tip`: cable
lengths inside the spool mapping's range whose tip is the target (to 1e-6 m, and 1e-6 rad
for a pose), each solve starting from the previous step's cable lengths (smooth motion; the
straight robot for a first step), so they play as ``cable_lengths`` steps. A target the robot
cannot reach is refused naming the nearest reachable tip found, its distance (in the file's
length unit) and the limit that binds there.

Every target is checked against the robot (:class:`~cdsm_ros.trials.limits.TrialLimits`):
motor angle limits, the spool's cable length range and the PCC model's validity. A refusal is
a :class:`TrialError` naming the file, the step (1-based, as in the file), the field, the value
and what is allowed. A trial has at most :data:`MAX_STEPS` (10,000) explicit steps once every
``points``, ``count`` and ``repeat`` is expanded. YAML aliases (``*name``) are refused.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Tuple, Union

import numpy as np

from cdsm_ros.params.yaml import read_yaml
from cdsm_ros.tip_ik import solve_tip
from cdsm_ros.trials.limits import TrialLimits

MOTOR_ANGLES = 'motor_angles'
CABLE_LENGTHS = 'cable_lengths'
#: Target keys of a step, in the order the docs list them.
TARGET_KEYS = (MOTOR_ANGLES, CABLE_LENGTHS, 'bend', 'bending_sweep', 'circle', 'random', 'tip',
               'tip_path')
STEP_KEYS = set(TARGET_KEYS) | {'ramp_time', 'hold_time', 'repeat'}
TOP_KEYS = {'name', 'description', 'length_unit', 'angle_unit', 'ramp_time', 'hold_time',
            'repeat', 'steps'}
LENGTH_UNITS = {'m': 1.0, 'mm': 1e-3}
ANGLE_UNITS = {'rad': 1.0, 'deg': math.pi / 180.0}
#: A trial longer than this many explicit steps, after every ``points``, ``count`` and
#: ``repeat`` is expanded, is refused: it is a typo (``repeat: 100000``), not a plan. 10,000
#: steps are hours of motion at the usual ramp + hold of 1 to 2 s per step, and checking
#: them stays short (measured here: 2.5 s for 10,000 generated bend or random targets, each
#: checked against the model; 1 ms for repeats of one target).
MAX_STEPS = 10000
#: Options of each tip solve (:func:`~cdsm_ros.kinematics.ik.solve_cable_ik`): the restarts
#: bind before the time does, so what a file loads to does not depend on the machine.
TIP_SOLVE_OPTIONS: Dict[str, Any] = {'max_restarts': 10, 'time_limit': 1.0, 'seed': 0}


class TrialError(ValueError):
    """A trial file that cannot be played; the message names the step, field and value."""


@dataclass(frozen=True, eq=False)
class Step:
    """One explicit target of a trial.

    Attributes
    ----------
    index : int
        1-based position of the step in the file's ``steps`` list it came from.
    label : str
        ``'step 3'`` or ``'step 3 (circle point 5/24)'``, for messages and progress.
    kind : str
        ``'motor_angles'`` (published on motor_commands) or ``'cable_lengths'``
        (cable_length_commands).
    angles : numpy.ndarray, shape (n_motors,)
        Target motor angles [rad].
    lengths : numpy.ndarray, shape (n_motors,)
        Target cable lengths [m] (the spool mapping of ``angles``).
    ramp_time, hold_time : float
        Seconds of the linear ramp from the previous target, then of the hold.
    """

    index: int
    label: str
    kind: str
    angles: np.ndarray
    lengths: np.ndarray
    ramp_time: float
    hold_time: float

    @property
    def values(self) -> np.ndarray:
        """Target in the unit of its topic: angles [rad] or lengths [m], (n_motors,)."""
        return self.angles if self.kind == MOTOR_ANGLES else self.lengths


@dataclass(frozen=True, eq=False)
class Trial:
    """A validated trial: explicit steps in play order.

    Attributes
    ----------
    name, description : str
    steps : tuple of Step
    source : str
        Where it came from (file path or ``'<dict>'``).
    """

    name: str
    description: str
    steps: Tuple[Step, ...]
    source: str = '<dict>'

    @property
    def duration(self) -> float:
        """Total of every ramp and hold [s]."""
        return float(sum(s.ramp_time + s.hold_time for s in self.steps))


class _Where:
    """Builds refusal messages: '<file>: step 3 (circle): field 'points' = 1: allowed ...'."""

    def __init__(self, source: str, step: Optional[int] = None, key: str = ''):
        self.source, self.step, self.key = source, step, key

    def fail(self, field: str, value: Any, allowed: str) -> TrialError:
        where = f'{self.source}: '
        if self.step is not None:
            where += f'step {self.step}' + (f' ({self.key})' if self.key else '') + ': '
        return TrialError(f'{where}field {field!r} = {value!r} is not allowed: {allowed}')


def _number(where: _Where, field: str, value: Any, minimum: Optional[float] = None,
            strict: bool = False, unit: str = '') -> float:
    rule = '' if minimum is None else f' {">" if strict else ">="} {minimum:g}{unit}'
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value):
        raise where.fail(field, value, f'a finite number{rule}')
    if minimum is not None and (value < minimum or (strict and value == minimum)):
        raise where.fail(field, value, f'a finite number{rule}')
    return float(value)


def _count(where: _Where, field: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise where.fail(field, value, f'an integer >= {minimum}')
    return int(value)


def _vector(where: _Where, field: str, value: Any, n: int, unit: str) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise where.fail(field, value, f'a list of {n} numbers [{unit}]')
    return np.array([_number(where, f'{field}[{i}]', v) for i, v in enumerate(value)])


def _per_section(where: _Where, field: str, value: Any, n: int, scale: float,
                 unit: str) -> np.ndarray:
    if isinstance(value, (list, tuple)):
        return _vector(where, field, value, n, unit) * scale
    return np.full(n, _number(where, field, value)) * scale


def _range_or_max(where: _Where, field: str, value: Any, scale: float, unit: str,
                  pair: bool, allow_max: bool) -> Tuple[Any, ...]:
    """Parse ``x``/``max`` (pair=False) or ``[from, to]`` with ``to`` possibly ``max``."""
    items = value if pair else [value]
    if pair and (not isinstance(value, (list, tuple)) or len(value) != 2):
        raise where.fail(field, value, f'[from, to] in {unit}'
                         + (" (to may be 'max')" if allow_max else ''))
    out: List[Union[float, str]] = []
    for i, item in enumerate(items):
        if item == 'max' and allow_max and i == len(items) - 1:
            out.append('max')
        else:
            sub = f'{field}[{i}]' if pair else field
            out.append(_number(where, sub, item) * scale)
    return tuple(out)


class _Parser:
    def __init__(self, data: Mapping[str, Any], limits: TrialLimits, source: str):
        self.data, self.limits, self.source = data, limits, source
        top = _Where(source)
        unknown = sorted(set(data) - TOP_KEYS, key=str)
        if unknown:
            raise top.fail(unknown[0], data[unknown[0]],
                           f'not a trial key; known keys: {sorted(TOP_KEYS)}')
        lu, au = data.get('length_unit', 'm'), data.get('angle_unit', 'rad')
        if lu not in LENGTH_UNITS:
            raise top.fail('length_unit', lu, f'one of {sorted(LENGTH_UNITS)}')
        if au not in ANGLE_UNITS:
            raise top.fail('angle_unit', au, f'one of {sorted(ANGLE_UNITS)}')
        self.lu, self.au = LENGTH_UNITS[lu], ANGLE_UNITS[au]
        self.lu_name, self.au_name = lu, au
        self.ramp = _number(top, 'ramp_time', data.get('ramp_time', 1.0), 0.0, unit=' s')
        self.hold = _number(top, 'hold_time', data.get('hold_time', 1.0), 0.0, unit=' s')
        self.repeat = _count(top, 'repeat', data.get('repeat', 1), 1)
        steps = data.get('steps')
        if not isinstance(steps, list) or not steps:
            raise top.fail('steps', steps, 'a non-empty list of steps')
        self.steps = steps
        #: Cable lengths [m] of the last step parsed: where a tip solve starts.
        self.last_lengths: Optional[np.ndarray] = None

    def parse(self) -> List[Step]:
        once: List[Step] = []
        for i, raw in enumerate(self.steps, start=1):
            once.extend(self._step(i, raw, len(once)))
        return once * self.repeat

    def _targets_of(self, where: _Where, key: str, value: Any) -> Tuple[str, Any, int]:
        """Field, value and number of the targets a step makes, read before making any."""
        if key in ('bending_sweep', 'circle', 'random') and isinstance(value, dict):
            field, default, minimum = (('count', 10, 1) if key == 'random' else
                                       ('points', 10 if key == 'bending_sweep' else 24, 2))
            raw = value.get(field, default)
            return f'{key}.{field}', raw, _count(where, f'{key}.{field}', raw, minimum)
        if key == 'tip_path' and isinstance(value, list):
            if not value:
                raise where.fail(key, value, 'a non-empty list of tip positions [x, y, z] '
                                 f'[{self.lu_name}], or {{circle: ...}}')
            return key, f'{len(value)} points', len(value)
        if key == 'tip_path' and isinstance(value, dict) \
                and isinstance(value.get('circle'), dict):
            raw = value['circle'].get('points', 24)
            return 'tip_path.circle.points', raw, _count(where, 'tip_path.circle.points', raw, 2)
        return key, value, 1

    def _step(self, i: int, raw: Any, before: int) -> List[Step]:
        where = _Where(self.source, i)
        if not isinstance(raw, dict):
            raise where.fail('step', raw, f'a mapping with one of {list(TARGET_KEYS)}')
        unknown = sorted(set(raw) - STEP_KEYS, key=str)
        if unknown:
            raise where.fail(unknown[0], raw[unknown[0]],
                             f'not a step key; known keys: {sorted(STEP_KEYS)}')
        keys = [k for k in TARGET_KEYS if k in raw]
        if len(keys) != 1:
            raise where.fail('step', raw, f'exactly one target key of {list(TARGET_KEYS)}, '
                             f'got {keys}')
        key = keys[0]
        where = _Where(self.source, i, key)
        ramp = _number(where, 'ramp_time', raw.get('ramp_time', self.ramp), 0.0, unit=' s')
        hold = _number(where, 'hold_time', raw.get('hold_time', self.hold), 0.0, unit=' s')
        if ramp + hold == 0:
            raise where.fail('hold_time', hold, 'ramp_time + hold_time must be > 0 s')
        repeat = _count(where, 'repeat', raw.get('repeat', 1), 1)
        # Count before generating anything: a typo in points must not take minutes or GBs.
        field, shown, n_targets = self._targets_of(where, key, raw[key])
        total = (before + n_targets * repeat) * self.repeat
        if total > MAX_STEPS:
            raise where.fail(field, shown, f'at most {MAX_STEPS} explicit steps in one trial '
                             f'(MAX_STEPS); with it the trial has {total} ({before} before this '
                             f'step + {n_targets} targets x repeat {repeat}, all x trial repeat '
                             f'{self.repeat})')
        # [(kind, values in SI, generated-by or None, value shown in refusals)]
        targets = getattr(self, '_' + key)(where, raw[key])
        steps = []
        for n, (kind, values, note, shown) in enumerate(targets, start=1):
            label = f'step {i}' + (f' ({key} point {n}/{len(targets)})'
                                   if len(targets) > 1 else '')
            angles, lengths = self._check(where, kind, values, note, shown, label)
            steps.append(Step(i, label, kind, angles, lengths, ramp, hold))
        self.last_lengths = steps[-1].lengths
        return steps * repeat

    # --- target kinds: each returns [(kind, values in SI, description for messages)] -------

    def _motor_angles(self, where: _Where, value: Any):
        v = _vector(where, MOTOR_ANGLES, value, self.limits.n_motors, self.au_name) * self.au
        return [(MOTOR_ANGLES, v, None, value)]

    def _cable_lengths(self, where: _Where, value: Any):
        v = _vector(where, CABLE_LENGTHS, value, self.limits.n_motors, self.lu_name) * self.lu
        return [(CABLE_LENGTHS, v, None, value)]

    def _tip(self, where: _Where, value: Any):
        rule = (f'[x, y, z] in {self.lu_name}, or {{position: [x, y, z], orientation: [qx, '
                'qy, qz, qw]}')
        orientation = None
        if isinstance(value, dict):
            spec = self._mapping(where, 'tip', value, {'position', 'orientation'})
            if 'position' not in spec:
                raise where.fail('tip.position', None, f'required: {rule}')
            position = _vector(where, 'tip.position', spec['position'], 3, self.lu_name)
            if 'orientation' in spec:
                q = _vector(where, 'tip.orientation', spec['orientation'], 4,
                            'quaternion x, y, z, w')
                if not np.linalg.norm(q) > 1e-9:
                    raise where.fail('tip.orientation', spec['orientation'],
                                     'a quaternion [qx, qy, qz, qw] of non-zero norm')
                orientation = q / np.linalg.norm(q)
        elif isinstance(value, (list, tuple)):
            position = _vector(where, 'tip', value, 3, self.lu_name)
        else:
            raise where.fail('tip', value, rule)
        return [self._tip_target(where, 'tip', value, position * self.lu, orientation,
                                 self.last_lengths)]

    def _tip_path(self, where: _Where, value: Any):
        key = 'tip_path'
        if isinstance(value, list):
            points = [_vector(where, f'{key}[{n}]', p, 3, self.lu_name) * self.lu
                      for n, p in enumerate(value)]
        else:
            spec = self._mapping(where, key, value, {'circle'})
            if 'circle' not in spec:
                raise where.fail(key, value, f'a list of tip positions [x, y, z] '
                                 f'[{self.lu_name}], or {{circle: {{center, radius, angle, '
                                 'points}}')
            points = self._tip_circle(where, spec['circle'])
        out = []
        start = self.last_lengths
        for n, position in enumerate(points, start=1):
            shown = (position / self.lu).tolist()
            target = self._tip_target(where, f'{key} (point {n}/{len(points)})', shown,
                                      position, None, start)
            start = target[1]                     # follow: each from the previous solution
            out.append(target)
        return out

    def _tip_circle(self, where: _Where, value: Any) -> List[np.ndarray]:
        key = 'tip_path.circle'
        spec = self._mapping(where, key, value, {'center', 'radius', 'angle', 'points'})
        for field in ('center', 'radius'):
            if field not in spec:
                raise where.fail(f'{key}.{field}', None, f'required (in {self.lu_name})')
        center = _vector(where, f'{key}.center', spec['center'], 3, self.lu_name) * self.lu
        radius = _number(where, f'{key}.radius', spec['radius'], 0.0, strict=True,
                         unit=f' {self.lu_name}') * self.lu
        full_turn = [0.0, 2 * math.pi / self.au]
        a0, a1 = _range_or_max(where, f'{key}.angle', spec.get('angle', full_turn), self.au,
                               self.au_name, pair=True, allow_max=False)
        points = _count(where, f'{key}.points', spec.get('points', 24), 2)
        return [center + radius * np.array([math.cos(a), math.sin(a), 0.0])
                for a in np.linspace(a0, a1, points)]

    def _tip_target(self, where: _Where, field: str, shown: Any, position: np.ndarray,
                    orientation: Optional[np.ndarray], start: Optional[np.ndarray]):
        """Solve one tip target [m] into cable lengths; refuse it if it is not reachable."""
        spool = self.limits.spool
        try:
            solution = solve_tip(self.limits.model, spool, position, orientation, start,
                                 list(spool.names), **TIP_SOLVE_OPTIONS)
        except ValueError as exc:
            raise where.fail(field, shown, f'the tip solve refuses it: {exc}') from None
        if not solution.reachable:
            unit = self.lu_name
            nearest = [float(f'{v:.6g}') for v in solution.tip_position / self.lu]
            distance = solution.result.distance / self.lu
            what, turn = 'position', ''
            if orientation is not None:
                what = 'pose'
                turn = f' and {solution.result.orientation_residual:.6g} rad turned'
            raise where.fail(field, shown, f'a tip {what} the robot can reach; the nearest '
                             f'reachable tip found is {nearest} {unit}, {distance:.6g} {unit} '
                             f'away{turn} ({solution.limit})')
        note = f'tip {(position / self.lu).tolist()} {self.lu_name}'
        return (CABLE_LENGTHS, solution.cable_lengths, note, shown)

    def _mapping(self, where: _Where, key: str, value: Any, allowed: set) -> Dict[str, Any]:
        if not isinstance(value, dict):
            raise where.fail(key, value, f'a mapping with keys {sorted(allowed)}')
        unknown = sorted(set(value) - allowed, key=str)
        if unknown:
            raise where.fail(f'{key}.{unknown[0]}', value[unknown[0]],
                             f'not a key of {key}; known keys: {sorted(allowed)}')
        return value

    def _arc(self, where: _Where, key: str, spec: Mapping[str, Any]) -> np.ndarray:
        n = self.limits.model.geometry.n_sections
        if 'arc_length' not in spec:
            return self.limits.rest_arc_lengths()
        arc = _per_section(where, f'{key}.arc_length', spec['arc_length'], n, self.lu,
                           self.lu_name)
        for k, a in enumerate(arc):
            if a <= 0:
                raise where.fail(f'{key}.arc_length', spec['arc_length'],
                                 f'every section > 0 {self.lu_name} (section {k + 1})')
        return arc

    def _section(self, where: _Where, key: str, spec: Mapping[str, Any]) -> int:
        n = self.limits.model.geometry.n_sections
        k = spec.get('section', 1)
        if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= n:
            raise where.fail(f'{key}.section', k, f'an integer in 1..{n}')
        return k - 1

    def _bend_target(self, where: _Where, key: str, theta, phi, arc, note: str):
        try:
            q = self.limits.bend_lengths(theta, phi, arc)
        except ValueError as exc:
            raise where.fail(key, note, f'the model cannot invert it: {exc}') from None
        return (CABLE_LENGTHS, q, note, note)

    def _bend(self, where: _Where, value: Any):
        spec = self._mapping(where, 'bend', value, {'bend_angle', 'bending_plane', 'arc_length'})
        n = self.limits.model.geometry.n_sections
        for field in ('bend_angle', 'bending_plane'):
            if field not in spec:
                raise where.fail(f'bend.{field}', None, 'required (angle per section or one '
                                 f'for all, in {self.au_name})')
        theta = _per_section(where, 'bend.bend_angle', spec['bend_angle'], n, self.au,
                             self.au_name)
        if np.any(theta < 0):
            raise where.fail('bend.bend_angle', spec['bend_angle'], f'>= 0 {self.au_name}')
        phi = _per_section(where, 'bend.bending_plane', spec['bending_plane'], n, self.au,
                           self.au_name)
        arc = self._arc(where, 'bend', spec)
        return [self._bend_target(where, 'bend', theta, phi, arc, f'bend {dict(spec)}')]

    def _one_section(self, k: int, n: int, theta: float, phi: float):
        t, p = np.zeros(n), np.zeros(n)
        t[k], p[k] = theta, phi
        return t, p

    def _max(self, where: _Where, field: str, value: Any, planes, arc, k: int) -> float:
        try:
            return min(self.limits.max_bend_angle(p, arc, k) for p in planes)
        except ValueError as exc:
            raise where.fail(field, value, str(exc)) from None

    def _bending_sweep(self, where: _Where, value: Any):
        key = 'bending_sweep'
        spec = self._mapping(where, key, value, {'bend_angle', 'bending_plane', 'points',
                                                 'arc_length', 'section'})
        n = self.limits.model.geometry.n_sections
        k = self._section(where, key, spec)
        arc = self._arc(where, key, spec)
        phi = _number(where, f'{key}.bending_plane', spec.get('bending_plane', 0.0)) * self.au
        lo, hi = _range_or_max(where, f'{key}.bend_angle', spec.get('bend_angle', [0, 'max']),
                               self.au, self.au_name, pair=True, allow_max=True)
        if hi == 'max':
            hi = self._max(where, f'{key}.bend_angle', spec.get('bend_angle'), [phi], arc, k)
        for field_value in (lo, hi):
            if field_value < 0:
                raise where.fail(f'{key}.bend_angle', spec.get('bend_angle'),
                                 f'[from, to] with both >= 0 {self.au_name}')
        points = _count(where, f'{key}.points', spec.get('points', 10), 2)
        out = []
        for theta in np.linspace(lo, hi, points):
            t, p = self._one_section(k, n, theta, phi)
            out.append(self._bend_target(where, key, t, p, arc,
                                         f'bend angle {theta:.6g} rad, plane {phi:.6g} rad'))
        return out

    def _circle(self, where: _Where, value: Any):
        key = 'circle'
        spec = self._mapping(where, key, value, {'bend_angle', 'bending_plane', 'points',
                                                 'arc_length', 'section'})
        n = self.limits.model.geometry.n_sections
        k = self._section(where, key, spec)
        arc = self._arc(where, key, spec)
        p0, p1 = _range_or_max(where, f'{key}.bending_plane',
                               spec.get('bending_plane', [0.0, 2 * math.pi / self.au]),
                               self.au, self.au_name, pair=True, allow_max=False)
        points = _count(where, f'{key}.points', spec.get('points', 24), 2)
        planes = np.linspace(p0, p1, points)
        if 'bend_angle' not in spec:
            raise where.fail(f'{key}.bend_angle', None, 'required: a number in '
                             f"{self.au_name} or 'max'")
        (theta,) = _range_or_max(where, f'{key}.bend_angle', spec['bend_angle'], self.au,
                                 self.au_name, pair=False, allow_max=True)
        if theta == 'max':
            theta = self._max(where, f'{key}.bend_angle', 'max', planes, arc, k)
        if theta < 0:
            raise where.fail(f'{key}.bend_angle', spec['bend_angle'], f'>= 0 {self.au_name}')
        out = []
        for phi in planes:
            t, p = self._one_section(k, n, theta, phi)
            out.append(self._bend_target(where, key, t, p, arc,
                                         f'bend angle {theta:.6g} rad, plane {phi:.6g} rad'))
        return out

    def _random(self, where: _Where, value: Any):
        key = 'random'
        spec = self._mapping(where, key, value, {'count', 'seed', 'fraction'})
        count = _count(where, f'{key}.count', spec.get('count', 10), 1)
        if 'seed' not in spec:
            raise where.fail(f'{key}.seed', None, 'required: an integer >= 0 (a random sweep '
                             'must be reproducible)')
        seed = _count(where, f'{key}.seed', spec['seed'], 0)
        fraction = _number(where, f'{key}.fraction', spec.get('fraction', 1.0), 0.0, strict=True)
        if fraction > 1:
            raise where.fail(f'{key}.fraction', fraction, 'a number in (0, 1]')
        spool = self.limits.spool
        mid = 0.5 * (spool.angle_min + spool.angle_max)
        half = 0.5 * fraction * (spool.angle_max - spool.angle_min)
        rng = np.random.default_rng(seed)
        out = []
        # Rejection sampling: uniform in the (shrunk) angle box, kept where the model agrees.
        for _ in range(100 * count):
            angles = mid + half * rng.uniform(-1.0, 1.0, spool.n_motors)
            if self.limits.angle_problem(angles) is None:
                out.append((MOTOR_ANGLES, angles, 'random', angles.tolist()))
                if len(out) == count:
                    return out
        raise where.fail(f'{key}.count', count, f'only {len(out)} valid samples found in '
                         f'{100 * count} draws: lower fraction or count')

    # --- the check shared by every target --------------------------------------------------

    def _check(self, where: _Where, kind: str, values: np.ndarray, note: Optional[str],
               shown: Any, label: str) -> Tuple[np.ndarray, np.ndarray]:
        spool = self.limits.spool
        field = kind if note is None else where.key
        if label != f'step {where.step}':
            field = f'{field} ({label.split("(", 1)[1].rstrip(")")})'
        if kind == MOTOR_ANGLES:
            angles, lengths = values, spool.angles_to_lengths(values)
            problem = self.limits.angle_problem(angles)
        else:
            angles, lengths = None, values
            problem = self.limits.length_problem(lengths)
        if problem is not None:
            raise where.fail(field, shown, problem)
        if angles is None:
            angles = spool.angles_for_lengths(lengths)     # the actuator's angles (on the limits)
        return np.asarray(angles, float), np.asarray(lengths, float)


def parse_trial(data: Any, limits: Optional[TrialLimits] = None,
                source: str = '<dict>', name: str = 'trial') -> Trial:
    """Validate and expand a trial given as parsed YAML.

    Parameters
    ----------
    data : dict
        The trial (see the module docstring for the schema).
    limits : TrialLimits, optional
        The robot to check against (default: the built-in paper robot).
    source : str
        Name of the origin, first in every message.
    name : str
        Trial name when ``data`` has none.

    Raises
    ------
    TrialError
        Naming the step, the field, the value and what is allowed.
    """
    if not isinstance(data, dict):
        raise TrialError(f'{source}: a trial file must be a mapping with a "steps" list, got '
                         f'{type(data).__name__}')
    limits = limits or TrialLimits.from_params({})
    steps = _Parser(data, limits, source).parse()
    return Trial(str(data.get('name', name)), str(data.get('description', '')), tuple(steps),
                 source)


def load_trial(path: Union[str, Path], limits: Optional[TrialLimits] = None) -> Trial:
    """Read, validate and expand a trial file (see the module docstring).

    Raises
    ------
    TrialError
        Missing file, bad YAML, or a refused step (named).
    """
    path = Path(path)
    data = read_yaml(path, 'trial file', TrialError)
    return parse_trial(data, limits, str(path), path.stem)
