"""Build cdsm_ros with colcon in a throw-away workspace and check the installed layout.

This is the ROS-native path (``colcon build`` in a workspace with the package under
``src/``), checked the way ``ros2 run`` and ``ros2 launch`` would look for things:
executables in ``lib/cdsm_ros``, the ament index marker, and ``package.xml``, ``config/`` and
``launch/`` in ``share/cdsm_ros``. Then one installed executable is run.

Usage: ``python tools/colcon_check.py [--keep]``
"""

import ast
import os
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile

SOURCE = Path(__file__).resolve().parent.parent
SKIP = {'.venv', '.git', 'build', 'install', 'log', '__pycache__', '.pytest_cache',
        '.hypothesis', 'out'}


def console_scripts() -> list:
    """Return the executable names declared in setup.py (read without running it)."""
    tree = ast.parse((SOURCE / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values):
                if isinstance(key, ast.Constant) and key.value == 'console_scripts':
                    return [ast.literal_eval(e).split('=')[0].strip() for e in value.elts]
    raise SystemExit('setup.py declares no console_scripts')


def main() -> int:
    """Build, check, report; exit status 1 on any missing piece."""
    keep = '--keep' in sys.argv
    ws = Path(tempfile.mkdtemp(prefix='cdsm_colcon_'))
    try:
        shutil.copytree(SOURCE, ws / 'src' / 'cdsm_ros',
                        ignore=lambda d, names: [n for n in names if n in SKIP])
        bindir = str(Path(sys.executable).parent)
        env = dict(os.environ, PATH=bindir + os.pathsep + os.environ.get('PATH', ''))
        proc = subprocess.run(
            [str(Path(bindir) / 'colcon'), 'build', '--event-handlers', 'console_direct-'],
            cwd=ws, env=env, capture_output=True, text=True)
        if proc.returncode != 0:
            print(proc.stdout[-4000:], proc.stderr[-4000:], sep='\n')
            print('colcon-check: colcon build FAILED')
            return 1
        prefix = ws / 'install' / 'cdsm_ros'
        expected = [prefix / 'lib' / 'cdsm_ros' / name for name in console_scripts()]
        expected += [
            prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'cdsm_ros',
            prefix / 'share' / 'cdsm_ros' / 'package.xml',
            prefix / 'share' / 'cdsm_ros' / 'LICENSE',
            prefix / 'share' / 'cdsm_ros' / 'config' / 'cdsm.yaml',
            prefix / 'share' / 'cdsm_ros' / 'config' / 'cdsm_hardware.yaml',
            prefix / 'share' / 'cdsm_ros' / 'launch' / 'cdsm.launch.py',
        ]
        missing = [str(p.relative_to(ws)) for p in expected if not p.exists()]
        not_exec = [str(p.relative_to(ws)) for p in expected[:len(console_scripts())]
                    if p.exists() and not os.access(p, os.X_OK)]
        if missing or not_exec:
            print('colcon-check: missing from the install:', *missing, sep='\n  ')
            if not_exec:
                print('colcon-check: not executable:', *not_exec, sep='\n  ')
            return 1
        site = next((prefix / 'lib').glob('python3*/site-packages'))
        run_env = dict(env, PYTHONPATH=str(site), AMENT_PREFIX_PATH=os.pathsep.join(
            [str(prefix), env.get('AMENT_PREFIX_PATH', '')]))
        fk = subprocess.run([str(prefix / 'lib' / 'cdsm_ros' / 'cdsm'), 'fk', '--units', 'mm',
                             '90', '70', '85'], env=run_env, capture_output=True, text=True,
                            cwd=ws)
        if fk.returncode != 0 or '"units": "mm"' not in fk.stdout:
            print(fk.stdout, fk.stderr, sep='\n')
            print('colcon-check: installed lib/cdsm_ros/cdsm did not run')
            return 1
        print(f'colcon-check: OK ({len(expected)} installed paths, lib/cdsm_ros/cdsm runs)')
        return 0
    finally:
        if keep:
            print(f'colcon-check: workspace kept at {ws}')
        else:
            shutil.rmtree(ws, ignore_errors=True)


if __name__ == '__main__':
    sys.exit(main())
