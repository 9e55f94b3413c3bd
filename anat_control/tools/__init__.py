"""The command lines: simulate, bringup, analyze, send_trajectory, lifecycle, tune and
robustness (each a ``main(argv)``: console scripts and ``python -m anat_control.<name>``),
their shared parser and progress bar (:mod:`.cli`), and ROS_DOMAIN_ID claims
(:mod:`.domains`). Only bringup and the clients (lifecycle, send_trajectory, through
:mod:`anat_control.nodes`) use rclpy.
"""
