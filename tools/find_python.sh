#!/usr/bin/env bash
# Print the path of a CPython 3.10-3.13 interpreter (the range the ROS 2 Jazzy wheels support).
# Honours $PYTHON when it is set; otherwise tries the newest first, then pyenv's installs.
set -u
ok() { "$1" -c 'import sys; sys.exit(0 if (3, 10) <= sys.version_info[:2] <= (3, 13) else 1)' \
    >/dev/null 2>&1; }
if [ -n "${PYTHON:-}" ]; then
  ok "$PYTHON" && { command -v "$PYTHON"; exit 0; }
  echo "PYTHON=$PYTHON is not a CPython 3.10-3.13" >&2; exit 1
fi
for c in python3.13 python3.12 python3.11 python3.10 python3; do
  p=$(command -v "$c" 2>/dev/null) && ok "$p" && { echo "$p"; exit 0; }
done
for p in "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.1[0-3]*/bin/python3; do
  [ -x "$p" ] && ok "$p" && { echo "$p"; exit 0; }
done
echo "no CPython 3.10-3.13 found: install one (e.g. apt-get install python3 python3-venv)" >&2
exit 1
