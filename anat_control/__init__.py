"""NTSOSM-TDE control of robot arms under uncertainty (the paper's ANAT-3, the UR5e, the
Panda, any URDF/MJCF arm), offline and as ROS 2 nodes.

The subpackages are layers (README, "Layout"; docs/architecture.md): laws, arms, references,
the controller's core, the simulator, the tuning, the configuration and the bags are numpy
and numba without rclpy; :mod:`anat_control.nodes` holds the rclpy nodes and clients, and
:mod:`anat_control.tools` the command lines (bringup, lifecycle and send_trajectory start
rclpy). The top-level modules are the shared definitions (:mod:`.params`, :mod:`.settings`,
:mod:`.paths`, :mod:`.topics`) and forwarding modules that keep ``python -m
anat_control.<tool>`` working (each runs its tool in :mod:`anat_control.tools`).
"""
__version__ = '0.1.0'
