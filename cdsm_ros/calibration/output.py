"""The fitted params file: ROS 2 params-file YAML that ``--params`` loads as is."""

from __future__ import annotations

import datetime
from pathlib import Path
import textwrap
from typing import Any, Dict, Mapping, Union

import yaml

from cdsm_ros.calibration.fit import Calibration
from cdsm_ros.params.file import load_params


def _nested(flat: Mapping[str, Any]) -> Dict[str, Any]:
    out: Dict[str, Any] = {}
    for key, value in flat.items():
        node = out
        *parents, leaf = key.split('.')
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = list(value) if isinstance(value, (list, tuple)) else value
    return out


def header(calibration: Calibration, bag: str, when: datetime.datetime) -> str:
    """Return the comment lines at the top of the file (bag, time, fit, residuals)."""
    b, a = calibration.before, calibration.after
    names = ', '.join(p.name for p in calibration.parameters)
    lines = [f'Calibrated by "cdsm calibrate" from the bag {bag}',
             f'on {when.isoformat(timespec="seconds")}, from {len(calibration.samples)} '
             f'tracker poses in {len(calibration.samples.windows)} holds.',
             f'Fitted: {names}.',
             f'Tip residual RMS per coordinate: {b.rms * 1e3:.4g} mm before, '
             f'{a.rms * 1e3:.4g} mm after (max distance {b.max_distance * 1e3:.4g} -> '
             f'{a.max_distance * 1e3:.4g} mm).',
             'The values not fitted are those of the params given to the calibration. Load '
             'it with --params (SI units: m, rad).']
    lines += [f'Warning: {w}' for w in calibration.warnings]
    return ''.join(f'# {part}\n' for line in lines
                   for part in textwrap.wrap(line, 96, break_long_words=False,
                                             break_on_hyphens=False))


def write_params(path: Union[str, Path], calibration: Calibration, bag: str,
                 when: datetime.datetime) -> Path:
    """Write the fitted parameters (every value of ``calibration.params``) under ``/**``.

    The file is read back with :func:`~cdsm_ros.params.file.load_params` before it is
    kept, so a file that does not load is never left behind.

    Raises
    ------
    ValueError
        The file cannot be written or does not read back the same.
    """
    path = Path(path)
    body = yaml.safe_dump({'/**': {'ros__parameters': _nested(calibration.params)}},
                          sort_keys=False, default_flow_style=None, width=99)
    tmp = path.with_name(path.name + '.tmp')
    try:
        tmp.write_text(header(calibration, bag, when) + body, encoding='utf-8')
        back = load_params(tmp, 'cdsm')
        if back != {k: list(v) if isinstance(v, tuple) else v
                    for k, v in calibration.params.items()}:
            raise ValueError(f'{path}: the written file does not read back the same values')
        tmp.replace(path)
    except OSError as exc:
        raise ValueError(f'cannot write {path}: {exc.strerror}') from None
    finally:
        if tmp.exists():
            tmp.unlink()
    return path
