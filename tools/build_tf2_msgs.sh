#!/usr/bin/env bash
# Build the standard tf2_msgs interface (msg/TFMessage.msg of tools/tf2_msgs/) with the rosidl
# generator wheels of requirements.txt and install it into the venv prefix, so that
# `from tf2_msgs.msg import TFMessage` works and the kinematics node can broadcast TF. The
# PyPI wheels of ROS 2 Jazzy have no tf2_msgs; on a ROS install the real package is used.
#
# Quick when nothing changed: a stamp in the venv holds a hash of the inputs (this script,
# tools/tf2_msgs/, the ros-* pins of requirements.txt, the interpreter), and the build is
# skipped while it matches and the package imports. Without a C/C++ compiler it builds
# nothing and says so (the node then runs without TF); a failed build fails the set-up.
# Needs cmake >= 3.16: the machine's, else the pinned one of tools/tf2_msgs/requirements-cmake.txt
# from PyPI into the venv. CMAKE=/path/to/cmake picks another.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=${VENV:-.venv}
prefix=$(cd "$venv" && pwd)
py="$prefix/bin/python"
src=tools/tf2_msgs
build="$prefix/build/tf2_msgs"
stamp="$prefix/.cdsm-tf2_msgs"
log="$prefix/build/tf2_msgs.log"

imports() {
  "$py" -c 'from tf2_msgs.msg import TFMessage; TFMessage.__class__.__import_type_support__()' \
    >/dev/null 2>&1
}

key=$( { cat tools/build_tf2_msgs.sh "$src/CMakeLists.txt" "$src/package.xml" "$src"/msg/*.msg
         grep -i '^ros-' requirements.txt; "$py" -c 'import sys; print(sys.version)'
       } | sha256sum | cut -d' ' -f1)
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$key" ] && imports; then
  echo "setup: tf2_msgs up to date"
  exit 0
fi

cc=${CC:-cc}
cxx=${CXX:-c++}
if ! command -v "$cc" >/dev/null || ! command -v "$cxx" >/dev/null; then
  echo "setup: WARNING: no C/C++ compiler ($cc, $cxx): tf2_msgs not built, so no TF" \
    "(apt-get install build-essential, then make setup)" >&2
  exit 0
fi
cmake=${CMAKE:-$(command -v cmake || true)}
version=$([ -n "$cmake" ] && "$cmake" --version 2>/dev/null | awk 'NR == 1 {print $3}' || true)
if [ -z "$version" ] \
    || [ "$(printf '%s\n' 3.16 "$version" | sort -V | head -n 1)" != 3.16 ]; then
  echo "setup: installing cmake from PyPI ($(grep -v '^#' "$src/requirements-cmake.txt"))"
  "$py" -m pip install --quiet --disable-pip-version-check -r "$src/requirements-cmake.txt"
  cmake="$prefix/bin/cmake"
fi

echo "setup: building tf2_msgs (TFMessage) with rosidl into $venv (about a minute)"
start=$(date +%s)
rm -rf "$build"
mkdir -p "$build"
rm -f "$stamp"
# The generators run as Python scripts of the venv; the ament index is the venv's.
export PATH="$prefix/bin:$PATH" AMENT_PREFIX_PATH="$prefix" CMAKE_PREFIX_PATH="$prefix"
if ! { "$cmake" -S "$src" -B "$build" -DCMAKE_BUILD_TYPE=Release -DBUILD_TESTING=OFF \
         -DCMAKE_C_COMPILER="$cc" -DCMAKE_CXX_COMPILER="$cxx" \
         -DCMAKE_INSTALL_PREFIX="$prefix" -DCMAKE_PREFIX_PATH="$prefix" \
         -DPython3_EXECUTABLE="$py" -DPython3_FIND_VIRTUAL=ONLY \
       && "$cmake" --build "$build" --parallel "$(nproc 2>/dev/null || echo 2)" \
       && "$cmake" --install "$build"; } >"$log" 2>&1; then
  tail -n 40 "$log" >&2
  echo "setup: building tf2_msgs failed (full log: $log)" >&2
  exit 1
fi
if ! imports; then
  "$py" -c 'from tf2_msgs.msg import TFMessage; TFMessage.__class__.__import_type_support__()' \
    >&2 || true
  echo "setup: tf2_msgs was built but does not import (log: $log)" >&2
  exit 1
fi
echo "$key" >"$stamp"
echo "setup: tf2_msgs built and installed in $(( $(date +%s) - start )) s"
