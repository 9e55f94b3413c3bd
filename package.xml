<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>anat_control</name>
  <version>0.1.0</version>
  <description>
    Non-singular terminal second-order sliding mode control with time delay estimation
    (NTSOSM-TDE) for uncertain robot arms: an offline simulator of the ANAT-3 stand-in arm,
    plant, controller and recorder nodes, and bag analysis.
  </description>
  <maintainer email="dev@anat-control.invalid">anat_control developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <!-- ros-jazzy-control-msgs on a ROS install; the pip venv builds its own copy of the
       interfaces used (interfaces/control_msgs, scripts/control_msgs.sh) -->
  <exec_depend>control_msgs</exec_depend>
  <!-- paths.py finds share/anat_control through the ament index when installed by colcon -->
  <exec_depend>ament_index_python</exec_depend>
  <!-- Keys of rosdistro's rosdep/python.yaml (python3-numpy, -yaml, -matplotlib, -tqdm,
       -mujoco-pip, -rosbags-pip), and the *-pip keys rosdep/anat_control.yaml defines
       (python3-numba-pip, python3-mcap-pip, python3-zstandard-pip, python3-lz4-pip,
       python3-dask-distributed-pip; register it as docs/install.md says). -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-numba-pip</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-zstandard-pip</exec_depend>
  <exec_depend>python3-lz4-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-mujoco-pip</exec_depend>
  <exec_depend>python3-dask-distributed-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
