"""NTSOSM-TDE control of uncertain robot arms (ANAT-3 stand-in), with ROS 2 nodes.

The top-level modules are pure numpy/numba logic and import no rclpy; the ROS 2 nodes live
in :mod:`anat_control.nodes`.
"""
__version__ = '0.1.0'
