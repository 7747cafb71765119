"""planar_robot: a mobile-robotics lab as live ROS 2 software."""

PACKAGE = 'planar_robot'
"""The ament package's name (package.xml): where an install keeps its share/ and lib/ files."""
