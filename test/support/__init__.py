"""What the tests share, imported as ``support.<module>`` (``test/`` is on ``sys.path``).

- :mod:`support.processes`: the process-test harness (node processes over DDS, probes, waits,
  log lines, the ``nodes`` fixture's :class:`~support.processes.Nodes`);
- :mod:`support.controller_client`: the controller's client, an rclpy node in the test process;
- :mod:`support.netns`: two test hosts on one machine (network namespaces, root only);
- :mod:`support.ros_helpers`: a JointState publisher process and the recorder's command line;
- :mod:`support.user_arm`: a user's own 2-DOF URDF;
- :mod:`support.package`: a copy of the package's sources, for the colcon and wheel tests;
- :mod:`support.trajectory_helpers`: synthetic stamps, a held follower and a sampling loop for
  the trajectory tests.
"""
