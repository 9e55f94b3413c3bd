#!/usr/bin/env bash
# Create or refresh .venv with everything the main job and the tests need.
# Sourced by scripts/main and scripts/test; safe to run again (does nothing when up to date).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv="$root/.venv"
stamp="$venv/.anat_control-installed"
want=$(cat "$root/setup.py" "$root/requirements/"*.txt | sha256sum | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "[venv] installing into $venv (about a minute the first time)" >&2
  python3 -m venv "$venv"
  "$venv/bin/python" -m pip install -q --disable-pip-version-check \
    -r "$root/requirements/ros-jazzy-pypi.txt" -r "$root/requirements/dev.txt"
  "$venv/bin/python" -m pip install -q --disable-pip-version-check -e "$root"
  echo "$want" > "$stamp"
fi
# DDS stays on this machine; logs go under the venv, not ~/.ros.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_LOG_DIR="${ROS_LOG_DIR:-$venv/ros_log}"
export AMENT_PREFIX_PATH="$venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export MPLBACKEND=Agg
export PATH="$venv/bin:$PATH"
