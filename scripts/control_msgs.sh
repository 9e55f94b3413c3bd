#!/usr/bin/env bash
# Build the control_msgs interfaces of interfaces/control_msgs into a pip venv (no wheel of
# control_msgs exists on PyPI), installing into the venv's own prefix: the libraries land in
# <venv>/lib (on the library path the ROS wheels set up), the Python package in its
# site-packages, the ament index entry under <venv>/share. Called by scripts/venv.sh with
# the venv as argument, only when the definitions changed. A ROS 2 install (colcon path of
# docs/install.md) uses its own control_msgs instead and never runs this.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv=$1
python="$venv/bin/python"
build="$venv/build/control_msgs"
mkdir -p "$build"
# The wheels' exported CMake targets name the include directories of the machine that built
# them; CMake stops on a missing one. Point them at this venv's Python and numpy.
py_include=$("$python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
np_include=$("$python" -c 'import numpy; print(numpy.get_include())')
for file in "$venv"/share/*/cmake/export_*__rosidl_generator_pyExport.cmake; do
  sed -i -e "s#/opt/python/cp311-cp311/include/python3.11#$py_include#g" \
         -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#$np_include#g" \
         "$file"
done
export AMENT_PREFIX_PATH="$venv" CMAKE_PREFIX_PATH="$venv" PATH="$venv/bin:$PATH"
cmake -S "$root/interfaces/control_msgs" -B "$build" -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_INSTALL_PREFIX="$venv" -DPython3_EXECUTABLE="$python" -DBUILD_TESTING=OFF \
  > "$build.log" 2>&1 || { cat "$build.log" >&2; exit 1; }
cmake --build "$build" -j "$(nproc)" >> "$build.log" 2>&1 || { tail -50 "$build.log" >&2; exit 1; }
cmake --install "$build" >> "$build.log" 2>&1 || { tail -50 "$build.log" >&2; exit 1; }
