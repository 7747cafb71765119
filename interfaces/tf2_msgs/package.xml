<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tf2_msgs</name>
  <version>0.36.14</version>
  <description>
    tf2_msgs/msg/TFMessage only, wire-identical to ROS 2 Jazzy's geometry2 tf2_msgs, for the
    pip world where tf2_msgs has no wheel. Built by planar_robot's `make setup` only when
    tf2_msgs is not importable; a real ROS 2 install uses its own tf2_msgs.
  </description>
  <maintainer email="planar_robot@example.com">planar_robot maintainers</maintainer>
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
