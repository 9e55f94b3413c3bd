#!/usr/bin/env bash
# Create or refresh .venv with everything the main job and the tests need, then put it on
# PATH with the ROS 2 environment. Sourced by scripts/main and scripts/test (and by hand:
# `source scripts/venv.sh`); does nothing but the exports when the venv is up to date.
_anat_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
_anat_venv="$_anat_root/.venv"
# The install runs in a subshell, so its `set -e` does not leak into the caller's shell.
(
  set -euo pipefail
  stamp="$_anat_venv/.anat_control-installed"
  want=$(cat "$_anat_root/setup.py" "$_anat_root/requirements/"*.txt | sha256sum | cut -d' ' -f1)
  if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    echo "[venv] installing into $_anat_venv (about a minute the first time)" >&2
    python3 -m venv "$_anat_venv"
    "$_anat_venv/bin/python" -m pip install -q --disable-pip-version-check \
      -r "$_anat_root/requirements/ros-jazzy-pypi.txt" -r "$_anat_root/requirements/dev.txt" \
      -r "$_anat_root/requirements/ros-jazzy-build.txt"
    # the build tools are the venv's (requirements/dev.txt): no isolated build environment
    "$_anat_venv/bin/python" -m pip install -q --disable-pip-version-check --no-build-isolation \
      -e "$_anat_root"
    echo "$want" > "$stamp"
  fi
  # control_msgs has no wheel: build it from interfaces/control_msgs into the venv, again only
  # when its definitions (or the build script) change (about a minute).
  msgs_stamp="$_anat_venv/.control_msgs-built"
  msgs_want=$(cd "$_anat_root" && find interfaces/control_msgs scripts/control_msgs.sh -type f \
    | LC_ALL=C sort | xargs sha256sum | sha256sum | cut -d' ' -f1)
  if [ ! -f "$msgs_stamp" ] || [ "$(cat "$msgs_stamp")" != "$msgs_want" ]; then
    echo "[venv] building control_msgs into $_anat_venv" >&2
    bash "$_anat_root/scripts/control_msgs.sh" "$_anat_venv"
    echo "$msgs_want" > "$msgs_stamp"
  fi
) || { echo "[venv] setting up $_anat_venv failed" >&2; return 1 2>/dev/null || exit 1; }
# DDS stays on this machine; logs go under the venv, not ~/.ros.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_LOG_DIR="${ROS_LOG_DIR:-$_anat_venv/ros_log}"
export AMENT_PREFIX_PATH="$_anat_venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export MPLBACKEND=Agg
export PATH="$_anat_venv/bin:$PATH"
unset _anat_root _anat_venv
