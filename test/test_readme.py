"""The README's quoted examples against what the commands print now (cheap, deterministic)."""

from decimal import Decimal
import json
import os
from pathlib import Path
import re
import subprocess
import sys
from typing import Any, List

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / 'README.md').read_text(encoding='utf-8')
CDSM = [sys.executable, '-c',
        'import sys; from cdsm_ros.entry import cdsm; sys.argv[0] = "cdsm"; sys.exit(cdsm())']


def _env() -> dict:
    return dict(os.environ, AMENT_PREFIX_PATH=str(ROOT / '.venv'),
                ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')


def _blocks() -> List[str]:
    """Every fenced code block of the README, without its fences."""
    return re.findall(r'^```[a-z]*\n(.*?)^```', README, flags=re.M | re.S)


def _block_after(marker: str) -> str:
    """Return the first code block after the text ``marker``."""
    start = README.index(marker)
    return re.search(r'^```[a-z]*\n(.*?)^```', README[start:], flags=re.M | re.S).group(1)


def _cdsm(*args: str, cwd: Path = ROOT, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run(CDSM + list(args), cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=_env())


def _check_shown(shown: Any, actual: Any, where: str) -> None:
    """Each number shown equals the actual one to the digits shown; ``"..."`` cuts a list."""
    if isinstance(shown, dict):
        assert set(shown) == set(actual), where
        for key in shown:
            _check_shown(shown[key], actual[key], f'{where}.{key}')
    elif isinstance(shown, list):
        if shown and shown[-1] == '...':
            shown = shown[:-1]
        else:
            assert len(shown) == len(actual), where
        for i, value in enumerate(shown):
            _check_shown(value, actual[i], f'{where}[{i}]')
    elif isinstance(shown, Decimal):
        digits = max(0, -shown.as_tuple().exponent)
        assert abs(float(shown) - actual) <= 0.5 * 10 ** -digits + 1e-12, \
            f'README shows {where} = {shown}, the command prints {actual}'
    else:
        assert shown == actual, where


def test_fk_json_is_what_cdsm_fk_prints():
    shown = json.loads(_block_after('`cdsm fk --units mm 90 70 85` prints'),
                       parse_float=Decimal, parse_int=Decimal)
    done = _cdsm('fk', '--units', 'mm', '90', '70', '85')
    assert done.returncode == 0, done.stderr
    _check_shown(shown, json.loads(done.stdout), 'fk')


def test_ik_json_is_what_cdsm_ik_prints():
    shown = json.loads(_block_after('`cdsm ik --units mm\n20 0 80` prints'),
                       parse_float=Decimal, parse_int=Decimal)
    done = _cdsm('ik', '--units', 'mm', '20', '0', '80')
    assert done.returncode == 0, done.stderr
    _check_shown(shown, json.loads(done.stdout), 'ik')
    # The limit quoted for the unreachable example.
    quoted = re.search(r'`cdsm ik --units mm 60 0\n60`: `(.*?)`\)', README, flags=re.S).group(1)
    done = _cdsm('ik', '--units', 'mm', '60', '0', '60')
    assert done.returncode == 3
    assert json.loads(done.stdout)['limit'] == ' '.join(quoted.split())


def test_unreachable_tip_refusal_is_what_the_trial_check_prints(tmp_path):
    quoted = re.search(r"`(step 2 \(tip\): field 'tip' = .*?); \.\.\.\)`", README,
                       flags=re.S).group(1)
    (tmp_path / 'far.yaml').write_text('length_unit: mm\nsteps:\n  - motor_angles: [0, 0, 0]\n'
                                       '  - tip: [200, 0, 50]\n', encoding='utf-8')
    done = _cdsm('trial', 'far.yaml', '--check', cwd=tmp_path)
    assert done.returncode == 2 and done.stdout == ''
    assert ' '.join(quoted.split()) in done.stderr


def test_bad_yaml_error_is_what_cdsm_trial_prints(tmp_path):
    block = _block_after('YAML aliases (`*name`) are refused')
    lines = block.splitlines()
    cat = lines.index('$ cat bad.yaml')
    run = lines.index('$ cdsm trial bad.yaml')
    (tmp_path / 'bad.yaml').write_text('\n'.join(lines[cat + 1:run]) + '\n', encoding='utf-8')
    done = _cdsm('trial', 'bad.yaml', cwd=tmp_path)
    assert done.returncode == 2
    assert done.stdout == ''
    assert done.stderr.strip() == lines[run + 1].strip()


def test_paper_table_is_what_cdsm_run_once_prints():
    block = _block_after('prints, for each, the measured tip beside the paper')
    shown = block.splitlines()
    done = _cdsm('run', '--once', timeout=60)
    assert done.returncode == 0, done.stderr
    printed = done.stdout.splitlines()
    assert printed == shown[:len(printed)]
    assert shown[len(printed):] == ['serving: topics and services are up; Ctrl-C to stop']


def test_shapes_and_workspace_examples_write_into_a_new_folder(tmp_path):
    tour = _block_after("## A newcomer's tour")
    shapes = re.search(r'cdsm (shapes .*)', tour).group(1).split()
    out = shapes[shapes.index('-o') + 1]
    assert out.startswith('out/')
    done = _cdsm(*shapes, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / out).is_file()
    assert json.loads(done.stdout)['output'] == out
    workspace = re.search(r'cdsm (workspace [^#]*)', tour).group(1).split()
    plot = workspace[workspace.index('--plot') + 1]
    done = _cdsm(*workspace, '--samples', '200', cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / plot).is_file()


def test_tour_files_go_into_an_ignored_folder():
    tour = _block_after("## A newcomer's tour")
    written = re.findall(r'(?:--plot|-o|--record|report) (\S+)', tour)
    assert len(written) == 4, written
    for path in written:
        assert path.startswith('out/'), path
        ignored = subprocess.run(['git', 'check-ignore', '-q', path], cwd=ROOT)
        assert ignored.returncode == 0, f'{path} is not ignored by git'


def test_no_run_dependent_count_is_shown_as_a_number():
    for block in _blocks():
        assert not re.search(r'^recorded \d+ messages', block, flags=re.M), block


def test_editable_install_prints_no_setuptools_banner(tmp_path):
    """``make setup``'s ``pip install -e .`` builds an editable wheel with this backend."""
    code = ('import sys; from setuptools import build_meta; '
            'build_meta.build_editable(sys.argv[1])')
    done = subprocess.run([sys.executable, '-c', code, str(tmp_path)], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    said = done.stdout + done.stderr
    for banner in ('Warning', 'InformationOnly', 'Editable installation.', 'be careful'):
        assert banner not in said, said       # pip shows InformationOnly as BuildBackendWarning
    assert list(tmp_path.glob('*.whl'))


def test_workspace_figures_are_what_cdsm_workspace_prints():
    text = re.sub(r'\s+', ' ', README[README.index('**Workspace.**'):])
    figures = re.search(r'reach \*\*([\d.]+) mm\*\*.*? ellipsoid .*?\) ([\d,]+) mm\^3, '
                        r'convex hull ([\d,]+) mm\^3', text)
    reach, ellipsoid, hull = (float(f.replace(',', '')) for f in figures.groups())
    done = _cdsm('workspace', timeout=120)
    assert done.returncode == 0, done.stderr
    stats = json.loads(done.stdout)
    assert round(stats['reach'] * 1e3, 2) == reach
    assert round(stats['ellipsoid']['volume'] * 1e9) == ellipsoid
    assert round(stats['convex_hull']['volume'] * 1e9, -2) == hull
