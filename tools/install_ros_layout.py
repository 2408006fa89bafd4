"""Lay out the ROS 2 install tree of cdsm_ros inside a venv prefix.

``pip install -e .`` puts console scripts in ``<venv>/bin``; ``ros2 run`` looks in
``<prefix>/lib/<package>/`` and ``get_package_share_directory`` needs the ament index marker
and ``share/<package>``. This script adds both, pointing back at the source tree, so the
editable install behaves like a colcon ``--symlink-install``: real directories holding
symlinks to the files (ros2launch's walk of the share directory does not follow a
symlinked directory, so ``ros2 launch cdsm_ros cdsm.launch.py`` would find nothing).

Usage: ``python tools/install_ros_layout.py VENV``
"""

from importlib import metadata
import os
from pathlib import Path
import sys

PACKAGE = 'cdsm_ros'
SOURCE = Path(__file__).resolve().parent.parent


def _link(target: Path, link: Path) -> None:
    """Make ``link`` a symlink to ``target``, replacing whatever was there."""
    link.parent.mkdir(parents=True, exist_ok=True)
    if link.is_symlink() or link.is_file():
        link.unlink()
    elif link.is_dir():
        raise SystemExit(f'{link} is a directory; remove it and run setup again')
    link.symlink_to(target)


def _mirror(source: Path, target: Path) -> None:
    """Make ``target`` a real directory tree of symlinks to the files under ``source``."""
    if target.is_symlink() or target.is_file():
        target.unlink()            # an older layout linked the whole directory
    target.mkdir(parents=True, exist_ok=True)
    wanted = {path.relative_to(source) for path in source.rglob('*')}
    for path in sorted(target.rglob('*'), reverse=True):   # stale entries go
        if path.relative_to(target) not in wanted:
            if path.is_dir() and not path.is_symlink():
                path.rmdir()
            else:
                path.unlink()
    for rel in sorted(wanted):
        if (source / rel).is_dir():
            (target / rel).mkdir(parents=True, exist_ok=True)
        else:
            _link(source / rel, target / rel)


def main(argv: list[str]) -> int:
    """Create ``lib/cdsm_ros`` wrappers and the ``share`` tree under the venv in ``argv[1]``."""
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    prefix = Path(argv[1]).resolve()
    scripts = [ep for ep in metadata.distribution(PACKAGE).entry_points
               if ep.group == 'console_scripts']
    lib = prefix / 'lib' / PACKAGE
    lib.mkdir(parents=True, exist_ok=True)
    for ep in scripts:
        wrapper = lib / ep.name
        module, func = ep.value.split(':')
        wrapper.write_text(
            f'#!{prefix / "bin" / "python"}\n'
            f'import sys\nfrom {module} import {func}\n\n'
            # The guard: a multiprocessing child that re-imports this file must not run it.
            f"if __name__ == '__main__':\n    sys.exit({func}())\n")
        wrapper.chmod(0o755)
    share = prefix / 'share' / PACKAGE
    for name in ('package.xml', 'LICENSE'):
        _link(SOURCE / name, share / name)
    for name in ('config', 'launch'):
        _mirror(SOURCE / name, share / name)
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.touch()
    print(f'ros layout: {len(scripts)} executables in {os.path.relpath(lib)}, '
          f'share in {os.path.relpath(share)}')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
