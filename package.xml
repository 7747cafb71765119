<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>planar_robot</name>
  <version>0.1.0</version>
  <description>
    A classic mobile-robotics lab as live ROS 2 software: exact SE(2) transforms, an exact
    ICC differential-drive simulator, a laser scan replayer, scans projected to world point
    clouds, and MCAP recording and replay.
  </description>
  <maintainer email="planar_robot@example.com">planar_robot maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <!-- mcap, rosbags, zstandard and foxglove-sdk have no apt rosdep key: requirements-workspace.txt
       (rosbags' python3-rosbags-pip key would pip-install it system-wide; the README's
       recipe keeps every pip package in one venv instead) -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-psutil</test_depend>
  <test_depend>urdfdom_py</test_depend>  <!-- urdf_parser_py: test_robot_model -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
