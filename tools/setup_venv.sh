#!/usr/bin/env bash
# Create or refresh .venv: pinned ROS 2 Jazzy wheels and tools, the package (editable), and the
# ROS layout under the venv prefix so `ros2 run cdsm_ros <exe>` and
# get_package_share_directory('cdsm_ros') find it; then tf2_msgs (tools/build_tf2_msgs.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
venv=${VENV:-.venv}
py=$(tools/find_python.sh)
if [ ! -x "$venv/bin/python" ] || ! tools/find_python.sh >/dev/null 2>&1 \
    || ! PYTHON="$venv/bin/python" tools/find_python.sh >/dev/null 2>&1; then
  echo "setup: creating $venv with $py ($("$py" --version 2>&1))"
  rm -rf "$venv"
  "$py" -m venv "$venv" || {
    echo "setup: '$py -m venv' failed; on Debian/Ubuntu: apt-get install python3-venv" >&2
    exit 1
  }
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --upgrade 'pip>=23'
echo "setup: installing pinned requirements (requirements.txt)"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r requirements.txt
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps \
  --no-build-isolation -e .
"$venv/bin/python" tools/install_ros_layout.py "$venv"
# tf2_msgs (not on PyPI) from its interface definition with the rosidl wheels; skipped when
# nothing changed.
VENV="$venv" tools/build_tf2_msgs.sh
echo "setup: ready ($("$venv/bin/python" --version), $venv)"
