"""planar_robot: a mobile-robotics lab as live ROS 2 software."""
