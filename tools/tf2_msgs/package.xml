<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <!-- Only for the PyPI venv of `make setup` (tools/build_tf2_msgs.sh): the standard tf2_msgs
       interface TFMessage, built from its definition with the rosidl generator wheels. On a
       ROS install the real tf2_msgs package is used instead; this folder is not a package of
       the colcon workspace (it is under tools/, and COLCON_IGNORE keeps colcon out). -->
  <name>tf2_msgs</name>
  <version>0.36.0</version>
  <description>tf2_msgs/msg/TFMessage only, same definition (and so type hash) as ROS 2 Jazzy.</description>
  <maintainer email="maintainers@cdsm-ros.invalid">cdsm_ros maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>geometry_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
