# rosdep keys for anat_control's Python dependencies that rosdistro's rosdep/python.yaml does
# not resolve to a version setup.py accepts on the platforms ROS 2 Jazzy targets. Each
# installs the PyPI package of the same name with pip; setup.py's install_requires gives the
# minimum versions. (Read against ros/rosdistro at commit
# 8468e88ccd523427f9131e39d2af0938f1c298b2, 2026-08-22.)
#
# Register this file once per machine (see docs/install.md):
#   echo "yaml file://$PWD/rosdep/anat_control.yaml" | \
#     sudo tee /etc/ros/rosdep/sources.list.d/50-anat-control.list
#   rosdep update
#
# python3-numba-pip: rosdistro's python3-numba installs the apt package on Debian and Ubuntu,
#   but that numba is older than setup.py's numba>=0.59: 0.56.4 on Debian 12 (apt-cache
#   policy, measured), 0.58.1 on Ubuntu 24.04 noble (Jazzy's Ubuntu; its archive's version).
# python3-mcap-pip, python3-zstandard-pip, python3-lz4-pip: no key in rosdistro (its lz4 and
#   zstd keys are the C libraries); the bag reader imports zstandard and lz4 itself.
# python3-dask-distributed-pip: Dask and its distributed scheduler, together, at versions the
#   apt packages of Jazzy's Ubuntu do not have (the tuning lab's engine).
# python3-rosbags-pip: rosdistro has this key in recent versions; it is repeated here so
#   that an older rosdistro cache resolves it too (rosdep takes the first definition it
#   finds, and the default sources come first, so the two never disagree).
# python3-mujoco-pip and python3-tqdm come from rosdistro (pip mujoco on Debian and Ubuntu;
#   apt python3-tqdm, 4.64 on Debian 12, above setup.py's tqdm>=4.60).
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  fedora:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
python3-zstandard-pip:
  debian:
    pip:
      packages: [zstandard]
  fedora:
    pip:
      packages: [zstandard]
  ubuntu:
    pip:
      packages: [zstandard]
python3-lz4-pip:
  debian:
    pip:
      packages: [lz4]
  fedora:
    pip:
      packages: [lz4]
  ubuntu:
    pip:
      packages: [lz4]
python3-numba-pip:
  debian:
    pip:
      packages: [numba]
  fedora:
    pip:
      packages: [numba]
  ubuntu:
    pip:
      packages: [numba]
python3-rosbags-pip:
  debian:
    pip:
      packages: [rosbags]
  fedora:
    pip:
      packages: [rosbags]
  ubuntu:
    pip:
      packages: [rosbags]
python3-dask-distributed-pip:
  debian:
    pip:
      packages: [dask, distributed]
  fedora:
    pip:
      packages: [dask, distributed]
  ubuntu:
    pip:
      packages: [dask, distributed]
