<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <!-- The subset of ros-controls' control_msgs (Jazzy, 5.8.0) that anat_controller speaks,
       with the same package, type and field names, so its type hashes are Jazzy's. Built
       into the pip venv by scripts/venv.sh only; a ROS 2 install uses its own control_msgs
       (../COLCON_IGNORE keeps colcon from building this copy in a workspace). -->
  <name>control_msgs</name>
  <version>5.8.0</version>
  <description>control_msgs interfaces used by anat_control (a subset, for pip venvs).</description>
  <maintainer email="dev@anat-control.invalid">anat_control developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>action_msgs</depend>
  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>
  <depend>std_msgs</depend>
  <depend>trajectory_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
